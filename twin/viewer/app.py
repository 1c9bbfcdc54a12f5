"""The viewer host: the one `SimLoop` in its own thread, the scene redrawn at ~30 Hz.

Threads and what they own:
- the sim thread is the only one that touches the loop: it steps it in short chunks, paced to
  `speed` × real time (or flat out), and between chunks runs the commands other threads queue
  (play, pause, step, reset, load, scrub). Up to 30 times a second, and after every command,
  it publishes a `Snapshot`, an immutable view of that moment, by replacing one reference,
  and draws it. However fast physics runs the browsers get ~30 frames/s;
- the GUI thread refreshes the panel's plots and status from the latest snapshot twice a
  second;
- viser's own threads serve the page and websockets and run the GUI callbacks, which queue
  commands (or swap the manual controller's wanted field, one atomic reference, or change a
  rehearsal's steering under its lock). A rehearsal's `on_sample` (its targets and its
  record of every command) runs on the sim thread inside the ticks.
A scenario's tip camera renders inside the loop's tick, on the sim thread; the loop hands each
frame to a latest-frame slot (`SimLoop.watch`), which puts it in the panel there and then (on
a FRAME_HZ grid); a snapshot takes the newest with the camera's pose, and its drawing poses
the camera's frustum.
Browsers come and go without the sim noticing: viser broadcasts to whoever is connected.
All of them run on one CPU (`threads_on_one_cpu`): they take turns on the GIL regardless.

Why the sim thread draws: with the GIL a frame costs the sim its drawing time whichever
thread draws it. Drawn by the thread that publishes it, each snapshot is drawn once, at once,
and the GIL is not handed to and fro with a thread of its own.
"""

from __future__ import annotations

import contextlib
import ipaddress
import math
import queue
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import typer
import viser
from viser import GuiImageHandle

from twin.errors import TwinError
from twin.field import load_coils
from twin.loop import Command, Estimate, Sample
from twin.model.mjcf import mount_position
from twin.navigation.replay import Recording
from twin.plant import PlantState
from twin.scenario.metrics import compute_metrics
from twin.scenario.schema import Scenario, load_scenario
from twin.sensors.camera import CameraFrame
from twin.viewer.affinity import threads_on_one_cpu
from twin.viewer.camera import (
    CameraView,
    LatestFrame,
    camera_id,
    camera_shape,
    camera_view,
    latest_frames,
    release_gl_context,
)
from twin.viewer.controls import Controls
from twin.viewer.model import BodyPoses
from twin.viewer.rehearsal import RehearsalRun, RehearsalView, phantom_scenario
from twin.viewer.scene import TRACE_POINTS, Overlays, Scene
from twin.viewer.session import (
    FREE_CONFIGURATION,
    FREE_MANIPULATOR,
    Session,
    free_steering,
    from_scenario,
    shipped_scenarios,
)

FRAME_HZ = 30.0
GUI_HZ = 2.0
SLOW_HZ = 10.0
RTF_WINDOW_S = 1.0  # the status's real-time factor is measured over the last second
BEHIND_S = 0.25  # a paced sim this far behind real time stops trying to catch up
COMMAND_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class Snapshot:
    """One consistent moment, published by the sim thread for the scene and GUI threads."""

    generation: int  # bumps with every loaded session: the scene rebuilds the tube
    session: Session
    truth: PlantState
    # Every body's pose, copied from the plant's data on the sim thread: the scene poses the
    # model's moving bodies from it, never from the data the sim steps. A scrubbed snapshot
    # shows the recorded tube (`truth`) and keeps these live ones: a sample records the tube.
    bodies: BodyPoses
    estimate: Estimate | None  # the loop's at the last control tick (closed loop: fused)
    command: Command | None
    # The run's record; this view covers samples[:count]. A scenario's is the loop's own
    # list, which only grows until a reset replaces it; free steering keeps a bounded window
    # (a deque that drops its oldest sample as it takes one), so its snapshot holds a copy of
    # the window, made on the sim thread, which other threads read safely.
    samples: Sequence[Sample]
    count: int
    scrubbed: bool  # showing a recorded sample instead of the live plant
    running: bool
    real_time_factor: float
    health: dict[str, Any]
    metrics: dict[str, Any] | None  # once a scenario has run to its end
    stopped: str  # why the loop stopped early (the plant blew up, the estimator diverged)
    camera: CameraView | None = None  # the tip camera's newest frame and pose, if it has one
    rehearsal: RehearsalView | None = None  # a navigation scenario's steering and targets

    @property
    def time(self) -> float:
        return self.truth.time

    @property
    def finished(self) -> bool:
        return self.metrics is not None


