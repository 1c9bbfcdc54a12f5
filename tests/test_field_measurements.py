"""`twin field fit --measurements`: the coil field fitted to probe readings as a lab takes
them — one row per reading, the currents mixed — here sampled from the Biot–Savart truth
with the shipped plan's probe noise (0.05 mT) and position error (0.1 mm)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from twin.cli import run_cli
from twin.field import BiotSavartField, load_calibration, load_coils
from twin.field.calibration import read_calibration, sample_cylinder
from twin.field.measured import CURRENTS, FIELD, POSITION
from twin.field.validation import compare

ROWS = 3000  # the shipped fit used 600 points × 6 current vectors = 3600 readings
HEADER = ",".join((*POSITION, *CURRENTS, *FIELD))


def _probe_csv(rows: int, seed: int) -> str:
    coils = load_coils()
    rng = np.random.default_rng(seed)
    nominal = sample_cylinder(rows, coils.workspace_radius, coils.workspace_height, rng)
    actual = nominal + rng.normal(0, 1e-4, nominal.shape)
    currents = coils.current_limits * rng.uniform(-1, 1, (rows, 3))  # all three pairs on
    fields = np.einsum("nij,nj->ni", BiotSavartField(coils).unit_field(actual), currents)
    fields += rng.normal(0, 5e-5, fields.shape)
    table = np.hstack([1e3 * nominal, currents, 1e3 * fields])
    return HEADER + "\n" + "\n".join(",".join(f"{v:.6f}" for v in row) for row in table) + "\n"


@pytest.fixture(scope="module")
def probe_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("probe") / "probe.csv"
    path.write_text(_probe_csv(ROWS, seed=5))
    return path


def test_a_fit_to_measurements_recovers_the_shipped_accuracy(
    probe_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "lab.json"
    args = ["field", "fit", "--measurements", str(probe_file), "--out", str(out), "--json"]
    assert run_cli(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["held_out_rows"] == round(0.2 * ROWS)
    assert report["fitted_rows"] == ROWS - report["held_out_rows"]
    # On held-out readings the error is the probe's own noise, 0.05 mT per component.
    assert 0.05 * np.sqrt(3) * 0.8 < report["rms_error_mT"] < 0.05 * np.sqrt(3) * 1.3
    fitted = read_calibration(out)
    assert fitted.source.startswith(f"measurements {probe_file.name}")
    coils = load_coils()
    lab, shipped = compare(fitted.field, coils, 1000), compare(load_calibration(), coils, 1000)
    print(
        f"vs truth: measured fit RMS {lab['rms_error_percent']:.3f} % max "
        f"{lab['max_error_percent']:.3f} %; shipped RMS {shipped['rms_error_percent']:.3f} % "
        f"max {shipped['max_error_percent']:.3f} %"
    )
    assert lab["rms_error_percent"] < 1.5 * shipped["rms_error_percent"]
    assert lab["max_error_percent"] < 2 * shipped["max_error_percent"]


def test_baseline_readings_at_zero_current_do_not_inflate_the_percentages(
    probe_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A lab also records the probe with the coils off (|B| ~ its noise): dividing its error
    by that |B| made the held-out RMS 18.8 % for a fit as good as without them (0.22 %)."""
    rng = np.random.default_rng(2)
    coils = load_coils()
    where = sample_cylinder(100, coils.workspace_radius, coils.workspace_height, rng)
    noise = rng.normal(0, 5e-5, where.shape)
    zero = np.hstack([1e3 * where, np.zeros((100, 3)), 1e3 * noise])
    lines = [",".join(f"{v:.6f}" for v in row) for row in zero]
    path = tmp_path / "with_baseline.csv"
    path.write_text(probe_file.read_text() + "\n".join(lines) + "\n")
    reports = []
    for source in (probe_file, path):
        args = ["field", "fit", "--measurements", str(source), "--out", str(tmp_path / "a.json")]
        (tmp_path / "a.json").unlink(missing_ok=True)
        assert run_cli([*args, "--json"]) == 0
        reports.append(json.loads(capsys.readouterr().out))
    clean, baseline = reports
    assert baseline["percent_over_rows"] < baseline["held_out_rows"]
    assert baseline["rms_error_percent"] < 1.5 * clean["rms_error_percent"]


