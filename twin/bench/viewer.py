"""`twin bench viewer`: what the viewer costs the sim.

The headline scenario runs flat out, headless and with the viewer attached, in one process.
Attached, the sim thread shares the GIL with the 30 Hz scene thread, the GUI refresh and
viser's event loop, which serialises every frame for a connected client (a websocket client
in a child process that reads and drops what it is sent, as a browser would).

Reported: a frame's drawing on its own (wall µs, nothing else running); the scene thread's
CPU per frame and per GUI refresh during the attached run (thread time: a wait for the GIL
is not cost); and both real-time factors. The rounds alternate and the best of each is
kept: on a shared machine noise only adds time.
"""

from __future__ import annotations

import contextlib
import itertools
import statistics
import subprocess
import sys
import time

import numpy as np
import viser

from twin.bench.timing import emit, us_per_call
from twin.paths import SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.schema import Scenario, load_scenario
from twin.viewer import Viewer, from_scenario
from twin.viewer.app import FRAME_HZ, GUI_HZ
from twin.viewer.scene import TRACE_POINTS

SCENARIO = SCENARIOS / "vertical_square_15mT.toml"
SIM_SECONDS = 20.0
ROUNDS = 4  # the machine is shared: single runs of either vary by ±7 %
PORT = 8765  # the next free one if taken
CLIENT = """
import sys
from websockets.sync.client import connect
with connect(sys.argv[1], subprotocols=[sys.argv[2]], max_size=None) as socket:
    for _ in socket:
        pass
"""


def headless_rtf(scenario: Scenario) -> float:
    loop = build_loop(scenario)
    start = time.perf_counter()
    loop.run(scenario.duration_s)
    return loop.time / (time.perf_counter() - start)


def attached_rtf(scenario: Scenario) -> tuple[float, Viewer]:
    viewer = Viewer(from_scenario(scenario), port=PORT, speed=None, running=False)
    client = subprocess.Popen(
        [
            sys.executable,
            "-c",
            CLIENT,
            viewer.url.replace("http", "ws"),
            f"viser-v{viser.__version__}",
        ]
    )
    try:
        time.sleep(0.5)  # the client has connected and taken the initial scene
        start = time.perf_counter()
        viewer.play()
        while not viewer.snapshot.finished:
            time.sleep(0.01)
        wall = time.perf_counter() - start
        return viewer.snapshot.time / wall, viewer
    finally:
        client.kill()
        client.wait()


def draw_cost(viewer: Viewer) -> float:
    """µs to draw one frame with nothing else running: its own cost, no GIL waits. Two
    states alternate, since viser sends nothing for an unchanged pose; the ghost and trace
    (10 Hz) are drawn once, as a frame between control ticks finds them."""
    snap = viewer.snapshot
    states = itertools.cycle([s.truth for s in snap.samples[-2:]])
    trace = np.array([s.truth.tip_position for s in snap.samples[-TRACE_POINTS:]])
    return us_per_call(lambda: viewer.scene.draw(next(states), snap.estimate, trace))


def run(as_json: bool) -> None:
    scenario = load_scenario(SCENARIO).model_copy(update={"duration_s": SIM_SECONDS})
    headless, attached, frames, gui, isolated = [], [], [], [], []
    # viser prints its banner to stdout whatever it is told; keep stdout for the figures.
    with contextlib.redirect_stdout(sys.stderr):
        for _ in range(ROUNDS):
            headless.append(headless_rtf(scenario))
            rtf, viewer = attached_rtf(scenario)
            attached.append(rtf)
            frames.extend(viewer.frame_us)
            gui.extend(viewer.gui_us)
            isolated.append(draw_cost(viewer))
            viewer.close()
    best_headless, best_attached = max(headless), max(attached)
    emit(
        f"viewer cost ({scenario.name}, {SIM_SECONDS:g} s simulated flat out, best of {ROUNDS})",
        [
            {
                "frame_us": min(isolated),
                "frame_cpu_us": statistics.median(frames),
                "gui_refresh_cpu_us": statistics.median(gui),
                "frame_hz": FRAME_HZ,
                "gui_hz": GUI_HZ,
                "rtf_headless": best_headless,
                "rtf_viewer": best_attached,
                "viewer_over_headless": best_attached / best_headless,
            }
        ],
        as_json,
    )