class Viewer:
    def __init__(
        self,
        session: Session,
        scenarios: dict[str, Scenario] | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        speed: float | None = 1.0,
        running: bool = True,
    ) -> None:
        self.speed = speed  # × real time; None: as fast as the sim goes
        # For the bench, in thread time (waiting for the GIL is not counted): CPU µs per
        # redraw and per GUI refresh, and CPU s of the sim thread inside the loop.
        self.frame_us: deque[float] = deque(maxlen=1000)
        self.gui_us: deque[float] = deque(maxlen=1000)
        self.physics_s = 0.0
        # perf_counter times the panel's tip-camera image was replaced (its update rate)
        self.image_updates: deque[float] = deque(maxlen=1000)
        self._image: GuiImageHandle | None = None  # the panel's, once it is built
        self._image_due = 0.0  # perf_counter time the panel may take its next image
        self._frames: LatestFrame | None = None
        self._session = session
        self._watch(session)
        self._generation = 0
        self._running = running
        self._metrics: dict[str, Any] | None = None
        self._finished = threading.Event()
        self._commands: queue.SimpleQueue[tuple[Callable[[], None], Future[None]]] = (
            queue.SimpleQueue()
        )
        self._stop = threading.Event()
        self._rate = 0.0  # sim s per wall s of the last chunk
        # The overlays drawn, and the estimate and (record, count) they were made from.
        self._overlays = overlays(None, np.zeros((1, 3)))  # replaced by the first drawing
        self._overlaid: Estimate | None = None
        self._traced: tuple[Sequence[Sample], int] = ([], -1)
        # The last window copied for a snapshot: (the deque, its newest sample, the copy).
        self._window: tuple[object, Sample | None, tuple[Sample, ...]] | None = None
        self._slow_at = -math.inf
        self._frame_due = 0.0  # perf_counter time the next frame is due while running
        self._anchor()
        with threads_on_one_cpu():  # viser's event loop thread, the sim's and the GUI's
            # viser prints a banner whatever `verbose` says: to stderr, so that stdout holds
            # only the one line `serve` prints (its address says "localhost" for 0.0.0.0).
            with contextlib.redirect_stdout(sys.stderr):
                self.server = viser.ViserServer(host=host, port=port, verbose=False)
            self.scene = Scene(self.server, load_coils())
            self._publish()
            self.controls = Controls(self, scenarios or {})
            self._image = self.controls.tip_camera
            self._threads = [
                threading.Thread(target=self._simulate, name="twin-sim", daemon=True),
                threading.Thread(target=self._refresh_gui, name="twin-gui", daemon=True),
            ]
            for thread in self._threads:
                thread.start()

    @property
    def url(self) -> str:
        """The address to open: with the port viser actually bound (it moves on from a
        taken one)."""
        return url_for(self.server.get_host(), self.server.get_port())

    @property
    def snapshot(self) -> Snapshot:
        return self._snapshot

    @property
    def session(self) -> Session:
        return self._session

    def wait_finished(self, timeout: float) -> bool:
        """Block until the scenario has run to its end; False if `timeout` s passed first."""
        return self._finished.wait(timeout)

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=5.0)
        with contextlib.redirect_stdout(sys.stderr):  # viser says it stopped, on stdout
            self.server.stop()

    # Commands: run on the sim thread between chunks; each returns once it is done.

    def play(self) -> None:
        self._call(self._play)

    def pause(self) -> None:
        self._call(self._pause)

    def step(self) -> None:
        """One control period, then paused."""
        self._call(self._step)

    def reset(self) -> None:
        self._call(self._reset)

    def load(self, session: Session, running: bool) -> None:
        self._call(lambda: self._load(session, running))

    def scrub(self, index: int) -> None:
        """Pause and show recorded sample `index` of the run so far."""
        self._call(lambda: self._scrub(index))

    def set_speed(self, speed: float | None) -> None:
        self._call(lambda: self._set_speed(speed))

    def show_colliders(self, shown: bool) -> None:
        """Show or hide the collision-only geoms (the phantoms' hulls, the tube's colliders)."""
        self._call(lambda: self.scene.show_colliders(shown))

    def set_field(self, field: np.ndarray) -> None:
        """The wanted field (T) in free steering; the loop picks it up at its next tick."""
        if self._session.manual is not None:
            self._session.manual.wanted = field

    # A rehearsal (a navigation scenario): the steering itself is changed under its own lock
    # (`session.rehearsal.controller.steer`, `nudge`); switching who steers and which target
    # runs between ticks, as the other commands do.

    def hand_over(self) -> None:
        """To the autopilot, from the steering as it is."""
        self._call(lambda: self._rehearse(lambda r: r.controller.hand_over()))

    def take_back(self) -> None:
        """From the autopilot: manual steering from its last field and stage."""
        self._call(lambda: self._rehearse(lambda r: r.controller.take_back()))

    def aim_at(self, index: int) -> None:
        """Steer for target `index` (by hand: show it as the one steered for)."""
        self._call(lambda: self._rehearse(lambda r: r.controller.aim_at(index)))

    def save_recording(self, path: Path) -> int:
        """Write the rehearsal's every tick so far to `path`; the ticks written. The record is
        taken on the sim thread between chunks (a whole tick's), written here."""
        taken: list[Recording] = []
        self._call(lambda: self._rehearse(lambda r: taken.append(r.recording())))
        if not taken:
            raise TwinError("this session is no rehearsal — load a navigation scenario")
        if not len(taken[0].rows):
            raise TwinError("nothing to record yet — run the rehearsal first")
        if not path.parent.is_dir():  # a browser must not make folders on the server
            raise TwinError(f"folder {path.parent} does not exist — save into one that does")
        taken[0].save(path)
        return len(taken[0].rows)

    def _rehearse(self, change: Callable[[RehearsalRun], None]) -> None:
        if self._session.rehearsal is not None:
            change(self._session.rehearsal)
            self._publish()

    def _call(self, command: Callable[[], None]) -> None:
        done: Future[None] = Future()
        self._commands.put((command, done))
        done.result(timeout=COMMAND_TIMEOUT_S)

    # The sim thread.

    def _simulate(self) -> None:
        try:
            while not self._stop.is_set():
                if not self._running:
                    self._run_commands(timeout=0.1)
                    continue
                self._advance()
                self._run_commands(timeout=self._pace())
        finally:
            # A context stays bound to a thread that ends holding it: let go, so that the
            # thread that frees the camera's renderer can take it.
            release_gl_context()

    def _run_commands(self, timeout: float) -> None:
        """Run queued commands, waiting up to `timeout` s for the first one."""
        try:
            # Flat out there is nothing to wait for, and a blocking get lets go of the GIL
            # all the same: viser's thread, woken by the frame just drawn, takes it there.
            if timeout > 0:
                command, done = self._commands.get(timeout=timeout)
            else:
                command, done = self._commands.get_nowait()
        except queue.Empty:
            return
        while True:
            try:
                command()
                done.set_result(None)
            except Exception as error:  # the caller gets it; the sim thread lives on
                done.set_exception(error)
            try:
                command, done = self._commands.get_nowait()
            except queue.Empty:
                return

    def _advance(self) -> None:
        # Chunks of half a frame's wall time: commands are never far from a chunk's end, and
        # frames, drawn at chunk ends, keep to FRAME_HZ. Not shorter, as each `run` has a
        # fixed cost (~80 µs, mostly its scan of MuJoCo's warnings): flat out, one-tick
        # chunks made it 2 % of the sim's time. Flat out, not held to a control period
        # either: with a tip camera rendering in the ticks the sim runs at ~1.5-4× real time,
        # and below 1.5× a 50 ms tick takes longer than a frame (at 1×, 20 frames/s).
        # Paced, never longer than a control period.
        period = self._session.control_period
        if self.speed is None:
            self._run_chunk(self._rate / (2 * FRAME_HZ))
        else:
            self._run_chunk(min(self.speed / (2 * FRAME_HZ), period))

    def _run_chunk(self, duration: float) -> None:
        s = self._session
        loop = s.loop
        if s.manual is None:  # a scenario stops at its end
            duration = min(duration, s.scenario.duration_s - loop.time)
        start, sim_start, cpu_start = time.perf_counter(), loop.time, time.thread_time()
        ok = loop.run(max(duration, loop.plant.timestep), on_sample=s.on_sample)
        self.physics_s += time.thread_time() - cpu_start
        self._rate = (loop.time - sim_start) / max(time.perf_counter() - start, 1e-9)
        if not ok:
            self._running = False  # the loop says why in its health
        elif s.manual is None and loop.time >= s.scenario.duration_s - 1e-9:
            self._metrics = compute_metrics(loop.samples, loop.health, s.scenario)
            self._running = False
        # Flat out, chunks come faster than frames: no more than FRAME_HZ are drawn.
        now = time.perf_counter()
        if not self._running or now >= self._frame_due:
            self._publish()
            # On the frame grid while on time; a frame later than a whole one starts it anew
            # rather than catching up.
            due = self._frame_due + 1.0 / FRAME_HZ
            self._frame_due = due if due > now else now + 1.0 / FRAME_HZ
        if self._metrics is not None:  # once its last snapshot is out
            self._finished.set()

    def _pace(self) -> float:
        """Seconds to wait before the next chunk to hold `speed` × real time."""
        if self.speed is None:
            return 0.0
        wall = time.perf_counter()
        due = self._anchor_wall + (self._session.loop.time - self._anchor_sim) / self.speed
        if due < wall - BEHIND_S:  # slower than asked: run flat out from here, no catch-up
            self._anchor()
        return max(due - wall, 0.0)

    def _anchor(self) -> None:
        self._anchor_wall = time.perf_counter()
        self._anchor_sim = self._session.loop.time
        self._rtf: deque[tuple[float, float]] = deque([(self._anchor_wall, self._anchor_sim)])

    def _play(self) -> None:
        if self._metrics is None and not self._session.loop.health.stopped:
            self._running = True
            self._anchor()
            self._publish()

    def _pause(self) -> None:
        self._running = False
        self._publish()

    def _step(self) -> None:
        self._running = False
        if self._metrics is None and not self._session.loop.health.stopped:
            self._run_chunk(self._session.control_period)  # publishes: not running
        else:
            self._publish()

    def _watch(self, session: Session) -> None:
        """Show the session's tip camera, from its newest frame on."""
        if self._frames is not None:
            self._frames.listener = None  # the last session's loop: it runs no more
        self._frames = latest_frames(session.loop)
        if self._frames is not None:
            self._frames.frame = None
            self._frames.listener = self._show_frame

    def _reset(self) -> None:
        self._session.loop.reset()
        if self._session.rehearsal is not None:
            self._session.rehearsal.reset()
        if self._frames is not None:
            self._frames.frame = None  # a frame from later than the reset
        self._metrics = None
        self._finished.clear()
        self._anchor()
        self._publish()

    def _load(self, session: Session, running: bool) -> None:
        # The old session's renderer is current here if it rendered: let go of it, so that
        # whichever thread frees it can take it.
        release_gl_context()
        self._session = session
        self._watch(session)
        self._generation += 1
        self._running = running
        self._metrics = None
        self._finished.clear()
        self._anchor()
        self._publish()

    def _scrub(self, index: int) -> None:
        """Index `index` of the record as it is now: in free steering, of the window, which
        stands still from here (paused), so the slider covers it."""
        self._running = False
        samples = self._session.loop.samples
        if not samples:
            return
        k = min(max(index, 0), len(samples) - 1)
        sample = samples[k]
        self._show(
            replace(
                self._snapshot_now(),
                truth=sample.truth,
                estimate=sample.estimate,
                command=sample.command,
                count=k + 1,
                scrubbed=True,
            )
        )

    def _set_speed(self, speed: float | None) -> None:
        self.speed = speed
        self._anchor()

    def _publish(self) -> None:
        self._show(self._snapshot_now())

    def _show(self, snap: Snapshot) -> None:
        self._snapshot = snap
        start = time.thread_time()
        self._draw(snap)
        self.frame_us.append((time.thread_time() - start) * 1e6)

    def _snapshot_now(self) -> Snapshot:
        loop = self._session.loop
        samples = self._record(loop.samples)
        last = samples[-1] if samples else None
        wall = time.perf_counter()
        self._rtf.append((wall, loop.time))
        while len(self._rtf) > 2 and wall - self._rtf[1][0] >= RTF_WINDOW_S:
            self._rtf.popleft()
        (w0, t0), (w1, t1) = self._rtf[0], self._rtf[-1]
        return Snapshot(
            generation=self._generation,
            session=self._session,
            truth=loop.plant.state(),
            bodies=BodyPoses.of(loop.plant.data),
            estimate=last.estimate if last else None,
            command=last.command if last else None,
            samples=samples,
            count=len(samples),
            scrubbed=False,
            running=self._running,
            real_time_factor=(t1 - t0) / (w1 - w0) if self._running and w1 > w0 else 0.0,
            health=loop.health.as_dict(),
            metrics=self._metrics,
            stopped=loop.health.stopped,
            camera=self._camera_now(),
            rehearsal=None if self._session.rehearsal is None else self._session.rehearsal.view(),
        )

    def _camera_now(self) -> CameraView | None:
        if self._frames is None:
            return None
        plant = self._session.loop.plant
        return camera_view(plant.data, camera_id(plant.model), self._frames.frame)

    def _record(self, samples: Sequence[Sample]) -> Sequence[Sample]:
        """What a snapshot may hold of the loop's samples: an append-only list as it is, a
        bounded deque as a copy (a deque changes under its readers). A copy is made once per
        new sample, ~10 µs for the 2400 of free steering, not once per frame."""
        if isinstance(samples, list):
            return samples
        newest = samples[-1] if samples else None
        if self._window is not None and self._window[0] is samples and self._window[1] is newest:
            return self._window[2]
        window = tuple(samples)
        self._window = (samples, newest, window)
        return window

    # The GUI thread.

    def _refresh_gui(self) -> None:
        while not self._stop.wait(1.0 / GUI_HZ):
            start = time.thread_time()
            self.controls.refresh(self._snapshot)
            self.gui_us.append((time.thread_time() - start) * 1e6)

    def _draw(self, snap: Snapshot) -> None:
        s = snap.session
        if snap.generation != self.scene.generation:
            chain = s.loop.plant.chain
            self.scene.show_tube(
                snap.generation,
                s.loop.plant.model,
                chain,
                s.design.magnets.outer_radius,
                mount_position(chain, s.scenario.configuration),
                s.desired,
                camera_shape(s.loop),
            )
            self._slow_at = -math.inf  # the new tube's ghost and trace at once
        now = time.perf_counter()
        if not snap.running or now - self._slow_at >= 1.0 / SLOW_HZ:
            # The overlays change only with a control tick and the trace is the largest
            # node: while running they follow at SLOW_HZ, the tube at 30 Hz.
            self._slow_at = now
            samples, count = self._traced
            if snap.estimate is not self._overlaid or (
                snap.samples is not samples or snap.count != count
            ):
                recorded = snap.samples[max(snap.count - TRACE_POINTS, 0) : snap.count]
                tips = [s.truth.tip_position for s in recorded] or [snap.truth.tip_position]
                self._overlays = overlays(snap.estimate, np.array(tips))
                self._overlaid, self._traced = snap.estimate, (snap.samples, snap.count)
        self.scene.draw(snap.truth, snap.bodies, self._overlays, snap.camera)

    def _show_frame(self, frame: CameraFrame) -> None:
        """A new tip-camera frame (the sim thread, inside the tick): into the panel, on a
        FRAME_HZ grid as the scene's frames are (viser encodes it as JPEG here, ~0.3-0.5 ms at
        200×200: on the viewer's one CPU another thread would cost the sim the same)."""
        now = time.perf_counter()
        # Half a period early is on time: at 1× the camera's 28.6 frames/s come at the
        # chunks' ends, up to half a frame off their grid, and a strict grid dropped every
        # fifth (24 shown per s). The grid still holds the mean to FRAME_HZ flat out.
        if self._image is None or now < self._image_due - 0.5 / FRAME_HZ:
            return
        self._image.image = frame.image
        self.image_updates.append(now)
        due = self._image_due + 1.0 / FRAME_HZ
        self._image_due = due if due > now else now + 1.0 / FRAME_HZ


