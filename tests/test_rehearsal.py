"""A rehearsal (issue 14, "Rehearsal in the browser"), without a browser: the targets'
reached test, steering by hand and handing over to the autopilot without a jump, recording
the rehearsal in the viewer and replaying it headless to the same tip path, and the bad input
of `twin view --phantom`."""

from __future__ import annotations

import csv
import math
import shutil
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from test_viewer_app import wait_until

from twin.cli import run_cli
from twin.errors import TwinError
from twin.navigation.progress import reached_targets
from twin.navigation.replay import fingerprint, load_recording
from twin.paths import ASSETS, SCENARIOS
from twin.scenario.schema import Scenario, load_scenario
from twin.viewer import Session, Viewer, from_scenario
from twin.viewer.app import Start, opens_playing
from twin.viewer.rehearsal import phantom_scenario, scenario_toml
from twin.viewer.rehearsal_panel import FORCE_ABOVE, FORCE_OK, force_html


# The horizontal artery as shipped, without its tip camera (its render would cost the sim
# most of its speed) and `duration_s` long.
def artery_rehearsal(folder: Path, duration_s: float) -> Path:
    text = (SCENARIOS / "artery_horizontal.toml").read_text()
    text = text.replace("duration_s = 45", f"duration_s = {duration_s:g}")
    text = text.replace('name = "artery_horizontal"', 'name = "artery_rehearsal"')
    text = text.replace("[tip_camera]\nrate_hz = 20\n", "")
    assert "tip_camera" not in text and f"duration_s = {duration_s:g}" in text
    path = folder / "artery_rehearsal.toml"
    path.write_text(text)
    return path


def paused_artery(start: Callable[..., Viewer], folder: Path):
    """A 30 s artery rehearsal in a viewer, paused: the viewer, its panel, the rehearsal."""
    session = from_scenario(load_scenario(artery_rehearsal(folder, 30)))
    viewer = start(session, running=False)
    assert session.rehearsal is not None
    return viewer, viewer.controls.rehearsal, session.rehearsal


@pytest.fixture
def start() -> Iterator[Callable[..., Viewer]]:
    from test_viewer_app import free_port

    started: list[Viewer] = []

    def make(session: Session, **kwargs: object) -> Viewer:
        viewer = Viewer(session, port=free_port(), **kwargs)  # type: ignore[arg-type]
        started.append(viewer)
        return viewer

    yield make
    for viewer in started:
        viewer.close()


def test_a_target_is_reached_once_the_tip_has_stayed_within_reach_for_the_hold() -> None:
    targets = {"A": np.zeros(3), "B": np.array([0.01, 0.0, 0.0])}
    times = np.arange(0, 2.0, 0.05)
    # within 1 mm of A from 0.5 s to 0.9 s (0.4 s: short of the hold), then from 1.2 s on
    tips = [np.array([0.0 if 0.5 <= t < 0.9 or t >= 1.2 else 0.003, 0.0, 0.0]) for t in times]
    a, b = reached_targets(times, tips, targets, reach=1e-3, hold=0.5)
    assert a.reached and a.time == pytest.approx(1.7)  # 1.2 s + the 0.5 s hold
    assert a.closest == 0.0
    assert not b.reached and b.time is None and b.closest == pytest.approx(0.007)


def test_scenarios_written_back_as_toml_validate_to_the_same_scenario(tmp_path: Path) -> None:
    for scenario in (
        load_scenario(SCENARIOS / "heart_targets.toml"),
        phantom_scenario("heart", None, "B"),
        phantom_scenario("artery", "vertical", None),
    ):
        back = Scenario.model_validate(tomllib.loads(scenario_toml(scenario)))
        assert fingerprint(back) == fingerprint(scenario)
    heart = phantom_scenario("heart", None, "B")
    assert heart.control.targets == ["B", "A", "C"]  # type: ignore[union-attr]
    assert heart.configuration == "horizontal" and heart.manipulator == "combined"


