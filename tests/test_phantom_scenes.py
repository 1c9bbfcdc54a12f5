"""Scenes with phantoms and the insertion stage, built from scenario files: they compile and
step, the stage keeps its speed limit, runs report wall contact, bad phantoms are refused."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from twin.cli import run_cli
from twin.model import names
from twin.phantoms import names as phantom_names
from twin.scenario.build import build_loop
from twin.scenario.schema import load_scenario

RETRACTED = -31.28  # mm: the shipped placements put the entry just beyond the retracted tip


def scenario(tmp_path: Path, body: str, name: str = "scene") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'rig = "feasibility"\nname = "{name}"\nfidelity = "planar"\n{body}')
    return path


ARTERY = f"""duration_s = 4
[control]
kind = "field"
points = [[0, 30, 0, 0], [2, 25, 0, 15], [4, 25, 10, 15]]
[stage]
start_mm = {RETRACTED}
schedule = [[0, {RETRACTED}], [1, {RETRACTED}], [4, -5]]
[[phantom]]
name = "artery"
placement = "horizontal"
"""


def test_a_phantom_scenario_runs_headless_and_reports_wall_contact(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = scenario(tmp_path, ARTERY)
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    folder = tmp_path / "out" / "scene"
    metrics = json.loads((folder / "metrics.json").read_text())
    wall = metrics["wall_contact"]
    assert wall["representation"] == "artery: ring_hulls"
    assert 0 <= wall["force_N"]["mean"] <= wall["force_N"]["max"] < 10
    assert wall["force_limit_N"] == 0.5 and wall["penetration_limit_mm"] == 0.5
    assert "Wall contact (artery: ring_hulls)" in (folder / "report.md").read_text()
    with (folder / "timeseries.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    stage = np.array([float(r["stage_mm"]) for r in rows])
    assert stage[0] == pytest.approx(RETRACTED, abs=0.05)
    assert stage[-1] > RETRACTED + 20  # it pushed the tube in at 10 mm/s from t = 1 s
    assert all(float(r["wall_force_N"]) >= 0 for r in rows)


@pytest.mark.parametrize("speed", [10.0, 25.0])
def test_the_stage_follows_its_target_within_its_speed_limit(tmp_path: Path, speed: float) -> None:
    """A target stepped 40 mm ahead: the slide gets there at the drive's speed limit, never
    faster, and then holds it."""
    path = scenario(
        tmp_path,
        f"""duration_s = 6
[control]
kind = "field"
points = [[0, 30, 0, 0]]
[stage]
start_mm = -20
max_speed_mm_per_s = {speed}
schedule = [[0, -20], [0.5, -20], [0.5001, 20]]
""",
    )
    loop = build_loop(load_scenario(path))
    loop.run(6.0)
    times = np.array([s.truth.time for s in loop.samples])
    stage = np.array([s.truth.stage_position for s in loop.samples])
    velocity = np.diff(stage) / np.diff(times)
    assert velocity.max() <= speed * 1e-3 * 1.01
    assert velocity.max() >= speed * 1e-3 * 0.9  # it does move at its limit
    travel_time = 40.0 / speed
    settled = times >= 0.5 + travel_time + 0.2
    np.testing.assert_allclose(stage[settled], 20e-3, atol=0.1e-3)
    assert loop.health.as_dict()["ok"]


@pytest.mark.parametrize(
    ("phantom", "placement", "configuration"),
    [
        ("artery", "horizontal", "horizontal"),
        ("artery", "vertical", "vertical"),
        ("heart", "horizontal", "horizontal"),
    ],
)
def test_every_phantom_scene_steps_under_random_fields_and_stage_motion(
    tmp_path: Path, phantom: str, placement: str, configuration: str
) -> None:
    rng = np.random.default_rng(7)
    times = np.linspace(0, 3, 7)
    fields = [[t, *(25 * rng.uniform(-1, 1, 3)).round(2)] for t in times.tolist()]
    stage = [[t, round(RETRACTED + float(rng.uniform(0, 30)), 2)] for t in times.tolist()]
    fields = [[float(v) for v in row] for row in fields]
    path = tmp_path / "random.toml"
    path.write_text(
        f"""name = "random"