def overlays(estimate: Estimate | None, trace: np.ndarray) -> Overlays:
    """The shapes one estimate holds: the model's own (a fusion keeps it among its sources),
    the FBG's when it was not dropped, and the fusion's."""
    if estimate is None:
        return Overlays(None, None, None, trace)
    fbg = estimate.sources.get("fbg")
    return Overlays(
        model=estimate.sources.get("model", estimate).segment_positions,
        fbg=None if fbg is None else fbg.segment_positions,
        fused=estimate.segment_positions if "model" in estimate.sources else None,
        trace=trace,
    )


def url_for(host: str, port: int) -> str:
    """The URL a browser on this machine opens for a server bound to `host`: a wildcard
    address by its loopback, an IPv6 address in brackets (RFC 3986)."""
    try:
        address = ipaddress.ip_address(host.split("%")[0])
    except ValueError:  # a name, such as localhost
        return f"http://{host}:{port}"
    if address.is_unspecified:
        host = "::1" if address.version == 6 else "127.0.0.1"
    if address.version == 6:
        return f"http://[{host.replace('%', '%25')}]:{port}"  # a zone id's % escaped
    return f"http://{host}:{port}"


def is_loopback(host: str) -> bool:
    """Whether every address `host` names is this machine's loopback (checked resolvable)."""
    infos = socket.getaddrinfo(host, None)
    return all(ipaddress.ip_address(info[4][0]).is_loopback for info in infos)