def test_the_held_out_rows_follow_the_seed(
    probe_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    reports = []
    for seed, name in ((1, "a"), (1, "b"), (2, "c")):
        args = ["field", "fit", "--measurements", str(probe_file), "--degree", "4"]
        assert run_cli([*args, "--seed", str(seed), "--out", str(tmp_path / name), "--json"]) == 0
        reports.append(json.loads(capsys.readouterr().out))
    assert reports[0]["rms_error_mT"] == reports[1]["rms_error_mT"]
    assert reports[0]["rms_error_mT"] != reports[2]["rms_error_mT"]


def _rows(n: int) -> list[str]:
    return _probe_csv(n, seed=9).splitlines()


def _scaled(rows: list[str], columns: slice, factor: float) -> list[str]:
    """The rows with `columns` in other units under the same header."""
    out = [rows[0]]
    for row in rows[1:]:
        cells = row.split(",")
        cells[columns] = [f"{float(c) * factor:g}" for c in cells[columns]]
        out.append(",".join(cells))
    return out


def _wild(row: str) -> str:
    """The row with Bz_mT reading 1000."""
    return ",".join([*row.split(",")[:8], "1000"])


def _swapped(rows: list[str]) -> list[str]:
    """The rows with Bx and By exchanged: |B| is unchanged, its direction is not."""
    out = [rows[0]]
    for row in rows[1:]:
        cells = row.split(",")
        cells[6], cells[7] = cells[7], cells[6]
        out.append(",".join(cells))
    return out


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("\n".join([HEADER.replace(",Bz_mT", ""), *_rows(80)[1:]]), "missing column Bz_mT"),
        ("\n".join([*_rows(80)[:5], "1,2,3,4,5,6,7,8,nan", *_rows(80)[5:]]), "not finite"),
        ("\n".join([*_rows(80)[:5], "100,2,3,4,5,6,7,8,9", *_rows(80)[5:]]), "outside the"),
        ("\n".join(_rows(40)), "needs more than 63 fitted rows"),
        # 63 fitted + 16 held out: as many rows as coefficients fitted exactly, RMS 0 mT
        ("\n".join(_rows(79)), "needs more than 63 fitted rows"),
        ("\n".join(_swapped(_rows(80))), "the probe's field points"),
        ("\n".join(_scaled(_rows(80), slice(0, 3), 1e-3)), "look like metres"),
        ("\n".join([*_rows(80)[:5], "1,2,3,100,5,6,7,8,9", *_rows(80)[5:]]), "100 A on pair 1"),
        ("\n".join(_scaled(_rows(80), slice(6, 9), 1e-3)), "reads 0.001× the field"),
        ("\n".join(_scaled(_rows(80), slice(0, 3), 0.1)), "may be cm"),
        ("\n".join([*_rows(80), _rows(80)[3]]), "row 82 repeats row 4's"),
        (
            "\n".join([_rows(80)[0], "# run 3", "", *_rows(80)[1:5], "1,2,3,4,5,6,7,8,nan"]),
            "row 8, column Bz_mT",  # the file's line: its comment and blank line count
        ),
        # one wild row among 79 good ones: it fitted with exit 0, held out 75 % wrong
        (
            "\n".join([*_rows(80)[:8], _wild(_rows(80)[8]), *_rows(80)[9:]]),
            "row 9: Bz_mT = 1000 where the coils make",
        ),
        # a spreadsheet in a decimal-comma locale: read as one unknown column before
        ("\n".join(r.replace(",", ";") for r in _rows(80)), "separated by semicolons"),
    ],
    ids=[
        "missing",
        "nan",
        "outside",
        "few",
        "exactly-determined",
        "swapped-axes",
        "metres",
        "beyond-the-amplifiers",
        "tesla",
        "cm",
        "repeated",
        "commented",
        "wild-row",
        "semicolons",
    ],
)
def test_bad_probe_files_are_one_line_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    out = tmp_path / "lab.json"
    assert run_cli(["field", "fit", "--measurements", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and message in err, err
    assert not out.exists()