def test_handing_over_and_taking_back_do_not_jump(tmp_path: Path) -> None:
    session = from_scenario(load_scenario(artery_rehearsal(tmp_path, 6)))
    loop, r = session.loop, session.rehearsal
    assert r is not None and r.controller.mode == "manual"
    r.controller.steer(angles=(math.radians(-8), math.radians(3)), stage=-0.041)
    loop.run(2.0, on_sample=session.on_sample)
    by_hand = loop.samples[-1].command
    assert by_hand.stage_target == pytest.approx(-0.041)
    r.controller.hand_over()
    loop.run(loop.control_period, on_sample=session.on_sample)
    first = loop.samples[-1].command
    # the autopilot goes on from the person's field: one tick's turn at most (60°/s × 50 ms)
    turn = math.acos(np.clip(first.field @ by_hand.field / np.linalg.norm(first.field) ** 2, -1, 1))
    assert turn <= math.radians(60) * loop.control_period + 1e-9
    assert np.linalg.norm(first.field) == pytest.approx(np.linalg.norm(by_hand.field))
    assert first.stage_target is not None and abs(first.stage_target + 0.041) < 1e-3
    loop.run(2.0, on_sample=session.on_sample)
    last = loop.samples[-1].command
    r.controller.take_back()
    steering = r.controller.steering
    assert steering.stage == pytest.approx(last.stage_target)
    loop.run(loop.control_period, on_sample=session.on_sample)
    resumed = loop.samples[-1].command
    # by hand again, from the autopilot's last field (its angles, not the wanted tip's)
    assert np.allclose(resumed.field, last.field, atol=2e-3 * np.linalg.norm(last.field))
    assert resumed.stage_target == pytest.approx(last.stage_target)
    assert r.controller.mode == "manual"


