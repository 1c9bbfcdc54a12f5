"""Navigation rehearsal headless (paper IV-C, Fig. 9): routes along the phantoms' centrelines,
estimates that know where the stage put the base, the autopilot reaching every shipped
target, the navigation metrics, record and replay, and bad input."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from twin.cli import run_cli
from twin.design import load_design
from twin.estimator.model import ModelEstimator
from twin.field import load_calibration
from twin.loop import Readings
from twin.model.chain import build_chain
from twin.model.mjcf import mount_rotation
from twin.navigation.metrics import progress_in_lumen, scenario_routes
from twin.navigation.progress import reached_targets
from twin.navigation.replay import Recording, load_recording
from twin.navigation.route import route_to
from twin.paths import DESIGNS, SCENARIOS
from twin.phantoms.library import PHANTOMS, load_phantom
from twin.phantoms.part import placed
from twin.quasistatic import QuasiStaticModel
from twin.scenario.build import build_loop
from twin.scenario.run import prepare
from twin.scenario.schema import fingerprint, load_scenario
from twin.sensors.stage import STAGE, StageReading

NAVIGATION = ["heart_targets", "artery_vertical", "artery_horizontal"]


def test_a_route_follows_the_lumen_from_the_entry_into_the_targets_branch() -> None:
    phantom = load_phantom("artery")
    part = placed(phantom, "horizontal")
    lumen = part.world(phantom.centreline)
    for target, branch in (("internal_end", "internal"), ("external_end", "external")):
        route = route_to(part, target)
        np.testing.assert_allclose(route.end, part.world(phantom.targets[target][None])[0])
        inside = route.points[1:-1]  # between the approach in front and the target itself
        nearest = np.linalg.norm(inside[:, None] - lumen[None], axis=2).min(axis=1)
        assert nearest.max() < 1e-9, "the route runs on the centreline samples"
        own = part.world(phantom.branch_centreline(branch))
        other = "external" if branch == "internal" else "internal"
        others = part.world(phantom.branch_centreline(other))[5:]  # past the fork
        assert np.linalg.norm(route.points[-2] - own, axis=1).min() < 1e-9
        assert np.linalg.norm(inside[:, None] - others[None], axis=2).min() > 1e-3
        # progress is 0 in front of the entry, rises along the route, 1 at the target
        along = [route.progress(p) for p in route.points]
        assert along[0] == 0 and along[-1] == pytest.approx(1) and np.all(np.diff(along) > 0)


def test_a_target_a_hair_off_its_centreline_sample_leaves_no_stub_to_aim_along() -> None:
    """Targets and centreline are stored to different precision: a target 50 nm off its
    sample left a stub segment pointing anywhere, and the route's last segment extends
    without end, so a tip off the route could project past the target (progress 1 at rest).
    Here the stub would point at a tip resting 3 mm below the route's start: it must read 0."""
    from dataclasses import replace

    from twin.navigation.route import APPROACH

    phantom = load_phantom("artery")
    sample = phantom.centreline[phantom.branch == phantom.branch[-1]][-1]
    start = phantom.entry_position - APPROACH * phantom.entry_rotation[:, 0]
    resting = start - 3e-3 * phantom.entry_rotation[:, 2]  # phantom frame
    towards = resting - sample
    near = sample + 5e-8 * towards / np.linalg.norm(towards)
    part = placed(replace(phantom, targets={"near": near}), "horizontal")
    route = route_to(part, "near")
    np.testing.assert_allclose(route.end, part.world(near[None])[0], atol=1e-12)
    assert route.progress(part.world(resting[None])[0]) == 0.0
    along = [route.progress(p) for p in route.points]
    assert np.all(np.diff(along) > 0)
    assert np.linalg.norm(np.diff(route.points, axis=0), axis=1).min() > 0.1e-3


def test_progress_counts_only_a_tip_inside_the_lumen() -> None:
    """A tube that slid under the phantom read 43 % of the way along its route."""
    route = route_to(placed(load_phantom("artery"), "horizontal"), "internal_end")
    half = route.point_at(route.length / 2)
    assert progress_in_lumen(route, np.array([half])) == pytest.approx(0.5, abs=0.01)
    beneath = half - np.array([0.0, 0.0, 0.03])  # 30 mm under it, outside the wall
    assert progress_in_lumen(route, np.array([beneath])) == 0.0
    assert progress_in_lumen(route, np.array([beneath, route.points[0]])) == 0.0


