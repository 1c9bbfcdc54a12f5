"""Bad data files through the real CLI: designs, coil files, calibrations and `field fit`'s
noise options. Every class of bad value (a string or a boolean for a number, NaN, infinity,
1e300, degenerate geometry, deep nesting, a 5000-digit integer, 100 000 brackets) is exit 2,
one line on stderr naming the offending field or file, no traceback and nothing written.

Each `twin` process costs ~1 s to start, so the whole corpus runs once, a few processes at a
time, and each case then checks its own result."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from twin.design import load_design, mechanics
from twin.errors import TwinError
from twin.field.calibration import (
    DEFAULT_FILE,
    CalibrationPlan,
    calibrate,
    read_calibration,
    save_calibration,
)
from twin.paths import COILS, DESIGNS

TWIN = [sys.executable, "-m", "twin.cli"]
DEEP = 100_000  # levels of nesting: far past Python's recursion limit
DIGITS = 5000  # past Python's 4300-digit limit on int(str)


def edit_toml(text: str, section: str, key: str, value: str) -> str:
    """`text` with `key` in the first `[section]` (or `[[section]]`) set to `value`."""
    lines = text.splitlines()
    current = None
    for i, line in enumerate(lines):
        header = re.match(r"^\[\[?([^\]]+)\]\]?", line)
        if header:
            current = header.group(1).strip()
        elif current == section and line.split("=")[0].strip() == key:
            lines[i] = f"{key} = {value}"
            return "\n".join(lines) + "\n"
    raise AssertionError(f"no {section}.{key} in the file")


def design(section: str, key: str, value: str) -> Callable[[], str]:
    return lambda: edit_toml((DESIGNS / "long.toml").read_text(), section, key, value)


def coils(section: str, key: str, value: str) -> Callable[[], str]:
    return lambda: edit_toml((COILS / "pacmag.toml").read_text(), section, key, value)


def calibration(edit: Callable[[dict], object]) -> Callable[[], str]:
    def text() -> str:
        document = json.loads(DEFAULT_FILE.read_text())
        edit(document)
        return json.dumps(document)  # NaN and Infinity as Python's json writes them

    return text


def setter(*path: str | int, value: object) -> Callable[[dict], object]:
    def edit(document: dict) -> None:
        node = document
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value

    return edit


@dataclass(frozen=True)
class Case:
    id: str
    kind: str  # design, coils, calibration, fit
    content: Callable[[], str] | None  # the bad file's text (fit: none)
    expected: str  # in the one stderr line: the offending field, or "{file}" for the file
    args: tuple[str, ...] = ()  # fit: its options


NESTED_TOML = "name = " + "[" * DEEP + "]" * DEEP + "\n"
CASES = [
    # designs: `twin design FILE`
    Case(
        "design-string",
        "design",
        design("tube", "outer_radius_mm", '"1.5"'),
        "tube.outer_radius_mm",
    ),
    Case("design-bool", "design", design("tube", "segments", "true"), "tube.segments"),
    Case("design-bool-float", "design", design("magnets", "mass_g", "false"), "magnets.mass_g"),
    Case(
        "design-nan",
        "design",
        design("material", "youngs_modulus_GPa", "nan"),
        "material.youngs_modulus_GPa",
    ),
    Case("design-inf", "design", design("tube", "length_mm", "inf"), "tube.length_mm"),
    Case(
        "design-1e300", "design", design("tube", "outer_radius_mm", "1e300"), "tube.outer_radius_mm"
    ),
    Case(
        "design-E-1e300",
        "design",
        design("material", "youngs_modulus_GPa", "1e300"),
        "material.youngs_modulus_GPa",
    ),
    Case("design-tiny", "design", design("flexure", "width_um", "1e-300"), "flexure.width_um"),
    Case("design-count", "design", design("magnets", "count", "1000000"), "magnets.count"),
    Case("design-float-count", "design", design("tube", "segments", "21.0"), "tube.segments"),
    Case(
        "design-nan-station",
        "design",
        design("fibre", "station_arc_mm", "[8.75, nan, 43.75, 61.25]"),
        "fibre.station_arc_mm.1",
    ),
    Case(
        "design-coincident-stations",
        "design",
        design("fibre", "station_arc_mm", "[8.75, 26.25, 26.25, 61.25]"),
        "fibre.station_arc_mm",
    ),
    Case(
        "design-station-at-base",
        "design",
        design("fibre", "station_arc_mm", "[0.5, 26.25, 43.75, 61.25]"),
        "fibre.station_arc_mm",
    ),
    Case(
        "design-coincident-cores",
        "design",
        design("fibre", "outer_core_angles_deg", "[0, 120, 360]"),
        "fibre.outer_core_angles_deg",
    ),
    Case(
        "design-collinear-cores",
        "design",
        design("fibre", "outer_core_angles_deg", "[0, 180]"),
        "fibre.outer_core_angles_deg",
    ),
    Case("design-digits", "design", design("tube", "segments", "1" * DIGITS), "{file}"),
    Case("design-nested", "design", lambda: NESTED_TOML, "{file}"),
    # coil files: `twin field validate --coils FILE`
    Case(
        "coils-string", "coils", coils("pair", "mean_radius_mm", '"125"'), "pair.0.mean_radius_mm"
    ),
    Case("coils-bool", "coils", coils("pair", "turns_per_coil", "true"), "pair.0.turns_per_coil"),
    Case("coils-nan", "coils", coils("pair", "spacing_mm", "nan"), "pair.0.spacing_mm"),
    Case(
        "coils-inf",
        "coils",
        coils("amplifier", "peak_current_A", "inf"),
        "amplifier.peak_current_A",
    ),
    Case("coils-1e300", "coils", coils("workspace", "radius_mm", "1e300"), "workspace.radius_mm"),
    Case("coils-channel", "coils", coils("pair", "channel", "7"), "pair.0.channel"),
    Case(
        "coils-amplifier",
        "coils",
        coils("amplifier", "continuous_current_A", "50"),
        "amplifier.continuous_current_A",
    ),
    Case("coils-digits", "coils", coils("pair", "turns_per_coil", "9" * DIGITS), "{file}"),
    Case("coils-nested", "coils", lambda: NESTED_TOML, "{file}"),
    # calibrations: `twin field validate --calibration FILE`
    Case(
        "cal-string",
        "calibration",
        calibration(setter("reference_radius_m", value="0.07")),
        "reference_radius_m",
    ),
    Case(
        "cal-bool", "calibration", calibration(setter("plan", "degree", value=True)), "plan.degree"
    ),
    Case(
        "cal-nan-coefficient",
        "calibration",
        calibration(setter("coefficients_T_per_A", 0, 3, value=float("nan"))),
        "coefficients_T_per_A.0.3",
    ),
    Case(
        "cal-inf",
        "calibration",
        calibration(setter("workspace_radius_m", value=float("inf"))),
        "workspace_radius_m",
    ),
    Case(
        "cal-1e300",
        "calibration",
        calibration(setter("coefficients_T_per_A", 2, 0, value=1e300)),
        "coefficients_T_per_A.2.0",
    ),
    Case(
        "cal-zero-radius",
        "calibration",
        calibration(setter("reference_radius_m", value=0)),
        "reference_radius_m",
    ),
    Case(
        "cal-tiny-radius",
        "calibration",
        calibration(setter("reference_radius_m", value=1e-300)),
        "reference_radius_m",
    ),
    Case(
        "cal-two-pairs",
        "calibration",
        calibration(lambda d: d["coefficients_T_per_A"].pop()),
        "coefficients_T_per_A",
    ),
    Case(
        "cal-nested-row",
        "calibration",
        calibration(setter("coefficients_T_per_A", 1, value=[[1.0]] * 63)),
        "coefficients_T_per_A.1.0",
    ),
    Case(
        "cal-zero-pair",
        "calibration",
        calibration(setter("coefficients_T_per_A", 1, value=[0.0] * 63)),
        "coefficients_T_per_A.1",
    ),
    Case(
        "cal-negative-noise",
        "calibration",
        calibration(setter("plan", "probe_noise_T", value=-1.0)),
        "plan.probe_noise_T",
    ),
    Case(
        "cal-digits",
        "calibration",
        lambda: DEFAULT_FILE.read_text().replace('"seed": 1', '"seed": ' + "1" * DIGITS),
        "{file}",
    ),
    Case("cal-brackets", "calibration", lambda: "[" * DEEP, "{file}"),
    Case(
        "cal-nested", "calibration", lambda: '{"plan": ' + "[" * DEEP + "]" * DEEP + "}", "{file}"
    ),
    Case("cal-top-level", "calibration", lambda: "[1, 2, 3]", "{file}"),
    Case("cal-not-json", "calibration", lambda: "coil,gain\n1,2\n", "is not valid JSON (line 1"),
    # `twin field fit`: noise options that would make an all-NaN calibration
    Case("fit-nan-noise", "fit", None, "probe-noise", ("--probe-noise-mT", "nan")),
    Case("fit-inf-noise", "fit", None, "probe-noise", ("--probe-noise-mT", "inf")),
    Case("fit-inf-position", "fit", None, "position-error", ("--position-error-mm", "inf")),
]


@dataclass(frozen=True)
class Outcome:
    folder: Path  # holds the bad file, and nothing else afterwards
    file: Path
    result: subprocess.CompletedProcess


def command(case: Case, file: Path) -> list[str]:
    if case.kind == "design":
        return [*TWIN, "design", str(file)]
    if case.kind == "coils":
        return [*TWIN, "field", "validate", "--points", "10", "--coils", str(file)]
    if case.kind == "calibration":
        return [*TWIN, "field", "validate", "--points", "10", "--calibration", str(file)]
    return [*TWIN, "field", "fit", "--points", "30", *case.args, "--out", str(file)]


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Outcome]:
    """Every case run once, four processes at a time."""
    prepared = {}
    for case in CASES:
        folder = tmp_path_factory.mktemp(case.id)
        suffix = {"design": ".toml", "coils": ".toml"}.get(case.kind, ".json")
        file = folder / f"bad{suffix}"
        if case.content is not None:
            file.write_text(case.content())
        prepared[case.id] = (folder, file, command(case, file))

    def run(item: tuple[str, tuple[Path, Path, list[str]]]) -> tuple[str, Outcome]:
        name, (folder, file, argv) = item
        result = subprocess.run(argv, capture_output=True, text=True, timeout=300)
        return name, Outcome(folder, file, result)

    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(pool.map(run, prepared.items()))


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_data_is_one_line_exit_two_and_writes_nothing(
    outcomes: dict[str, Outcome], case: Case
) -> None:
    outcome = outcomes[case.id]
    result = outcome.result
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    assert result.returncode == 2, result.stderr[-2000:]
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr[-2000:]
    assert lines[0].startswith("error: ")
    expected = case.expected.format(file=outcome.file)
    assert expected in lines[0], lines[0]
    assert len(lines[0]) < 400  # one readable line, not the file echoed back
    left = sorted(p.name for p in outcome.folder.iterdir())
    assert left == ([outcome.file.name] if case.content is not None else []), left


def test_an_integer_literal_stands_for_a_float(tmp_path: Path) -> None:
    """Strict numbers are not fussy numbers: `outer_radius_mm = 2` is 2.0 mm."""
    path = tmp_path / "integer.toml"
    path.write_text(design("tube", "outer_radius_mm", "2")())
    assert load_design(path).R == 2e-3


def test_the_library_refuses_non_finite_plans_and_never_writes_a_nan_calibration(
    tmp_path: Path, coils
) -> None:
    """Behind the CLI's own checks: `calibrate` and `save_calibration` hold the same schema."""
    for plan, name in [
        (CalibrationPlan(probe_noise=math.inf), "probe_noise_T"),
        (CalibrationPlan(position_error=math.nan), "position_error_m"),
        (CalibrationPlan(seed=-1), "seed"),
    ]:
        with pytest.raises(TwinError, match=name):
            calibrate(coils, plan)
    shipped = read_calibration()
    coefficients = shipped.field.coefficients.copy()
    coefficients[0, 0] = np.nan
    field = type(shipped.field)(coefficients, 7, 0.07, 0.065, 0.065)
    with pytest.raises(TwinError, match=r"refusing to write .*coefficients_T_per_A\.0\.0"):
        save_calibration(dataclasses.replace(shipped, field=field), tmp_path / "nan.json")
    assert list(tmp_path.iterdir()) == []


def test_mechanics_refuses_a_design_made_in_code_out_of_range() -> None:
    with pytest.raises(TwinError, match=r"design long: .* out of range"):
        mechanics(dataclasses.replace(load_design("long"), E=float("inf")))