def test_a_rehearsal_recorded_in_the_viewer_replays_headless_to_the_same_tip_path(
    start: Callable[..., Viewer], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = load_scenario(artery_rehearsal(tmp_path, 5))
    session = from_scenario(scenario)
    # the viewer keeps a window of samples: here 40 of the run's 100, the recording all
    session.loop.keep_samples = 40
    session.loop.reset()
    viewer = start(session, speed=None, running=False)
    r = session.rehearsal
    assert r is not None
    r.controller.steer(angles=(math.radians(-12), 0.0), stage=-0.038)
    viewer.play()
    while viewer.snapshot.time < 1.5:
        r.controller.nudge(angles=(0.0, math.radians(0.5)))  # keys, as the sim runs
    viewer.hand_over()
    while viewer.snapshot.time < 3.0:
        pass
    viewer.take_back()
    r.controller.steer(stage_speed=2e-3)
    assert viewer.wait_finished(60)
    window = np.array([s.truth.tip_position for s in session.loop.samples])
    assert len(window) == 40
    path = tmp_path / "rehearsal.json"
    assert viewer.save_recording(path) == 100
    recording = load_recording(path)
    assert recording.rows[0, 0] == 0.0 and len(recording.rows) == 100

    out = tmp_path / "out"
    # 5 s reach none of the phantom's targets: the replay reports them missed (exit 1)
    assert run_cli(["run", "--replay", str(path), "--out", str(out), "--no-progress"]) == 1
    with (out / "artery_rehearsal" / "timeseries.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 100
    replayed = np.array([[float(row[f"plant_tip_{a}_mm"]) for a in "xyz"] for row in rows])
    # the CSV's 6 significant digits of mm resolve 0.1 µm
    assert np.abs(replayed[-40:] * 1e-3 - window).max() < 1e-6
    moved = np.linalg.norm(window[-1] - window[0])
    assert moved > 1e-3  # the path compared is not a tip standing still


def test_after_a_reset_the_panel_shows_the_steering_the_reset_restored(
    start: Callable[..., Viewer], tmp_path: Path
) -> None:
    viewer, panel, r = paused_artery(start, tmp_path)
    wait_until(lambda: panel.phantom.value == "artery", 10.0, "the panel's first refresh")
    start_steering = r.controller.steering
    for key in "IIIR":  # θ_y up three times, the stage on: as a person steers
        panel.press(key)
    assert panel.theta_y.value == round(math.degrees(start_steering.angles[0]) + 6.0, 1)
    viewer.reset()
    assert r.controller.steering == start_steering
    shown = (round(math.degrees(start_steering.angles[0]), 1), 0.0)
    wait_until(
        lambda: (panel.theta_y.value, panel.speed.value) == shown,
        10.0,
        "the sliders showing the restored steering",
    )


def test_a_steering_value_that_is_not_a_number_is_not_taken(tmp_path: Path) -> None:
    """The panel's boxes send what is typed: "nan" in |B| made the field NaN (the run then
    stopped, the plant non-finite). The steering keeps its value; the panel shows it back."""
    session = from_scenario(load_scenario(artery_rehearsal(tmp_path, 1)))
    assert session.rehearsal is not None
    controller = session.rehearsal.controller
    controller.steer(field=0.02, angles=(0.1, -0.1), stage=-0.03)
    kept = controller.steering
    controller.steer(field=math.nan)
    controller.steer(angles=(math.nan, 0.2))
    controller.steer(stage=math.inf)
    assert controller.steering == kept


def test_a_recording_is_saved_only_into_a_folder_that_exists(
    start: Callable[..., Viewer], tmp_path: Path
) -> None:
    """The path comes from a browser: it must not make folders on the server."""
    session = from_scenario(load_scenario(artery_rehearsal(tmp_path, 1)))
    viewer = start(session, speed=None, running=False)
    viewer.play()
    assert viewer.wait_finished(60)
    with pytest.raises(TwinError, match="does not exist"):
        viewer.save_recording(tmp_path / "no" / "such" / "rehearsal.json")
    assert not (tmp_path / "no").exists()


def test_twin_view_starts_a_phantom_rehearsal() -> None:
    session = Start(phantom="artery", target="external_end").session()
    assert session.rehearsal is not None
    # paused for the person who steers it; a scenario that is no rehearsal plays at once
    assert not opens_playing(session)
    assert opens_playing(Start(SCENARIOS / "closed_line_rig_6Hz.toml").session())
    assert session.rehearsal.targets.names == ("external_end", "internal_end")
    assert session.scenario.tip_camera is not None  # the live tip camera in the panel


def _outside_target(folder: Path) -> Path:
    phantom = folder / "artery"
    shutil.copytree(ASSETS / "phantoms" / "artery", phantom)
    toml = phantom / "phantom.toml"
    toml.write_text(
        toml.read_text().replace("[targets_mm]", "[targets_mm]\noutside = [20.0, 30.0, 0.0]")
    )
    return phantom


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--phantom", "nosuch"], "neither a shipped phantom"),
        (["--phantom", "artery", "--target", "apex"], "no target 'apex' (it has: internal_end"),
        (["--phantom", "artery", "--placement", "sideways"], "no placement 'sideways'"),
        (["--target", "A"], "add --phantom"),
        (["--phantom", "heart", str(SCENARIOS / "heart_targets.toml")], "not both"),
        (["--phantom", "{outside}", "--target", "outside"], "outside its lumen"),
    ],
)
def test_twin_view_refuses_bad_rehearsal_input_in_one_line(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [str(_outside_target(tmp_path)) if a == "{outside}" else a for a in args]
    assert run_cli(["view", "--port", "1", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_the_wall_force_turns_red_above_its_limit() -> None:
    assert FORCE_OK in force_html(0.49, 0.5) and 'data-above="false"' in force_html(0.49, 0.5)
    assert FORCE_ABOVE in force_html(0.51, 0.5) and "ABOVE" in force_html(0.51, 0.5)


def test_the_panels_keys_steer_and_another_phantom_reloads_the_session(
    start: Callable[..., Viewer], tmp_path: Path
) -> None:
    viewer, panel, r = paused_artery(start, tmp_path)
    panel.press("I")
    panel.press("I")
    panel.press("J")
    panel.press("R")
    assert np.allclose(np.degrees(r.controller.steering.angles), (4.0, -2.0))
    assert r.controller.steering.stage_speed == pytest.approx(1e-3)
    assert (panel.theta_y.value, panel.theta_z.value, panel.speed.value) == (4.0, -2.0, 1.0)
    panel.press("X")
    assert r.controller.steering.stage_speed == 0.0
    panel.press("P")
    assert r.controller.mode == "autopilot"
    panel.press("I")  # steering keys wait while the autopilot steers
    assert np.allclose(np.degrees(r.controller.steering.angles), (4.0, -2.0))

    # The viewer's GUI thread refreshes the panel (GUI_HZ): wait for it, not call it beside it
    wait_until(
        lambda: panel.phantom.value == "artery" and "heart" in panel.phantom.options,
        10.0,
        "the panel showing the artery",
    )
    panel.select_phantom("heart")
    loaded = viewer.session
    assert loaded.rehearsal is not None and loaded.rehearsal is not r  # a new session
    assert loaded.scenario.navigated().label == "heart"
    assert loaded.scenario.navigated().placement == "horizontal"  # kept from the artery's
    assert viewer.controls.scenario.value == loaded.scenario.name
    wait_until(lambda: panel.target.options == ("A", "B", "C"), 10.0, "the heart's targets")
    labels = ["A ▶ steered for", "B ○", "C ○"]
    wait_until(lambda: [label.text for label in panel._labels] == labels, 10.0, "their labels")