def test_a_target_outside_the_lumen_is_refused() -> None:
    from dataclasses import replace

    from twin.errors import TwinError

    phantom = load_phantom("heart")
    outside = replace(phantom, targets={"X": np.array([0.02, 0.03, 0.0])})
    with pytest.raises(TwinError, match=r"target 'X' lies [\d.]+ mm outside its lumen"):
        route_to(placed(outside, "horizontal"), "X")


def test_the_model_estimate_moves_with_the_stage_encoder() -> None:
    """The stage translates the base along its axis: the model's shape with the encoder at
    p is its shape at 0 moved by p along the axis (in a uniform field; here no field)."""
    chain = build_chain(load_design("combined"), magnet_count=2)
    field_map = load_calibration()
    estimator = ModelEstimator(QuasiStaticModel(chain, "planar", "horizontal"), field_map)
    at_zero = estimator.update(0.0, Readings(), np.zeros(3))
    moved = estimator.update(
        0.0, Readings({STAGE.name: StageReading(0.0, -0.03, 0.0)}), np.zeros(3)
    )
    axis = mount_rotation("horizontal")[:, 0]
    np.testing.assert_allclose(moved.tip_position, at_zero.tip_position - 0.03 * axis, atol=1e-9)
    np.testing.assert_allclose(moved.tip_rotation, at_zero.tip_rotation, atol=1e-9)


def test_reached_needs_the_hold() -> None:
    times = np.arange(0, 3, 0.05)
    distance = np.where((times >= 1.0) & (times < 1.3), 0.001, 0.01)  # 0.3 s inside
    tips = distance[:, None] * np.array([[1.0, 0.0, 0.0]])
    (state,) = reached_targets(times, tips, {"T": np.zeros(3)}, 2e-3, 0.5)
    assert not state.reached and state.closest == pytest.approx(0.001)
    tips[(times >= 2.0) & (times < 2.6)] = [0.0015, 0.0, 0.0]  # 0.6 s inside
    (state,) = reached_targets(times, tips, {"T": np.zeros(3)}, 2e-3, 0.5)
    assert state.reached and state.time == pytest.approx(2.5)


