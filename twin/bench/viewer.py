"""`twin bench viewer`: what the viewer costs the sim.

The headline scenario runs flat out, headless and with the viewer attached, in one process.
Attached, the sim thread draws every frame it publishes (~30 a second) and shares the GIL
with the GUI thread and viser's event loop, which serialises every frame for a connected
client (a websocket client in a child process that reads and drops what it is sent, as a
browser would).

Reported: a frame's drawing on its own (wall µs, nothing else running, warm caches); a
frame's and a GUI refresh's CPU during the attached run (thread time) and the frames drawn
per second; both real-time factors, the best of the alternating rounds (on a shared machine
noise only adds time) and the ratio of the medians beside them. Those ratios compare runs
seconds apart, and this machine's speed drifts by ±10 % over seconds; the physics shares do
not: each is, within one run, the fraction of its wall time the sim thread spent computing
the loop (the rest went to drawing, viser and the GUI), so their ratio is the viewer's cost
with the drift taken out.
"""

from __future__ import annotations

import contextlib
import itertools
import statistics
import subprocess
import sys
import time
from typing import NamedTuple

import numpy as np
import viser

from twin.bench.timing import emit, us_per_call
from twin.paths import SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.schema import Scenario, load_scenario
from twin.viewer import Viewer, from_scenario
from twin.viewer.app import GUI_HZ, overlays
from twin.viewer.scene import TRACE_POINTS

SCENARIO = SCENARIOS / "vertical_square_15mT.toml"
SIM_SECONDS = 20.0
ROUNDS = 12  # the machine is shared: single runs of either vary by ±10 %
PORT = 8765  # the next free one if taken
CLIENT = """
import sys
from websockets.sync.client import connect
with connect(sys.argv[1], subprotocols=[sys.argv[2]], max_size=None) as socket:
    for _ in socket:
        pass
"""


class Run(NamedTuple):
    rtf: float
    physics_share: float  # of the wall time, the sim thread's CPU time inside the loop
    frames_per_s: float = 0.0


def headless(scenario: Scenario) -> Run:
    loop = build_loop(scenario)
    start, cpu = time.perf_counter(), time.thread_time()
    loop.run(scenario.duration_s)
    wall = time.perf_counter() - start
    return Run(loop.time / wall, (time.thread_time() - cpu) / wall)


def attached(scenario: Scenario) -> tuple[Run, Viewer]:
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
        viewer.frame_us.clear()  # the tube's first drawing builds its nodes
        start = time.perf_counter()
        viewer.play()
        viewer.wait_finished(timeout=600.0)
        wall = time.perf_counter() - start
        run = Run(viewer.snapshot.time / wall, viewer.physics_s / wall, len(viewer.frame_us) / wall)
        return run, viewer
    finally:
        client.kill()
        client.wait()


def draw_cost(viewer: Viewer) -> float:
    """µs to draw one frame with nothing else running: its own cost, no GIL waits. Two
    states alternate, since viser sends nothing for an unchanged pose; the overlays
    (10 Hz) are drawn once, as a frame between control ticks finds them."""
    snap = viewer.snapshot
    states = itertools.cycle([s.truth for s in snap.samples[-2:]])
    trace = np.array([s.truth.tip_position for s in snap.samples[-TRACE_POINTS:]])
    drawn = overlays(snap.estimate, trace)
    return us_per_call(lambda: viewer.scene.draw(next(states), snap.bodies, drawn))


def run(as_json: bool) -> None:
    scenario = load_scenario(SCENARIO).model_copy(update={"duration_s": SIM_SECONDS})
    alone: list[Run] = []
    shown: list[Run] = []
    frames: list[float] = []
    gui: list[float] = []
    isolated: list[float] = []
    # viser prints its banner to stdout whatever it is told; keep stdout for the figures.
    with contextlib.redirect_stdout(sys.stderr):
        for _ in range(ROUNDS):
            alone.append(headless(scenario))
            result, viewer = attached(scenario)
            shown.append(result)
            frames.extend(viewer.frame_us)
            gui.extend(viewer.gui_us)
            isolated.append(draw_cost(viewer))
            viewer.close()
    best_alone, best_shown = max(r.rtf for r in alone), max(r.rtf for r in shown)
    emit(
        f"viewer cost ({scenario.name}, {SIM_SECONDS:g} s simulated flat out, best of {ROUNDS})",
        [
            {
                "frame_us": min(isolated),
                "frame_cpu_us": statistics.median(frames),
                "frames_per_s": statistics.median(r.frames_per_s for r in shown),
                "gui_refresh_cpu_us": statistics.median(gui),
                "gui_hz": GUI_HZ,
                "rtf_headless": best_alone,
                "rtf_viewer": best_shown,
                "viewer_over_headless": best_shown / best_alone,
                "viewer_over_headless_median": statistics.median(r.rtf for r in shown)
                / statistics.median(r.rtf for r in alone),
                "physics_share_headless": statistics.median(r.physics_share for r in alone),
                "physics_share_viewer": statistics.median(r.physics_share for r in shown),
            }
        ],
        as_json,
    )
