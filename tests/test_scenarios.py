"""Scenarios end to end through the CLI: outputs, metrics, tolerances, and bad input."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from twin import atomic
from twin.paths import DESIGNS, SCENARIOS

TWIN = [sys.executable, "-m", "twin.cli"]
HEADLINE = SCENARIOS / "vertical_square_15mT.toml"


def _not_json(constant: str) -> None:
    raise ValueError(f"{constant} is not JSON: a reader other than Python's refuses the file")


# JSON has no NaN or Infinity; Python's reader takes them unless told not to
STRICT = {"parse_constant": _not_json}


def twin(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*TWIN, *args], capture_output=True, text=True, cwd=cwd, timeout=900)


def timeseries(folder: Path) -> list[dict[str, str]]:
    with (folder / "timeseries.csv").open() as handle:
        return list(csv.DictReader(handle))


def short_scenario(tmp_path: Path, extra: str = "", name: str = "short_run", **fields) -> Path:
    """A quick vertical scenario (a constant field across the tube) with overrides."""
    values = {
        "name": f'"{name}"',
        "configuration": '"vertical"',
        "magnets": "2",
        "duration_s": "4",
        "manipulator": '"long"',
    }
    values.update(fields)
    body = "\n".join(f"{k} = {v}" for k, v in values.items())
    control = '[control]\nkind = "field"\npoints = [[0, 12, 0, -5]]\n'
    path = tmp_path / f"{name}.toml"
    path.write_text(f"{body}\n{extra}\n{control}")
    return path


def test_headline_scenario_end_to_end(tmp_path: Path) -> None:
    out = twin("run", str(HEADLINE), "--out", str(tmp_path / "out"), "--no-progress")
    assert out.returncode == 0, out.stderr
    folder = tmp_path / "out" / "vertical_square_15mT"
    assert sorted(p.name for p in folder.iterdir() if p.name != atomic.LEDGER) == [
        "metrics.json",
        "report.md",
        "shape.png",
        "timeseries.csv",
        "tip.png",
    ]
    metrics = json.loads((folder / "metrics.json").read_text())
    for axis in "xyz":
        assert 0 <= metrics["tip_error_mm"][axis]["mean"] < 0.5
    assert 0 <= metrics["shape_error_mm"]["mean"] < 0.3
    assert metrics["health"]["ok"] and metrics["health"]["saturated_fraction"] == 0
    assert metrics["real_time_factor"] > 0
    rows = timeseries(folder)
    assert len(rows) == 43 * 10  # one row per control tick
    # the tip travelled about a centimetre, so the small errors are not from standing still
    lateral = [float(r["plant_tip_y_mm"]) for r in rows[40:]]
    assert max(lateral) - min(lateral) > 8


def test_all_scenarios_write_table_two(all_runs: Path) -> None:
    table = (all_runs / "table2.md").read_text()
    scenarios = sorted(SCENARIOS.glob("*.toml"))
    assert len(scenarios) >= 15
    for path in scenarios:
        assert f"| {path.stem} |" in table
        metrics = json.loads((all_runs / path.stem / "metrics.json").read_text(), **STRICT)
        health = metrics["health"]
        if "navigation" in metrics:
            assert f"| {path.stem} | " in table.split("## Navigation")[1]
        assert health["ok"], (path.stem, health)
        assert not metrics["tolerance_failures"]
    assert "TROUBLE" not in table
    # the shipped static scenarios give the plant the model's parameters, and the table says so
    assert "a consistency check of the twin, not a reproduction" in table


def test_stiffer_plant_bends_less_and_the_error_grows(tmp_path: Path) -> None:
    runs = {}
    for scale in ("1.0", "1.2"):
        path = short_scenario(
            tmp_path, f"[mismatch]\nstiffness_scale = {scale}\n", name=f"k{scale}"
        )
        out = twin("run", str(path), "--out", str(tmp_path / "out"), "--no-progress")
        assert out.returncode == 0, out.stderr
        folder = tmp_path / "out" / f"k{scale}"
        last = timeseries(folder)[-1]  # settled under the constant field
        runs[scale] = [
            float(last[k]) for k in ("shape_error_mm", "plant_tip_x_mm", "model_tip_x_mm")
        ]
    (nominal_dd, nominal_plant, nominal_model), (stiff_dd, stiff_plant, stiff_model) = (
        runs["1.0"],
        runs["1.2"],
    )
    assert nominal_dd < 0.01 and abs(nominal_plant - nominal_model) < 0.01
    assert stiff_dd > 20 * nominal_dd
    assert stiff_model == nominal_model  # the model keeps the nominal design
    assert 0 < stiff_plant < nominal_plant  # the stiffer plant bends less


def test_flexures_held_on_stops_where_they_yield_are_trouble(tmp_path: Path) -> None:
    """A design with FoS < 1 sat on its stops for a whole run with a healthy report."""
    problems = {}
    for strength in ("345", "10"):  # MPa; σ_max on the stops is 48 MPa
        design = tmp_path / f"yield{strength}.toml"
        text = (DESIGNS / "long.toml").read_text()
        design.write_text(
            text.replace("yield_strength_MPa = 345", f"yield_strength_MPa = {strength}")
        )
        path = short_scenario(tmp_path, name=f"y{strength}", manipulator=f'"{design}"')
        out = twin("run", str(path), "--out", str(tmp_path / "out"), "--no-progress")
        assert out.returncode == 0, out.stderr
        health = json.loads((tmp_path / "out" / f"y{strength}" / "metrics.json").read_text())[
            "health"
        ]
        assert health["on_stop_fraction"] > 0.5
        problems[strength] = health["problems"]
    assert not any("yield" in p for p in problems["345"])
    said = "where they yield: the design's factor of safety there is 0.21"
    assert any(said in p for p in problems["10"]), problems["10"]


def test_declared_tolerance_failure_exits_non_zero(tmp_path: Path) -> None:
    path = short_scenario(
        tmp_path, "[mismatch]\nstiffness_scale = 1.5\n[tolerances]\nshape_error_mm = 0.01\n"
    )
    out = twin("run", str(path), "--out", str(tmp_path / "out"), "--no-progress")
    assert out.returncode == 1
    assert "FAILED short_run: shape_error_mm" in out.stderr
    assert (tmp_path / "out" / "short_run" / "metrics.json").exists()


BAD = {
    "malformed": ("name = [", "not valid TOML"),
    "unknown key": ('colour = "red"', "unknown key 'colour'"),
    "wrong type": ("duration_s = 'ten'", "duration_s"),
    "unknown manipulator": ('manipulator = "huge"', "unknown design 'huge'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenario_is_one_line_exit_two(tmp_path: Path, case: str) -> None:
    line, expected = BAD[case]
    path = tmp_path / "bad.toml"
    good = short_scenario(tmp_path).read_text()
    key = line.split("=")[0].strip()
    kept = [row for row in good.splitlines() if not row.startswith(f"{key} =")]
    path.write_text(line + "\n" + "\n".join(kept) if case != "malformed" else line)
    out = twin("run", str(path), "--out", str(tmp_path / "out"), "--no-progress")
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in out.stderr
    assert not (tmp_path / "out").exists()


def test_field_the_coils_cannot_make_is_refused(tmp_path: Path) -> None:
    path = short_scenario(tmp_path)
    path.write_text(path.read_text().replace("[[0, 12, 0, -5]]", "[[0, 400, 0, 0]]"))
    out = twin("run", str(path), "--out", str(tmp_path / "out"), "--no-progress")
    assert out.returncode == 2 and "coils cannot make" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_output_folder_non_root(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    out = twin("run", str(short_scenario(tmp_path)), "--out", str(locked / "x"), "--no-progress")
    assert out.returncode == 2 and "cannot create output folder" in out.stderr


def test_output_folder_under_a_file_is_refused(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    out = twin("run", str(short_scenario(tmp_path)), "--out", str(blocker / "x"), "--no-progress")
    assert out.returncode == 2 and "cannot create output folder" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
