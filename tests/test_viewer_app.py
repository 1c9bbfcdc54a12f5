"""The viewer without a browser: its scene, controls, playback and serving, through viser's
server-side API (a browser's change of a widget runs the same callbacks)."""

from __future__ import annotations

import io
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import tracemalloc
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh
import viser.transforms as vtf

from twin.model import names
from twin.model.assets import SHIPPED_DESIGNS
from twin.model.mjcf import CONFIGURATIONS, mount_position, mount_rotation
from twin.paths import SCENARIOS
from twin.phantoms import names as phantom_names
from twin.scenario.build import build_loop
from twin.scenario.metrics import compute_metrics
from twin.scenario.schema import load_scenario
from twin.viewer import Session, Viewer, free_steering, from_scenario
from twin.viewer.app import FRAME_HZ, is_loopback, url_for
from twin.viewer.camera import MUJOCO_TO_VISER
from twin.viewer.controls import NO_TIP_CAMERA, field_angles, field_rotation
from twin.viewer.scene import COLLIDER_DRAWN, TRACE_POINTS
from twin.viewer.session import FREE_STEERING, FREE_WINDOW_S, shipped_scenarios
from twin.viewer.widgets import PLOT_SAMPLES

TWIN = [sys.executable, "-m", "twin.cli"]
GEOM = mujoco.mjtObj.mjOBJ_GEOM
# The combined tube on the stage, pushed into the artery phantom.
ARTERY_PUSH = """name = "artery_push"
description = "combined tube on the stage pushed into the horizontal artery"
manipulator = "combined"
fidelity = "planar"
configuration = "horizontal"
magnets = 2
duration_s = 8

[control]
kind = "field"
points = [[0, 30, 0, 0], [8, 30, 0, 0]]

[stage]
start_mm = -31.28
max_speed_mm_per_s = 10
schedule = [[0, -31.28], [1, -31.28], [8, 30]]

[[phantom]]
name = "artery"
placement = "horizontal"
"""


def artery_push(folder: Path) -> Session:
    path = folder / "artery_push.toml"
    path.write_text(ARTERY_PUSH)
    return from_scenario(load_scenario(path))


# README's example: the feasibility rig retracted in front of the artery, the tip held on the
# entry's axis by a 36 mT field up, pushed in from 1.5 s, seen by the 200×200 tip camera at
# 30 Hz; 20 s, so that flat out it never ends while a test looks.
CAMERA_SCENARIO = """name = "artery_camera"
rig = "feasibility"
fidelity = "planar"
duration_s = 20

[control]
kind = "field"
points = [[0, 0, 0, 36], [20, 0, 0, 36]]

[stage]
start_mm = -45
max_speed_mm_per_s = 10
schedule = [[0, -45], [1.5, -45], [8.5, 25]]  # 10 mm/s until 8.5 s: the view keeps changing

[[phantom]]
name = "artery"
placement = "horizontal"

[tip_camera]
video = false
"""