def check_address(host: str, port: int) -> None:
    """Bad input before the server starts: viser would try port after port on a host that
    cannot be bound at all."""
    if not 1 <= port <= 65535:
        raise TwinError(f"--port {port} is not a TCP port — give one in 1-65535")
    try:
        family = socket.getaddrinfo(host, None)[0][0]
        with socket.socket(family) as probe:
            probe.bind((host, 0))
    except OSError:
        raise TwinError(
            f"--host {host!r} is not an address of this machine — try 127.0.0.1"
        ) from None


@dataclass(frozen=True)
class Start:
    """What `twin view` opens: a scenario file, a phantom's rehearsal, or free steering."""

    scenario_file: Path | None = None
    phantom: str | None = None
    placement: str | None = None
    target: str | None = None

    def session(self) -> Session:
        """Built before the server starts: bad input is one line and nothing served."""
        if self.phantom is not None:
            return from_scenario(phantom_scenario(self.phantom, self.placement, self.target))
        if self.scenario_file is None:
            return free_steering(FREE_MANIPULATOR, FREE_CONFIGURATION)
        scenario = load_scenario(self.scenario_file)
        try:
            source = self.scenario_file.read_text()
        except (OSError, UnicodeDecodeError):  # load_scenario read it just now
            source = None
        return from_scenario(scenario, source, self.scenario_file.parent)


def opens_playing(session: Session) -> bool:
    """A scenario opens playing; a rehearsal waits for the person who steers it (playing, it
    would run out unsteered before anybody opened the page)."""
    return session.rehearsal is None


def serve(start: Start, host: str, port: int) -> None:
    """`twin view`: free steering, or the given scenario playing (a rehearsal paused);
    serve until Ctrl-C."""
    check_address(host, port)
    scenarios = shipped_scenarios()
    session = start.session()
    viewer = Viewer(session, scenarios, host=host, port=port, running=opens_playing(session))
    try:  # from the moment it serves: a Ctrl-C after the URL is printed ends it cleanly
        if not is_loopback(host):  # before the URL: whoever acts on the URL has seen it
            typer.echo(
                f"warning: bound to {host}: anyone who can reach port "
                f"{viewer.server.get_port()} can steer the simulation",
                err=True,
            )
        typer.echo(f"twin view: open {viewer.url}")
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