manipulator = "combined"
magnets = 2
fidelity = "planar"
configuration = "{configuration}"
duration_s = 3
[control]
kind = "field"
points = {fields}
[stage]
start_mm = {RETRACTED}
schedule = {stage}
[[phantom]]
name = "{phantom}"
placement = "{placement}"
"""
    )
    loop = build_loop(load_scenario(path))
    model = loop.plant.model
    assert model.body(phantom_names.body(phantom)).id > 0
    assert model.sensor(names.WALL_FORCE).id >= 0
    assert loop.run(3.0)
    health = loop.health
    assert not health.mujoco_warnings and not health.non_finite
    assert np.ptp([s.truth.stage_position for s in loop.samples]) > 5e-3  # the stage moved


BAD_PHANTOMS = [
    ('name = "nosuch"\nplacement = "horizontal"', "nosuch"),
    ('path = "no/such/folder"\nplacement = "horizontal"', "no/such/folder"),
    ('name = "artery"\nplacement = "upside_down"', "no placement 'upside_down'"),
    ('name = "artery"\npath = "x"\nplacement = "horizontal"', "exactly one of name"),
    ('name = "artery"', "exactly one of placement"),
    ('name = "artery"\nposition_mm = [0, 0, 60]', "outside the PaCMag workspace"),
    ('name = "artery"\nposition_mm = [0, 0, nan]', "finite"),
]


@pytest.mark.parametrize(("table", "pattern"), BAD_PHANTOMS)
def test_a_bad_phantom_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, pattern: str
) -> None:
    body = ARTERY.split("[[phantom]]")[0] + "[[phantom]]\n" + table + "\n"
    path = scenario(tmp_path, body)
    capsys.readouterr()
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and pattern in lines[0], lines
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_phantom_the_tube_pierces_at_rest_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The vertical artery moved 7 mm sideways: its wall runs through the hanging tube."""
    path = tmp_path / "pierced.toml"
    path.write_text(
        """name = "pierced"
manipulator = "combined"
magnets = 2
fidelity = "planar"
configuration = "vertical"
duration_s = 1
[control]
kind = "field"
points = [[0, 0, 0, -20]]
[stage]
[[phantom]]
name = "artery"
position_mm = [7, 0, 30.28]
orientation_deg = [0, 90, 0]
"""
    )
    capsys.readouterr()
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    line = capsys.readouterr().err.strip()
    assert "phantom 'artery' cuts into the tube at rest" in line and "stage.start_mm" in line
    path.write_text(path.read_text().replace("[stage]", "[stage]\nstart_mm = -35"))
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 0


def test_contact_limits_without_a_phantom_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    body = ARTERY.split("[[phantom]]")[0] + "[contact]\nforce_limit_N = 1\n"
    capsys.readouterr()
    assert run_cli(["run", str(scenario(tmp_path, body)), "--out", str(tmp_path)]) == 2
    assert "add a [[phantom]]" in capsys.readouterr().err


def test_two_phantoms_apart_share_the_scene_and_overlapping_ones_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    heart = (
        '[[phantom]]\nname = "heart"\nposition_mm = [-30, {y}, 0]\norientation_deg = [0, 0, 0]\n'
    )
    loop = build_loop(load_scenario(scenario(tmp_path, ARTERY + heart.format(y=25))))
    model = loop.plant.model
    hulls = {model.geom(phantom_names.hull_geom(name, 0)).id for name in ("artery", "heart")}
    assert len(hulls) == 2  # both phantoms' colliders are in the scene
    capsys.readouterr()  # the heart moved onto the artery: each ran as if the other were not
    path = scenario(tmp_path, ARTERY + heart.format(y=0), name="overlap")
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "phantoms 'artery' and 'heart' overlap at" in capsys.readouterr().err
