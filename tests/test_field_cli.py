"""`twin field ...` on the command line: the validation report and one-line errors (rc 2)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from twin.paths import COILS

TWIN = [sys.executable, "-m", "twin.cli", "field"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*TWIN, *args], capture_output=True, text=True, timeout=120)


def test_validate_json_reports_the_accuracy_of_the_shipped_model() -> None:
    result = run("validate", "--json", "--points", "1000")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["degree"] == 7
    assert report["rms_error_percent"] <= 0.5
    assert report["max_error_percent"] <= 2.0
    assert 0.999 < report["r2"] <= 1.0
    assert len(report["centre_field_mT_per_pair"]) == 3
    assert all(abs(b - 55) <= 0.02 * 55 for b in report["centre_field_mT_per_pair"])


@pytest.fixture
def edited_coils(tmp_path: Path) -> Path:
    """A valid coil file that is not the one the shipped calibration was fitted on."""
    path = tmp_path / "edited.toml"
    path.write_text(
        (COILS / "pacmag.toml").read_text().replace("turns_per_coil = 385", "turns_per_coil = 380")
    )
    return path


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("validate", "--coils", "{bad}"), "is not valid TOML"),
        (("validate", "--coils", "{edited}"), "fitted for another version of the coil file"),
        (("map", "--currents", "nan,0,0", "--out", "{tmp}"), "3 finite numbers"),
        (("map", "--currents", "25,0,0", "--out", "{tmp}"), "exceeds its 20 A limit"),
        (("fit", "--degree", "40", "--out", "{tmp}/c.json"), "must be between 1 and 12"),
    ],
)
def test_bad_input_is_one_line_on_stderr_and_exit_status_2(
    tmp_path: Path, edited_coils: Path, args, message
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[workspace\nradius_mm = 65\n")
    filled = [a.format(bad=bad, edited=edited_coils, tmp=tmp_path) for a in args]
    result = run(*filled)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert message in lines[0]
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(("points", "warned"), [(21, True), (60, False)])
def test_a_fit_that_all_but_interpolates_says_its_residual_means_little(
    tmp_path: Path, points: int, warned: bool
) -> None:
    """21 points give the 63 field components a pair that degree 7 has coefficients: the
    residual reads 0.0000 mT for a map 15 % off on fresh points (`twin field validate`)."""
    out = tmp_path / "fit.json"
    result = run("fit", "--points", str(points), "--current-vectors", "3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert ("residual says little" in result.stderr) is warned
