"""The coil field fitted to a lab's own probe measurements (`twin field fit --measurements`).

CSV, a header row then one row per reading, columns in any order: the probe position
`x_mm, y_mm, z_mm` in PaCMag's frame, the currents `I1_A, I2_A, I3_A` (any number of them on
at once: Eq. 11 is linear in the currents) and the reading `Bx_mT, By_mT, Bz_mT`. Lines
starting with '#' are comments. A seeded share of the rows is held out of the fit and the
fitted map is scored on it as `twin field validate` scores it against the truth: the error's
norm relative to |B| row by row, RMS and max, in percent (and the RMS in mT).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.datafile import check_repeats, check_spread, read_number_table
from twin.errors import TwinError
from twin.field.biot_savart import BiotSavartField
from twin.field.calibration import MAX_DEGREE, Calibration, CalibrationPlan, fit_rows
from twin.field.coils import CoilSystem, beyond_limits
from twin.field.fitted import FittedField
from twin.field.harmonic import basis_size

POSITION = ("x_mm", "y_mm", "z_mm")
CURRENTS = ("I1_A", "I2_A", "I3_A")
FIELD = ("Bx_mT", "By_mT", "Bz_mT")
MAX_ROWS = 200_000  # ~20 MB of CSV, a 1e8-cell least-squares problem at degree 7
MIN_COVERAGE = 0.1  # of the workspace's diameter: a probe's positions span more in mm
STRONG_FIELD = 1e-3  # T: readings compared with what the coils make where they make this
MAX_FIELD_RATIO = 2.0
# cos of the median angle allowed between a reading and the coils' field there: a probe a few
# degrees off reads 0.99; swapped axes, a reversed pair or another frame read far less
MIN_FIELD_COSINE = 0.9
# T: a row may miss the coils' field by as much as that field, or by this where it is weaker
MIN_ROW_DEVIATION = 2e-3


@dataclass(frozen=True)
class ProbeData:
    source: Path
    sha256: str
    positions: np.ndarray  # (n, 3) m
    currents: np.ndarray  # (n, 3) A
    fields: np.ndarray  # (n, 3) T


@dataclass(frozen=True)
class MeasuredFit:
    calibration: Calibration
    fitted_rows: int
    held_out_rows: int
    report: dict[str, float]


def read_probe_data(path: Path, coils: CoilSystem) -> ProbeData:
    read, _ = read_number_table(
        path,
        "measurements",
        64 << 20,
        MAX_ROWS,
        "probe reading",
        lambda header: _check_columns(path, header),
    )
    table, data = read.columns((*POSITION, *CURRENTS, *FIELD)), read.data
    positions = table[:, :3] * 1e-3
    outside = ~coils.contains(positions)
    if outside.any():
        bad = int(np.argmax(outside))
        x, y, z = table[bad, :3]
        raise TwinError(
            f"{path} row {read.lines[bad]}: the probe at ({x:g}, {y:g}, {z:g}) mm is outside the "
            f"{coils.name} workspace — positions must be in mm in its frame, inside it"
        )
    check_spread(path, positions, "probe positions")
    beyond = beyond_limits(table[:, 3:6], coils.current_limits)
    if beyond is not None:
        row, pair = beyond
        raise TwinError(
            f"{path} row {read.lines[row]}: {table[row, 3 + pair]:g} A on pair {pair + 1} "
            f"exceeds its {coils.current_limits[pair]:g} A limit — currents must be in A"
        )
    fields = table[:, 6:] * 1e-3
    _check_units(path, coils, positions, table[:, 3:6], fields, read.lines)
    check_repeats(path, table[:, :6], read.lines, "position and currents")
    return ProbeData(Path(path), hashlib.sha256(data).hexdigest(), positions, table[:, 3:6], fields)


def _check_units(
    path: Path,
    coils: CoilSystem,
    positions: np.ndarray,
    currents: np.ndarray,
    fields: np.ndarray,
    lines: tuple[int, ...],
) -> None:
    """A probe in the wrong units fits as well as one in the right ones (the fit only scales),
    so the map would be wrong everywhere: positions must cover the workspace as mm do, and
    the fields be what the coils make at those currents (their Biot–Savart model, to a
    factor of 2: the map is fitted to correct it by a few percent, not by orders). Each
    row too: one reading off by more than the field itself bends the whole map."""
    span = 2 * coils.workspace_radius
    spread = float(np.ptp(positions, axis=0).max())
    if spread < MIN_COVERAGE * span:
        raise TwinError(
            f"{path}: the probe positions span only {1e3 * spread:.3g} mm of the workspace's "
            f"{1e3 * span:.3g} mm — positions must be in mm (these may be cm), and a map "
            "needs readings across the workspace"
        )
    made = np.einsum("nij,nj->ni", BiotSavartField(coils).unit_field(positions), currents)
    strong = np.linalg.norm(made, axis=1) > STRONG_FIELD
    if strong.sum() < 3:
        return  # too little field to compare against: the fit's own checks speak
    ratio = float(
        np.median(np.linalg.norm(fields[strong], axis=1) / np.linalg.norm(made[strong], axis=1))
    )
    if not 1 / MAX_FIELD_RATIO < ratio < MAX_FIELD_RATIO:
        raise TwinError(
            f"{path}: the probe reads {ratio:.3g}× the field the coils make at these positions "
            "and currents — fields must be in mT and currents in A"
        )
    # |B| alone passes a probe whose axes are swapped: the map would be wrong in direction
    cosine = np.einsum("ni,ni->n", fields[strong], made[strong])
    cosine /= np.linalg.norm(fields[strong], axis=1) * np.linalg.norm(made[strong], axis=1)
    median = float(np.median(cosine))
    if median < MIN_FIELD_COSINE:
        angle = np.degrees(np.arccos(np.clip(median, -1.0, 1.0)))
        raise TwinError(
            f"{path}: the probe's field points {angle:.0f}° "
            "(median) from the field the coils make at these positions and currents — check "
            "that Bx/By/Bz_mT are the coils' x/y/z axes and each pair's current sign"
        )
    miss = np.linalg.norm(fields - made, axis=1)
    allowed = np.maximum(np.linalg.norm(made, axis=1), MIN_ROW_DEVIATION)
    if (miss > allowed).any():
        row = int(np.argmax(miss / allowed))
        column = int(np.argmax(np.abs(fields[row] - made[row])))
        raise TwinError(
            f"{path} row {lines[row]}: {FIELD[column]} = {1e3 * fields[row, column]:.4g} where "
            f"the coils make {1e3 * made[row, column]:.3g} mT — a reading this far off bends "
            "the whole map: check it or drop the row"
        )


def _check_columns(path: Path, header: list[str]) -> None:
    for name in header:
        if name not in (*POSITION, *CURRENTS, *FIELD):
            known = ", ".join((*POSITION, *CURRENTS, *FIELD))
            raise TwinError(f"{path}: unknown column '{name}' — use {known}")
        if header.count(name) > 1:
            raise TwinError(f"{path}: column {name} appears twice — keep one")
    for name in (*POSITION, *CURRENTS, *FIELD):
        if name not in header:
            raise TwinError(f"{path}: missing column {name} — add it")


def fit_measured(
    data: ProbeData, coils: CoilSystem, degree: int, hold_out: float, seed: int
) -> MeasuredFit:
    """Fit `degree` on all rows but a seeded `hold_out` share; score the map on that share."""
    if not 1 <= degree <= MAX_DEGREE:
        raise TwinError(f"--degree must be between 1 and {MAX_DEGREE} (got {degree})")
    n = len(data.positions)
    held = round(hold_out * n)
    fitted = n - held
    unknowns = basis_size(degree)  # per pair; each row gives 3 components of Σ_j I_j β_j
    if fitted <= unknowns or held < 1:  # as many rows as coefficients: an exact fit, no residual
        raise TwinError(
            f"{data.source} has {n} rows: degree {degree} needs more than {unknowns} fitted rows "
            f"(3 pairs × {unknowns} coefficients, 3 components a row) plus a held-out share of "
            f"{hold_out:g} of at least one row — measure more or lower --degree"
        )
    order = np.random.default_rng(seed).permutation(n)
    fit_rows_, held_rows = order[:fitted], order[fitted:]
    currents = data.currents[fit_rows_]
    if np.linalg.matrix_rank(currents) < 3:
        raise TwinError(
            f"{data.source}: the fitted rows' currents do not excite the three pairs "
            "independently — measure with each pair on (alone or mixed) too"
        )
    coefficients, residual = fit_rows(
        data.positions[fit_rows_], currents, data.fields[fit_rows_], degree, coils.bounding_radius
    )
    if not (np.isfinite(coefficients).all() and np.isfinite(residual)):
        raise TwinError(f"the fit to {data.source} came out non-finite — check its values")
    field = FittedField(
        coefficients, degree, coils.bounding_radius, coils.workspace_radius, coils.workspace_height
    )
    plan = CalibrationPlan(degree, fitted, len(np.unique(currents, axis=0)), 0.0, 0.0, seed)
    source = (
        f"measurements {data.source.name} (sha256 {data.sha256}): {fitted} rows fitted, "
        f"{held} held out (seed {seed})"
    )
    calibration = Calibration(field, plan, coils.name, coils.sha256, residual, source)
    return MeasuredFit(calibration, fitted, held, held_out_errors(field, data, held_rows))


def held_out_errors(field: FittedField, data: ProbeData, rows: np.ndarray) -> dict[str, float]:
    """As `validation.compare` scores against the truth: |ΔB| / |B| per row, in percent, over
    the rows whose field is at least STRONG_FIELD (a baseline reading at zero current would
    divide the probe's noise by nothing; all rows if none is)."""
    predicted = np.einsum("nij,nj->ni", field.unit_field(data.positions[rows]), data.currents[rows])
    measured = data.fields[rows]
    error = np.linalg.norm(predicted - measured, axis=1)
    magnitude = np.linalg.norm(measured, axis=1)
    strong = magnitude >= STRONG_FIELD
    if not strong.any():
        strong[:] = True
    relative = 100 * error[strong] / np.maximum(magnitude[strong], 1e-12)
    return {
        "held_out_rows": len(rows),
        "percent_over_rows": int(strong.sum()),
        "rms_error_percent": float(np.sqrt(np.mean(relative**2))),
        "max_error_percent": float(relative.max()),
        "rms_error_mT": float(1e3 * np.sqrt(np.mean(error**2))),
    }