def artery_push_with_camera(folder: Path) -> Session:
    path = folder / "artery_camera.toml"
    path.write_text(CAMERA_SCENARIO)
    return from_scenario(load_scenario(path))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(condition: Callable[[], object], timeout: float = 20.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


@pytest.fixture
def start() -> Iterator[Callable[..., Viewer]]:
    """Start viewers on free ports; every one is closed after the test."""
    started: list[Viewer] = []

    def make(session: Session, **kwargs: object) -> Viewer:
        viewer = Viewer(session, port=kwargs.pop("port", free_port()), **kwargs)  # type: ignore[arg-type]
        started.append(viewer)
        return viewer

    yield make
    for viewer in started:
        viewer.close()


def drawn(viewer: Viewer) -> bool:
    """The scene shows the latest snapshot's tube (float32 on the wire: µm agreement)."""
    snap = viewer.snapshot
    bodies = viewer.server.scene.get_handle_by_name("/tube/bodies")
    n = len(snap.truth.link_positions)
    return (
        viewer.scene.generation == snap.generation
        and bodies.batched_positions.shape[0] == n + len(snap.truth.magnet_positions)
        and np.allclose(bodies.batched_positions[:n], snap.truth.link_positions, atol=1e-6)
    )


def test_scene_is_built_for_each_manipulator(start: Callable[..., Viewer]) -> None:
    viewer = start(free_steering("long", "vertical"), running=False)
    scene = viewer.server.scene
    for pair in (1, 2, 3):
        for side in "ab":
            assert scene.get_handle_by_name(f"/coils/pair{pair}_{side}") is not None
    assert scene.get_handle_by_name("/workspace/wall") is not None
    assert scene.get_handle_by_name("/field_handle") is not None
    for name in SHIPPED_DESIGNS:
        session = free_steering(name, "vertical")
        viewer.load(session, running=False)
        viewer.step()  # one control tick: a model estimate for the ghost
        wait_until(lambda: drawn(viewer), what=f"the {name} tube drawn")
        chain = session.loop.plant.chain
        bodies = scene.get_handle_by_name("/tube/bodies")
        assert bodies.batched_positions.shape == (len(chain.links) + chain.magnet_count, 3)
        assert len(chain.links) == len(chain.flexures) + 1
        ghost = scene.get_handle_by_name("/tube/ghost")
        wait_until(lambda g=ghost: g.visible, what="the model's ghost shown")
        assert ghost.batched_positions.shape == (len(chain.segment_arcs()), 3)
        # The ghost starts at the model's base and ends where the model puts the tip.
        base = mount_position(chain, "vertical")
        np.testing.assert_allclose(ghost.batched_positions[0], base, atol=1e-6)
        assert scene.get_handle_by_name("/tube/trace").points.shape == (TRACE_POINTS - 1, 2, 3)
        start, end = scene.get_handle_by_name("/tube/field").points[0]
        np.testing.assert_allclose(start, viewer.snapshot.truth.tip_position, atol=1e-6)
        assert np.linalg.norm(end - start) == pytest.approx(20e-3, rel=0.05)  # 1 mm/mT, 20 mT


def test_the_scene_draws_the_compiled_models_geoms_and_a_phantom_among_them(
    start: Callable[..., Viewer], tmp_path: Path
) -> None:
    viewer = start(artery_push(tmp_path), running=False)
    wait_until(lambda: drawn(viewer), what="the scene drawn")
    scene, drawing = viewer.server.scene, viewer.scene.model
    plant = viewer.session.loop.plant
    model, data = plant.model, plant.data

    def node(geom: str):  # the scene node that draws `geom`, None for one not drawn
        name = drawing.node_name(geom)
        return None if name is None else scene.get_handle_by_name(name)

    # The phantom's visual mesh, whole, where the model puts its body.
    visual = node(phantom_names.visual_geom("artery"))
    assert visual is not None and visual.visible
    glb = trimesh.load(io.BytesIO(visual.glb_data), file_type="glb", force="mesh")
    mesh = model.mesh(phantom_names.visual_mesh("artery")).id
    assert len(glb.faces) == model.mesh_facenum[mesh]
    body = model.body(phantom_names.body("artery")).id
    np.testing.assert_allclose(visual.position, data.xpos[body], atol=1e-9)
    np.testing.assert_allclose(visual.wxyz, data.xquat[body], atol=1e-9)
    # Its collision hulls (group 3) are there, hidden until asked for.
    hulls = node(phantom_names.hull_geom("artery", 0))
    assert hulls is not None and not hulls.visible
    # So are the tube's collider capsules (the twin's own batch, as the tube is).
    capsules = scene.get_handle_by_name("/tube/colliders/cylinders")
    ends = scene.get_handle_by_name("/tube/colliders/ends")
    assert not capsules.visible and not ends.visible
    viewer.controls.colliders.value = True  # runs the checkbox's callback, as a browser's does
    assert hulls.visible
    wait_until(lambda: capsules.visible and ends.visible, what="the tube's colliders shown")
    # each where the compiled model has it: centre and axis from MuJoCo's own geom pose
    found = (mujoco.mj_name2id(model, GEOM, names.collider(j)) for j in range(model.nbody))
    ids = [g for g in found if g >= 0]
    assert len(ids) == len(capsules.batched_positions) > 10
    radius, half = COLLIDER_DRAWN * model.geom_size[ids, 0], model.geom_size[ids, 1]
    axes = data.geom_xmat[ids].reshape(-1, 3, 3)[:, :, 2]  # a capsule lies along its z
    starts = data.geom_xpos[ids] - half[:, None] * axes
    np.testing.assert_allclose(capsules.batched_positions, starts, atol=1e-6)
    np.testing.assert_allclose(
        ends.batched_positions, np.vstack([starts, starts + 2 * half[:, None] * axes]), atol=1e-6
    )
    np.testing.assert_allclose(
        capsules.batched_scales, np.column_stack([2 * half, radius, radius]), rtol=1e-6
    )
    np.testing.assert_allclose(ends.batched_scales[:, 0], np.tile(radius, 2), rtol=1e-6)
    viewer.controls.colliders.value = False
    assert not hulls.visible and not capsules.visible and not ends.visible
    assert node(names.HOLDER).visible  # the mount, drawn from the model as well
    # The tube is the twin's own batch (its colours show the stops), not drawn twice.
    assert node(names.link(0)) is None and node(names.magnet(0)) is None
    assert drawing.moving == []  # all else is welded to the world: nothing posed per frame

    viewer.load(free_steering("long", "vertical"), running=False)  # no phantom in this scene
    wait_until(lambda: drawn(viewer), what="the free tube drawn")
    assert scene.get_handle_by_name(f"/fixed_bodies/{phantom_names.body('artery')}") is None
    assert viewer.scene.model.node_name(names.HOLDER) is not None


def test_trajectory_scenario_draws_its_desired_path(start: Callable[..., Viewer]) -> None:
    scenario = load_scenario(SCENARIOS / "vertical_square_15mT.toml")
    viewer = start(from_scenario(scenario), running=False)
    wait_until(lambda: drawn(viewer), what="the tube drawn")
    desired = viewer.server.scene.get_handle_by_name("/tube/desired")
    corners = desired.points.reshape(-1, 3) * 1e3
    # A 10 mm square across the vertical tube's base axis: ±10 mm in world x and y.
    assert np.abs(corners[:, :2]).max() == pytest.approx(10.0, abs=0.1)
    viewer.load(free_steering("long", "vertical"), running=False)
    wait_until(lambda: drawn(viewer), what="the free tube drawn")
    assert viewer.server.scene.get_handle_by_name("/tube/desired") is None


def test_closed_loop_shows_the_fbg_and_fused_shapes_beside_the_model(
    start: Callable[..., Viewer],
) -> None:
    viewer = start(from_scenario(load_scenario(SCENARIOS / "closed_line_rig_100Hz.toml")))
    wait_until(lambda: viewer.snapshot.time > 1.0, what="1 s of closed loop")
    viewer.pause()
    snap = viewer.snapshot
    scene = viewer.server.scene
    fbg, fused = (scene.get_handle_by_name(f"/tube/{name}") for name in ("fbg", "fused"))
    wait_until(lambda: fbg.visible and fused.visible, what="the FBG and fused shapes shown")
    base = mount_position(snap.session.loop.plant.chain, snap.session.scenario.configuration)
    truth = np.vstack([base, snap.truth.segment_positions])
    for node, source in ((fbg, snap.estimate.sources["fbg"]), (fused, snap.estimate)):
        points = node.points  # segments from the base along the estimated shape
        np.testing.assert_allclose(points[0, 0], base, atol=1e-6)
        np.testing.assert_allclose(points[:, 1], source.segment_positions, atol=1e-6)
        assert np.abs(points[:, 1] - truth[1:]).max() < 6e-3  # each within its few mm
    viewer.load(free_steering("long", "vertical"), running=False)  # open loop: no FBG
    wait_until(lambda: drawn(viewer), what="the free tube drawn")
    assert not scene.get_handle_by_name("/tube/fbg").visible
    assert not scene.get_handle_by_name("/tube/fused").visible


def test_field_slider_moves_the_simulated_tip(start: Callable[..., Viewer]) -> None:
    viewer = start(free_steering("long", "vertical"), speed=None)
    wait_until(lambda: viewer.snapshot.time > 1.0, what="the tube to settle")
    before = viewer.snapshot.truth.tip_position
    viewer.controls.tilt.value = 40.0  # runs the slider's callback, as a browser's move does
    tilt = math.radians(40)
    # Vertical: the base axis is world -z and azimuth 0 is the base frame's y, world +y.
    expected = 20e-3 * np.array([0.0, math.sin(tilt), -math.cos(tilt)])
    np.testing.assert_allclose(viewer.session.manual.wanted, expected, atol=1e-12)
    handle_x = vtf.SO3(np.asarray(viewer.controls.handle.wxyz)).as_matrix()[:, 0]
    np.testing.assert_allclose(handle_x, expected / 20e-3, atol=1e-9)  # the gizmo follows
    t0 = viewer.snapshot.time
    wait_until(lambda: viewer.snapshot.time > t0 + 2.0, what="2 s of sim")
    after = viewer.snapshot.truth.tip_position
    assert after[1] - before[1] > 5e-3  # bent towards +y by the field
    np.testing.assert_allclose(viewer.snapshot.truth.field_at_tip, expected, rtol=0.02, atol=2e-4)


def test_a_field_typed_past_its_slider_or_not_a_number_is_not_taken(
    start: Callable[..., Viewer],
) -> None:
    """A slider's number box sends what is typed until it loses focus: -20 mT reversed the
    field (the status still read 20 mT), 720° and 100 mT were taken, and "nan" later zeroed
    the field. The server keeps the range and shows the value it took."""
    viewer = start(free_steering("long", "vertical"), speed=None, running=False)
    controls = viewer.controls
    controls.tilt.value = 40.0
    wanted = viewer.session.manual.wanted.copy()
    controls.magnitude.value = -20.0  # as a box sends it on Enter
    assert controls.magnitude.value == 0.0
    np.testing.assert_allclose(viewer.session.manual.wanted, 0.0, atol=1e-15)
    controls.magnitude.value = 20.0
    np.testing.assert_allclose(viewer.session.manual.wanted, wanted, atol=1e-15)
    controls.magnitude.value = math.nan
    assert controls.magnitude.value == 20.0  # the value it had, shown back
    np.testing.assert_allclose(viewer.session.manual.wanted, wanted, atol=1e-15)
    controls.azimuth.value = 720.0
    assert controls.azimuth.value == 180.0
    controls.magnitude.value = 1400.0  # what the box sent for "1e400"
    assert controls.magnitude.value == controls.magnitude.max


def test_choosing_a_tube_or_a_scenario_rebuilds_the_loop(start: Callable[..., Viewer]) -> None:
    viewer = start(free_steering("long", "vertical"), scenarios=shipped_scenarios())
    controls = viewer.controls
    controls.magnitude.value = 30.0
    controls.manipulator.value = "short"  # set as a browser would; a person's change selects
    controls.configuration.value = "horizontal 45°"
    controls.select(FREE_STEERING)
    session = viewer.session
    assert session.manual is not None and viewer.snapshot.running
    assert (session.design.name, session.scenario.configuration) == ("short", "horizontal45")
    # The sliders' field carries over, along the new base axis.
    axis = mount_rotation("horizontal45")[:, 0]
    np.testing.assert_allclose(session.manual.wanted, 30e-3 * axis, atol=1e-12)
    wait_until(lambda: drawn(viewer), what="the short tube drawn")
    bodies = viewer.server.scene.get_handle_by_name("/tube/bodies")
    assert bodies.batched_positions.shape[0] == 2 * 9 + 1 + 3  # short: N = 9; 3 magnets

    controls.select("vertical_square_15mT")
    assert viewer.session.manual is None and not viewer.snapshot.running
    assert (controls.manipulator.value, controls.configuration.value) == ("long", "vertical")
    wait_until(lambda: controls.tilt.disabled, what="the field sliders disabled")


@pytest.mark.parametrize("configuration", CONFIGURATIONS)
def test_gizmo_angles_invert_the_slider_rotation(configuration: str) -> None:
    for tilt, azimuth in [(0.3, -2.0), (1.2, 0.7), (2.9, 3.0)]:
        direction = field_rotation(configuration, tilt, azimuth)[:, 0]
        assert field_angles(configuration, direction) == pytest.approx((tilt, azimuth))


def test_pause_step_reset(start: Callable[..., Viewer]) -> None:
    viewer = start(free_steering("short", "horizontal45"), running=False)
    period = viewer.session.control_period
    assert viewer.snapshot.time == 0.0
    viewer.step()
    assert viewer.snapshot.time == pytest.approx(period)
    assert viewer.snapshot.count == 1
    viewer.play()
    wait_until(lambda: viewer.snapshot.time > 0.5, what="the sim to run")
    viewer.pause()
    paused = viewer.snapshot.time
    time.sleep(0.3)
    assert viewer.snapshot.time == paused
    viewer.reset()
    assert viewer.snapshot.time == 0.0
    assert viewer.snapshot.count == 0


@pytest.mark.parametrize("speed", [None, 1.0])
def test_frames_keep_to_about_30_per_second_however_fast_physics_runs(
    start: Callable[..., Viewer], speed: float | None
) -> None:
    viewer = start(free_steering("long", "vertical"), speed=speed)
    wait_until(lambda: viewer.snapshot.time > 0.2, what="the sim to run")
    frames, sim, wall = len(viewer.frame_us), viewer.snapshot.time, time.perf_counter()
    time.sleep(2.0)
    rate = (len(viewer.frame_us) - frames) / (time.perf_counter() - wall)
    if speed is None:  # flat out, physics is well past real time and frames stay at ~30 Hz
        assert viewer.snapshot.time - sim > 4.0
    assert 10.0 < rate <= FRAME_HZ + 1.0


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux affinity calls")
def test_the_viewers_threads_share_one_cpu_and_leave_the_callers_alone(
    start: Callable[..., Viewer],
) -> None:
    callers, before = os.sched_getaffinity(0), set(threading.enumerate())
    start(free_steering("long", "vertical"), running=False)
    assert os.sched_getaffinity(0) == callers
    started = set(threading.enumerate()) - before  # the sim's, the GUI's and viser's
    assert {"twin-sim", "twin-gui"} <= {t.name for t in started} and len(started) >= 3
    masks = {frozenset(os.sched_getaffinity(t.native_id)) for t in started if t.native_id}
    assert len(masks) == 1 and len(next(iter(masks))) == 1


def test_scenario_playback_reaches_the_end_and_reports_the_headless_metrics(
    start: Callable[..., Viewer],
) -> None:
    scenario = load_scenario(SCENARIOS / "vertical_square_15mT.toml").model_copy(
        update={"duration_s": 5.0}
    )
    headless = build_loop(scenario)
    headless.run(scenario.duration_s)
    expected = compute_metrics(headless.samples, headless.health, scenario)

    viewer = start(from_scenario(scenario), speed=None, running=False)
    viewer.play()
    assert viewer.wait_finished(timeout=60.0), "the scenario did not reach its end"
    snap = viewer.snapshot
    assert snap.time == pytest.approx(scenario.duration_s)
    assert not snap.running
    # The same loop in chunks: the very same samples, so the very same metrics.
    for key in ("samples", "tip_error_mm", "shape_error_mm"):
        assert snap.metrics[key] == expected[key]
    wait_until(lambda: "vertical_square_15mT" in viewer.controls.metrics.content, what="metrics")
    viewer.play()  # a finished run stays finished
    assert viewer.snapshot.finished and viewer.snapshot.time == snap.time

    viewer.scrub(0)  # back over the record: the first sample, shown as it was
    assert viewer.snapshot.scrubbed
    assert viewer.snapshot.truth is snap.samples[0].truth
    wait_until(lambda: drawn(viewer), what="the scrubbed sample drawn")
    viewer.reset()
    assert viewer.snapshot.time == 0.0 and not viewer.snapshot.finished


def test_free_steering_keeps_a_bounded_window_and_its_memory_stays_flat(
    start: Callable[..., Viewer],
) -> None:
    session = free_steering("long", "vertical")
    loop = session.loop
    assert loop.keep_samples == round(FREE_WINDOW_S * session.scenario.rates.control_hz)
    # The same bound, shrunk to 3 s at 20 Hz: the window fills in seconds, not minutes.
    window = 60
    loop.keep_samples = window
    loop.reset()
    tracemalloc.start()
    try:
        viewer = start(session, speed=None)
        wait_until(lambda: viewer.snapshot.time > 8.0, timeout=60, what="the window full")
        first_time, (first, _) = viewer.snapshot.time, tracemalloc.get_traced_memory()
        assert len(loop.samples) == window
        wait_until(lambda: viewer.snapshot.time > first_time + 20.0, timeout=120, what="20 s")
        viewer.pause()
        appended = round((viewer.snapshot.time - first_time) * session.scenario.rates.control_hz)
        grown = tracemalloc.get_traced_memory()[0] - first
    finally:
        tracemalloc.stop()
    snap = viewer.snapshot
    assert len(loop.samples) == window and snap.count == window
    # Every sample kept costs ~13 kB (states, estimate, shapes): 400 kept would be ~5 MB.
    assert appended >= 300
    assert grown < 1e6, f"{grown / 1e6:.1f} MB more after {appended} samples"
    # Plots and trace cover the window's latest samples; scrubbing covers the whole window.
    plotted = min(PLOT_SAMPLES, window)
    wait_until(lambda: len(viewer.controls.tip_plot.data[0]) == plotted, what="the plots")
    period = session.control_period
    viewer.scrub(0)
    oldest = viewer.snapshot
    assert oldest.scrubbed and oldest.truth is loop.samples[0].truth
    assert oldest.truth.time == pytest.approx(snap.samples[-1].truth.time - (window - 1) * period)
    viewer.scrub(window - 1)
    assert viewer.snapshot.truth is loop.samples[-1].truth
    wait_until(lambda: drawn(viewer), what="the scrubbed sample drawn")


def test_urls_bracket_ipv6_and_open_wildcards_on_the_loopback() -> None:
    assert url_for("127.0.0.1", 8080) == "http://127.0.0.1:8080"
    assert url_for("0.0.0.0", 8080) == "http://127.0.0.1:8080"
    assert url_for("::1", 8080) == "http://[::1]:8080"
    assert url_for("::", 8080) == "http://[::1]:8080"
    assert url_for("localhost", 8080) == "http://localhost:8080"


def test_a_second_server_on_a_taken_port_moves_on(start: Callable[..., Viewer]) -> None:
    port = free_port()
    first = start(free_steering("long", "vertical"), port=port)
    second = start(free_steering("long", "vertical"), port=port)
    assert first.server.get_port() == port
    assert second.server.get_port() != port
    for viewer in (first, second):
        assert f":{viewer.server.get_port()}" in viewer.url
        with urllib.request.urlopen(viewer.url, timeout=10) as page:
            assert page.status == 200


def test_loopback_hosts_need_no_network_notice() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0")


def test_cli_view_prints_the_port_it_got_and_stops_on_ctrl_c() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        process = subprocess.Popen(
            [*TWIN, "view", "--port", str(port)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            lines = []
            while not any(line.startswith("twin view: open") for line in lines):
                line = process.stdout.readline()
                assert line, "".join(lines)
                lines.append(line)
            url = lines[-1].split()[-1]
            assert url.startswith("http://127.0.0.1:") and not url.endswith(f":{port}")
            with urllib.request.urlopen(url, timeout=10) as page:
                assert page.status == 200
            assert not any(line.startswith(("notice:", "warning:")) for line in lines)
        finally:
            process.send_signal(signal.SIGINT)
            assert process.wait(timeout=20) == 0


def _ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6) as probe:
            probe.bind(("::1", 0))
    except OSError:
        return False
    return True


@pytest.mark.parametrize(
    ("host", "opens", "warns"),
    [
        ("0.0.0.0", "http://127.0.0.1:", True),
        pytest.param(
            "::1",
            "http://[::1]:",
            False,
            marks=pytest.mark.skipif(not _ipv6_loopback(), reason="no IPv6 loopback"),
        ),
    ],
)
def test_cli_view_url_and_network_warning(host: str, opens: str, warns: bool) -> None:
    """The URL is one a browser opens; a network bind warns on stderr; stdout holds only the
    URL line."""
    process = subprocess.Popen(
        [*TWIN, "view", "--host", host, "--port", str(free_port())],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = process.stdout.readline()
        assert line.startswith("twin view: open "), line
        url = line.split()[-1]
        assert url.startswith(opens)
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
    finally:
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=20)
    assert process.returncode == 0, err
    assert out == ""  # stdout: the one line above, nothing of viser's
    warnings = [w for w in err.splitlines() if w.startswith("warning:")]
    if warns:
        assert len(warnings) == 1 and host in warnings[0] and "steer" in warnings[0], err
    else:
        assert not warnings, err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["missing.toml"], "does not exist"),
        (["--port", "70000"], "not a TCP port"),
        (["--host", "no.such.host.invalid"], "not an address"),
    ],
)
def test_cli_view_rejects_bad_input(args: list[str], message: str) -> None:
    result = subprocess.run([*TWIN, "view", *args], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert message in result.stderr


def test_the_tip_camera_shows_live_in_the_panel_and_its_frustum_rides_on_the_tip(
    start: Callable[..., Viewer], tmp_path: Path
) -> None:
    viewer = start(artery_push_with_camera(tmp_path), speed=None)  # flat out
    image = viewer.controls.tip_camera
    scene = viewer.server.scene
    wait_until(lambda: len(viewer.image_updates) > 5, what="the first camera frames shown")
    assert image.image.shape == (200, 200, 3) and "200×200" in image.label
    frustum = scene.get_handle_by_name("/tube/tip_camera")
    assert frustum is not None and frustum.visible
    wait_until(lambda: viewer.snapshot.time > 1.5, timeout=30, what="the stage to push")
    first, where, sim = image.image.copy(), np.array(frustum.position), viewer.snapshot.time
    updates, wall = len(viewer.image_updates), time.perf_counter()
    # 1 s of simulated time (the stage pushes 10 mm), however long a loaded machine takes,
    # and at least 1 s of wall time: flat out the sim runs 1.6-2.1x, and over a shorter
    # window one image more than the grid's mean reads as more than FRAME_HZ + 1 a second.
    wait_until(
        lambda: viewer.snapshot.time > sim + 1.0 and time.perf_counter() - wall >= 1.0,
        timeout=60,
        what="1 s simulated and 1 s of wall time",
    )
    elapsed = time.perf_counter() - wall
    rate = (len(viewer.image_updates) - updates) / elapsed
    moved = viewer.snapshot.time - sim
    # The image follows the run at the frame rate, whatever the sim pays for rendering it.
    made = moved * viewer.session.loop.rates["tip_camera"] / elapsed  # frames made a second
    print(f"tip camera: {rate:.1f} images/s of {made:.1f} made, sim {moved / elapsed:.2f}×")
    # How many frames a second the panel keeps up is a figure for `twin bench camera`, not
    # a timed assertion on a shared machine; it never shows more than the scene draws.
    assert rate <= FRAME_HZ + 1.0  # not more often than the scene is drawn
    assert np.abs(image.image.astype(int) - first).mean() > 1.0, "the image stands still"
    # The frustum rides on the tip: it went in with the stage, looking along the tube.
    viewer.pause()
    wait_until(lambda: drawn(viewer), what="the paused state drawn")
    snap, pose = viewer.snapshot, (np.array(frustum.position), np.array(frustum.wxyz))
    assert np.linalg.norm(pose[0] - where) > 3e-3  # ≥ 3 mm in ≥ 1 s at 10 mm/s
    plant = snap.session.loop.plant
    k = plant.model.camera(names.TIP_CAMERA).id
    np.testing.assert_allclose(snap.camera.position, plant.data.cam_xpos[k], atol=1e-12)
    np.testing.assert_allclose(pose[0], snap.camera.position, atol=1e-6)  # float32 on the wire
    assert np.linalg.norm(pose[0] - snap.truth.tip_position) < 3e-3
    # viser's frustum looks along its +z: MuJoCo's camera's -z, the tip link's axis (its x).
    look = vtf.SO3(pose[1]).as_matrix()[:, 2]
    np.testing.assert_allclose(look, -plant.data.cam_xmat[k].reshape(3, 3)[:, 2], atol=1e-5)
    np.testing.assert_allclose(
        vtf.SO3(pose[1]).as_matrix(),
        plant.data.cam_xmat[k].reshape(3, 3) @ MUJOCO_TO_VISER,
        atol=1e-5,
    )
    assert look @ snap.truth.link_rotations[-1][:, 0] > 0.99

    viewer.load(free_steering("long", "vertical"), running=False)  # no tip camera
    wait_until(lambda: drawn(viewer), what="the free tube drawn")
    assert scene.get_handle_by_name("/tube/tip_camera") is None
    assert viewer.snapshot.camera is None
    wait_until(lambda: image.label == NO_TIP_CAMERA, what="the panel says there is none")