@pytest.mark.parametrize("name", NAVIGATION)
def test_the_autopilot_reaches_every_shipped_target_headless(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    path = SCENARIOS / f"{name}.toml"
    assert run_cli(["run", str(path), "--out", str(tmp_path), "--no-progress"]) == 0
    folder = tmp_path / name
    metrics = json.loads((folder / "metrics.json").read_text())
    nav = metrics["navigation"]
    declared = load_scenario(path).control.targets  # type: ignore[union-attr]
    assert [t["name"] for t in nav["targets"]] == declared
    assert nav["success_rate"] == 1.0 and all(t["closest_mm"] < 2.0 for t in nav["targets"])
    times = [t["time_s"] for t in nav["targets"]]
    assert times == sorted(times), "the targets are reached in their declared order"
    assert nav["path_ratio"] > 0.95 and nav["path_length_mm"] > 60
    assert nav["stage_travel_mm"] > 50  # the stage pushed the tube in from -45 mm
    assert nav["collider"].endswith("ring_hulls")
    assert 0 <= nav["wall_force_N"]["mean"] <= nav["wall_force_N"]["max"]
    assert metrics["health"]["max_penetration_mm"] <= 0.5
    assert not metrics["health"]["mujoco_warnings"] and not metrics["health"]["non_finite"]
    # what the rig would see: the fused estimate stayed within a few mm of the truth
    assert metrics["estimate_error_mm"]["fusion"]["mean"] < 2.0
    # and its shape followed the tube: the fibre's, which feels the walls the model does not
    shape = metrics["estimate_shape_error_mm"]
    assert shape["fusion"]["mean"] < min(1.0, shape["model"]["mean"])
    for figure in ("navigation.png", "path_3d.png", "tip_camera_strip.png", "tip_camera.mp4"):
        assert (folder / figure).stat().st_size > 1000
    assert "| A | yes |" in (folder / "report.md").read_text() or name != "heart_targets"


def test_a_missed_target_fails_the_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Eight seconds are not enough to reach A: exit status 1, and the run says so."""
    text = (SCENARIOS / "heart_targets.toml").read_text()
    text = text.replace("duration_s = 30", "duration_s = 8").replace("[tip_camera]\n", "")
    text = text.replace("rate_hz = 20\n", "")
    path = tmp_path / "short.toml"
    path.write_text(text)
    capsys.readouterr()
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "FAILED heart_targets: target A missed" in err
    metrics = json.loads((tmp_path / "out" / "heart_targets" / "metrics.json").read_text())
    assert [t["reached"] for t in metrics["navigation"]["targets"]] == [False] * 3
    assert metrics["navigation"]["success_rate"] == 0


def short_heart(tmp_path: Path, seconds: float = 6.0) -> Path:
    text = (SCENARIOS / "heart_targets.toml").read_text()
    text = text.replace("duration_s = 30", f"duration_s = {seconds:g}")
    text = text[: text.index("[tip_camera]")]
    path = tmp_path / "heart.toml"
    path.write_text(text)
    return path


def test_a_recorded_rehearsal_replays_to_the_same_trajectory(tmp_path: Path) -> None:
    """The autopilot's run recorded and replayed (headless, by the CLI and in process):
    the same commands at the same ticks give the same tip path, to 1e-6 m."""
    path = short_heart(tmp_path)
    scenario = load_scenario(path)
    loop = build_loop(scenario)
    loop.run(scenario.duration_s)
    recording = Recording.of(scenario, path.read_text(), loop.control_period, loop.samples)
    recording.save(tmp_path / "rehearsal.json")
    recorded = np.array([s.truth.tip_position for s in loop.samples])
    assert np.ptp(recorded[:, 0]) > 0.01  # the tube moved: a real trajectory to match

    replay = prepare(tmp_path / "rehearsal.json", replay=True)
    replay.loop.run(scenario.duration_s)
    replayed = np.array([s.truth.tip_position for s in replay.loop.samples])
    assert replayed.shape == recorded.shape
    assert np.abs(replayed - recorded).max() <= 1e-6

    out = tmp_path / "out"
    args = ["run", "--replay", str(tmp_path / "rehearsal.json"), "--out", str(out)]
    assert run_cli([*args, "--no-progress"]) == 1  # 6 s reach no target: exit 1
    metrics = json.loads((out / "heart_targets" / "metrics.json").read_text())
    assert metrics["navigation"]["driver"] == f"replay of {tmp_path / 'rehearsal.json'}"
    rows = np.loadtxt(out / "heart_targets" / "timeseries.csv", delimiter=",", skiprows=1)
    header = (out / "heart_targets" / "timeseries.csv").read_text().splitlines()[0].split(",")
    columns = [header.index(f"plant_tip_{a}_mm") for a in "xyz"]
    np.testing.assert_allclose(rows[:, columns] * 1e-3, recorded, atol=1e-6)


def test_a_recording_is_refused_once_the_phantom_it_names_changed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The fingerprint held the scenario's text alone: a phantom folder imported anew with
    a narrower lumen replayed 21.6 mm off its recording, with a healthy report."""
    heart = tmp_path / "heart"
    shutil.copytree(PHANTOMS / "heart", heart)
    path = short_heart(tmp_path, 1.0)
    path.write_text(path.read_text().replace('name = "heart"', f'path = "{heart}"'))
    scenario = load_scenario(path)
    loop = build_loop(scenario)
    loop.run(scenario.duration_s)
    recording = tmp_path / "rec.json"
    Recording.of(scenario, path.read_text(), loop.control_period, loop.samples).save(recording)
    args = ["run", "--replay", str(recording), "--out", str(tmp_path / "out"), "--no-progress"]
    meta = heart / "phantom.toml"
    shipped = meta.read_text()
    meta.write_text(shipped.replace('geometry_hash = "', 'geometry_hash = "0', 1))  # re-imported
    capsys.readouterr()
    assert run_cli(args) == 2
    assert "was recorded for another scenario" in capsys.readouterr().err
    meta.write_text(shipped)
    assert run_cli(args) == 1  # as it was: it replays (and, 1 s long, reaches no target)


def test_a_design_file_changed_changes_the_scenarios_fingerprint(tmp_path: Path) -> None:
    """What a recording and a sweep's resume are checked against."""
    design = tmp_path / "mine.toml"
    design.write_text((DESIGNS / "long.toml").read_text())
    scenario = tmp_path / "s.toml"
    text = (SCENARIOS / "vertical_square_15mT.toml").read_text()
    scenario.write_text(text.replace('manipulator = "long"', f'manipulator = "{design}"'))
    before = fingerprint(load_scenario(scenario))
    design.write_text(
        design.read_text().replace("yield_strength_MPa = 345", "yield_strength_MPa = 340")
    )
    assert fingerprint(load_scenario(scenario)) != before


def test_a_scenario_names_its_recording(tmp_path: Path) -> None:
    path = short_heart(tmp_path, 2.0)
    scenario = load_scenario(path)
    loop = build_loop(scenario)
    loop.run(scenario.duration_s)
    Recording.of(scenario, path.read_text(), loop.control_period, loop.samples).save(
        tmp_path / "rec.json"
    )
    named = path.read_text().replace(
        'kind = "navigation"', 'kind = "navigation"\nreplay = "rec.json"'
    )
    (tmp_path / "named.toml").write_text(named.replace('name = "heart_targets"', 'name = "again"'))
    again = prepare(tmp_path / "named.toml")
    again.loop.run(scenario.duration_s)
    first = np.array([s.truth.tip_position for s in loop.samples])
    # the viewer opens it as the replay too, not as a rehearsal the autopilot steers
    from twin.navigation.replay import ReplayDriver
    from twin.viewer.session import from_scenario

    session = from_scenario(load_scenario(tmp_path / "named.toml"), folder=tmp_path)
    assert isinstance(session.loop.controller, ReplayDriver) and session.rehearsal is None
    np.testing.assert_array_equal(
        np.array([s.truth.tip_position for s in again.loop.samples]), first
    )


def edit(change):
    """A damage done to the parsed recording, written back as JSON."""

    def damage(text: str) -> str:
        body = json.loads(text)
        change(body)
        return json.dumps(body)

    return damage


@pytest.mark.parametrize(
    ("damage", "pattern"),
    [
        (lambda text: text[: len(text) // 2], "corrupt or truncated"),
        (edit(lambda body: body.update(format="x")), "not a twin-rehearsal/1 file"),
        (edit(lambda body: body["commands"][3].__setitem__(1, "a")), "non-number"),
        (edit(lambda body: body["commands"][3].__setitem__(0, 0.17)), "one per control tick"),
        (edit(lambda body: body["commands"].pop(4)), "one per control tick"),
        (edit(lambda body: body["commands"][2].__setitem__(2, math.nan)), "NaN or infinity"),
        (edit(lambda body: body["commands"][2].__setitem__(8, math.inf)), "NaN or infinity"),
        (edit(lambda body: body["commands"][2].__setitem__(8, True)), "non-number"),
        (edit(lambda body: body["commands"][2].__setitem__(8, 0.2)), "200 mm is off the stage"),
        # an amplifier cannot drive 791 A: no rig made this recording
        (edit(lambda body: body["commands"][5].__setitem__(2, 791.0)), "pair 2 for 791 A"),
        # it replayed, and its 1e9 mT was written to the time series and plotted
        (edit(lambda body: body["commands"][5].__setitem__(4, 1e6)), "field is 1e+09 mT"),
        (
            edit(
                lambda body: body.update(
                    scenario_toml=body["scenario_toml"].replace("field_mT = 50", "field_mT = 45")
                )
            ),
            "recorded for another scenario",
        ),
    ],
)
def test_a_bad_recording_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], damage, pattern: str
) -> None:
    path = short_heart(tmp_path, 0.5)
    scenario = load_scenario(path)
    loop = build_loop(scenario)
    loop.run(scenario.duration_s)
    good = tmp_path / "good.json"
    Recording.of(scenario, path.read_text(), loop.control_period, loop.samples).save(good)
    assert load_recording(good).rows.shape == (10, 9)
    bad = tmp_path / "bad.json"
    bad.write_text(damage(good.read_text()))
    capsys.readouterr()
    out = tmp_path / "out"
    assert run_cli(["run", "--replay", str(bad), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and pattern in lines[0], lines
    assert not out.exists()


BAD_NAVIGATION = [
    ('targets = ["A", "Z"]', "has no target 'Z'"),
    ('targets = ["A"]\nphantom = "liver"', "control.phantom = 'liver'"),
    ("targets = []", "targets"),
]


@pytest.mark.parametrize(("line", "pattern"), BAD_NAVIGATION)
def test_bad_navigation_input_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str, pattern: str
) -> None:
    text = short_heart(tmp_path).read_text().replace('targets = ["A", "B", "C"]', line)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    capsys.readouterr()
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and pattern in lines[0], lines
    assert not (tmp_path / "out").exists()


def test_navigation_without_a_stage_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = short_heart(tmp_path).read_text()
    text = text.replace(
        'rig = "feasibility"', 'manipulator = "combined"\nmagnets = 2\nconfiguration = "horizontal"'
    ).replace("[stage]\nstart_mm = -45", "")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    capsys.readouterr()
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "add [stage]" in capsys.readouterr().err


def test_every_shipped_navigation_route_starts_in_front_of_the_entry() -> None:
    for name in NAVIGATION:
        scenario = load_scenario(SCENARIOS / f"{name}.toml")
        for route in scenario_routes(scenario):
            assert math.isinf(route.radius[0]) and route.length > 0.05


def test_the_autopilot_backs_off_when_the_wall_pushes_back_and_then_goes_on() -> None:
    """A load-cell reading over the limit: the stage set point retreats `back_off` at full
    speed, then the autopilot pushes on again; the estimate alone drives it."""
    from twin.loop import Estimate
    from twin.navigation.autopilot import Autopilot, AutopilotSettings
    from twin.scenario.parts import build_parts

    scenario = load_scenario(SCENARIOS / "heart_targets.toml")
    parts = build_parts(scenario)
    routes = scenario_routes(scenario)
    settings = AutopilotSettings(field=0.05, force_limit=0.5, back_off=3e-3, speed=5e-3)
    dt = 0.05
    pilot = Autopilot(
        routes, settings, dt, mount_rotation("horizontal"), parts.field_map, parts.limits, 0.0
    )
    route = routes[0]
    tip = route.point_at(30e-3)  # inside the aorta, on the route, pointing along it
    rotation = np.eye(3)

    def command(t: float, position: float, force: float) -> float:
        reading = StageReading(t, position, force)
        estimate = Estimate(
            time=t,
            tip_position=tip,
            tip_rotation=rotation,
            segment_positions=np.zeros((1, 3)),
            magnet_positions=tip[None],
            readings=Readings({STAGE.name: reading}),
        )
        target = pilot.update(t, estimate).stage_target
        assert target is not None
        return target

    position, targets = 0.0, []
    for k in range(60):  # 3 s: free, then 0.1 s of a 0.8 N push-back at 1.5 s
        t = 1.0 + k * dt
        force = 0.8 if 1.5 <= t < 1.6 else 0.0
        position = command(t, position, force)  # the stage follows its set point
        targets.append(position)
    targets = np.array(targets)
    times = 1.0 + dt * np.arange(60)
    assert np.all(np.diff(targets[times < 1.5]) > 0), "it pushes in while the way is free"
    backing = (times >= 1.5) & (times < 1.5 + 3e-3 / 5e-3)
    assert np.all(np.diff(targets[backing]) < 0), "it backs off when the wall pushes back"
    assert targets[backing].min() == pytest.approx(targets[times < 1.5].max() - 3e-3, abs=3e-4)
    assert targets[-1] > targets[backing].min() + 1e-3, "and then goes on"
