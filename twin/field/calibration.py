"""Synthetic calibration of PaCMag and the least-squares fit of its field model (Eq. 11).

A real calibration moves a 3-axis Hall probe through the workspace and records B for several
current vectors; here the Biot–Savart truth plays the coils, with seeded probe noise and probe
position error. One linear least-squares solve fits the expansion coefficients of all three
pairs at once. The result is stored as JSON under assets/calibration/, with the plan and the
coil file's hash so that a test can refit it and see that it is current.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from twin.atomic import write_text
from twin.datafile import read_bytes
from twin.errors import TwinError, validation_message
from twin.field.biot_savart import BiotSavartField
from twin.field.coils import CoilSystem
from twin.field.fitted import FittedField
from twin.field.harmonic import basis_size, field_basis, monomials
from twin.paths import CALIBRATION

FORMAT = "twin-field-calibration/1"
DEFAULT_FILE = CALIBRATION / "pacmag.json"
MAX_DEGREE = 12  # beyond it the fit only follows the probe noise (see tools/field_error_table.py)
MAX_DESIGN_CELLS = 50_000_000  # of the least-squares matrix: 400 MB, the default plan's is 2e6


@dataclass(frozen=True)
class CalibrationPlan:
    """How the synthetic calibration is measured and fitted."""

    degree: int = 7  # of the potential's expansion; the field is one degree lower
    points: int = 600  # probe positions, uniform over the workspace volume
    current_vectors: int = 6  # each pair alone at its limit, then random ones inside the limits
    probe_noise: float = 5e-5  # T, σ per component: a good 3-axis Hall probe at ~50 mT
    position_error: float = 1e-4  # m, σ per axis of where the probe really is
    seed: int = 1


@dataclass(frozen=True)
class Measurements:
    positions: np.ndarray  # (P, 3) where the probe was commanded, and is believed, to be
    currents: np.ndarray  # (V, 3)
    fields: np.ndarray  # (V, P, 3) what it read


@dataclass(frozen=True)
class Calibration:
    field: FittedField
    plan: CalibrationPlan
    coils_name: str
    coils_sha256: str
    residual_rms: float  # T, of the fit over the measurements
    # "synthetic" (the plan's Biot–Savart probe data), or the lab's measurements it was fitted
    # to (`twin field fit --measurements`; the plan then holds only the degree and counts)
    source: str = "synthetic"


def sample_cylinder(n: int, radius: float, height: float, rng: np.random.Generator) -> np.ndarray:
    """n points uniform over the volume of the cylinder r <= radius, |z| <= height / 2."""
    r = radius * np.sqrt(rng.random(n))
    angle = 2 * np.pi * rng.random(n)
    z = height * (rng.random(n) - 0.5)
    return np.column_stack([r * np.cos(angle), r * np.sin(angle), z])


def calibration_currents(limits: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    single = np.diag(limits)[:count]
    mixed = limits * rng.uniform(-1, 1, (max(0, count - 3), 3))
    return np.vstack([single, mixed])


def measure(coils: CoilSystem, plan: CalibrationPlan) -> Measurements:
    rng = np.random.default_rng(plan.seed)
    nominal = sample_cylinder(plan.points, coils.workspace_radius, coils.workspace_height, rng)
    actual = nominal + rng.normal(0.0, plan.position_error, nominal.shape)
    currents = calibration_currents(coils.current_limits, plan.current_vectors, rng)
    fields = np.einsum("pij,vj->vpi", BiotSavartField(coils).unit_field(actual), currents)
    fields += rng.normal(0.0, plan.probe_noise, fields.shape)
    return Measurements(nominal, currents, fields)


def fit(m: Measurements, degree: int, reference_radius: float) -> tuple[np.ndarray, float]:
    """Least-squares coefficients (3 pairs, basis) and the RMS residual (T) of the fit, over
    every current vector at every probe position."""
    v, p = len(m.currents), len(m.positions)
    return fit_rows(
        np.tile(m.positions, (v, 1)),
        np.repeat(m.currents, p, axis=0),
        m.fields.reshape(-1, 3),
        degree,
        reference_radius,
    )


def fit_rows(
    positions: np.ndarray,
    currents: np.ndarray,
    fields: np.ndarray,
    degree: int,
    reference_radius: float,
) -> tuple[np.ndarray, float]:
    """The same fit over rows of (position (3,), currents (3,), field (3,)), any currents
    on at once: Eq. 11 is linear in the currents, so each row's field is Σ_j I_j β_j(p)."""
    basis = np.einsum(
        "pm,mik->pik", monomials(positions / reference_radius, degree - 1), field_basis(degree)
    )
    # B(p, I) = Σ_j I_j Σ_k c_jk G_k(p): one row per measured component, one column per (j, k).
    design = np.einsum("nj,nik->nijk", currents, basis).reshape(fields.size, -1)
    scale = np.linalg.norm(design, axis=0)  # equilibrates the columns across degrees
    solution, *_ = np.linalg.lstsq(design / scale, fields.ravel(), rcond=None)
    coefficients = (solution / scale).reshape(3, -1)
    residual = design @ coefficients.ravel() - fields.ravel()
    return coefficients, float(np.sqrt(np.mean(residual**2)))


def calibrate(coils: CoilSystem, plan: CalibrationPlan) -> Calibration:
    if not 1 <= plan.degree <= MAX_DEGREE:
        raise TwinError(f"degree {plan.degree} must be between 1 and {MAX_DEGREE}")
    if plan.current_vectors < 3:
        raise TwinError("a calibration needs at least 3 current vectors, one per pair")
    try:  # the same bounds a calibration file is read with: finite noise, a usable seed
        _Plan.model_validate(_plan_document(plan))
    except ValidationError as error:
        raise TwinError(validation_message(error, "calibration plan")) from None
    # Each point fixes at most the 3 components of each pair's field there.
    if 3 * plan.points < basis_size(plan.degree):
        raise TwinError(
            f"degree {plan.degree} has {basis_size(plan.degree)} coefficients per pair but "
            f"{plan.points} points give {3 * plan.points} field components — measure more "
            "points or lower the degree"
        )
    cells = 3 * plan.points * plan.current_vectors * 3 * basis_size(plan.degree)
    if cells > MAX_DESIGN_CELLS:
        raise TwinError(
            f"{plan.points} points × {plan.current_vectors} current vectors at degree "
            f"{plan.degree} make a {cells:.3g}-cell least-squares problem (at most "
            f"{MAX_DESIGN_CELLS:.0g}) — measure fewer points or current vectors"
        )
    coefficients, residual = fit(measure(coils, plan), plan.degree, coils.bounding_radius)
    if not (np.isfinite(coefficients).all() and np.isfinite(residual)):
        raise TwinError("the calibration fit came out non-finite — check the plan's noise options")
    field = FittedField(
        coefficients,
        plan.degree,
        coils.bounding_radius,
        coils.workspace_radius,
        coils.workspace_height,
    )
    return Calibration(field, plan, coils.name, coils.sha256, residual)


def check_current(calibration: Calibration, coils: CoilSystem, source: str | Path) -> None:
    if calibration.coils_sha256 != coils.sha256:
        raise TwinError(
            f"{source} was fitted for another version of the coil file — fit one for it "
            "(`twin field fit --coils COILS.toml --out FILE`) and pass it with --calibration"
        )


# The file's schema, strict both ways (`read_calibration` and `save_calibration`): numbers
# only (an integer literal stands for a float), never NaN or infinity, in bounds that keep the
# expansion's unscaling (reference_radius ** -degree) and the plan's arrays far from a float's
# or the memory's limits.
Metres = Annotated[float, Field(ge=1e-4, le=100, allow_inf_nan=False)]
Coefficient = Annotated[float, Field(ge=-1e3, le=1e3, allow_inf_nan=False)]  # T/A
Text = Annotated[str, Field(max_length=1000)]


class _Plan(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    degree: Annotated[int, Field(ge=1, le=MAX_DEGREE)]
    points: Annotated[int, Field(ge=1, le=1_000_000)]
    current_vectors: Annotated[int, Field(ge=3, le=10_000)]
    probe_noise_T: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
    position_error_m: Annotated[float, Field(ge=0, le=0.1, allow_inf_nan=False)]
    seed: Annotated[int, Field(ge=0, lt=2**63)]


class _File(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    format: Text
    coils_name: Text
    coils_sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    plan: _Plan
    reference_radius_m: Metres
    workspace_radius_m: Metres
    workspace_height_m: Metres
    residual_rms_T: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False)]
    source: Text = "synthetic"
    coefficients_T_per_A: Annotated[
        list[Annotated[list[Coefficient], Field(max_length=basis_size(MAX_DEGREE))]],
        Field(min_length=3, max_length=3),
    ]


def _plan_document(plan: CalibrationPlan) -> dict[str, object]:
    return {
        "degree": plan.degree,
        "points": plan.points,
        "current_vectors": plan.current_vectors,
        "probe_noise_T": plan.probe_noise,
        "position_error_m": plan.position_error,
        "seed": plan.seed,
    }


def save_calibration(c: Calibration, path: Path, overwrite: bool = False) -> None:
    """Write a calibration, after checking it against the schema it will be read with;
    `overwrite` lets it replace a file twin did not write (the shipped one)."""
    f = c.field
    document = {
        "format": FORMAT,
        "coils_name": c.coils_name,
        "coils_sha256": c.coils_sha256,
        "plan": _plan_document(c.plan),
        "reference_radius_m": f.reference_radius,
        "workspace_radius_m": f.workspace_radius,
        "workspace_height_m": f.workspace_height,
        "residual_rms_T": c.residual_rms,
        "coefficients_T_per_A": f.coefficients.tolist(),
    }
    if c.source != "synthetic":  # synthetic files stay as they were written before the key
        document["source"] = c.source
    try:
        _File.model_validate(document)
    except ValidationError as error:
        raise TwinError(f"refusing to write {validation_message(error, path)}") from None
    write_text(Path(path), json.dumps(document, indent=1, allow_nan=False) + "\n", overwrite)


def read_calibration(path: str | Path | None = None, strict: bool = False) -> Calibration:
    """A calibration file, checked; every way it can be bad is one TwinError line."""
    path = Path(path) if path is not None else DEFAULT_FILE
    raw = _read_json(path)
    try:
        f = _File.model_validate(raw)
    except ValidationError as error:
        raise TwinError(validation_message(error, path)) from None
    except RecursionError:
        raise TwinError(f"calibration {path} is nested too deeply to be one") from None
    p = f.plan
    if f.format != FORMAT:
        raise TwinError(f"{path}: format '{f.format}' is not {FORMAT} — run `twin field fit`")
    if any(len(row) != basis_size(p.degree) for row in f.coefficients_T_per_A):
        raise TwinError(
            f"{path}: each pair needs {basis_size(p.degree)} coefficients for degree {p.degree}"
        )
    for pair, row in enumerate(f.coefficients_T_per_A):
        if not any(row):
            raise TwinError(
                f"{path}: 'coefficients_T_per_A.{pair}' are all zero: pair {pair + 1} would "
                "make no field — run `twin field fit`"
            )
    try:
        field = FittedField(
            np.array(f.coefficients_T_per_A, dtype=float),
            p.degree,
            f.reference_radius_m,
            f.workspace_radius_m,
            f.workspace_height_m,
            strict=strict,
        )
    except (ValueError, TypeError, MemoryError, OverflowError, FloatingPointError) as error:
        raise TwinError(f"{path}: the field model cannot be built: {_one_line(error)}") from None
    plan = CalibrationPlan(
        p.degree, p.points, p.current_vectors, p.probe_noise_T, p.position_error_m, p.seed
    )
    return Calibration(field, plan, f.coils_name, f.coils_sha256, f.residual_rms_T, f.source)


def _read_json(path: Path) -> object:
    """The parsed JSON of a calibration file, or a one-line TwinError naming the file."""
    if not path.exists() and not path.is_symlink():
        raise TwinError(f"calibration {path} does not exist — run `twin field fit`")
    data = read_bytes(path, "calibration")  # the data files' rule: a regular file, not huge
    try:
        return json.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise TwinError(f"calibration {path} cannot be read: it is not UTF-8 text") from None
    except json.JSONDecodeError as error:
        raise TwinError(
            f"calibration {path} is not valid JSON (line {error.lineno}, column {error.colno}: "
            f"{error.msg.lower()}) — give a file `twin field fit` wrote"
        ) from None
    except RecursionError:
        raise TwinError(
            f"calibration {path} cannot be read: its JSON is nested too deeply"
        ) from None
    except ValueError as error:  # an integer past Python's limit on digits
        raise TwinError(
            f"calibration {path} cannot be read: an integer has more than "
            f"{sys.get_int_max_str_digits()} digits"
            if "digits" in str(error)
            else f"calibration {path} cannot be read: {_one_line(error)}"
        ) from None
    except (TypeError, MemoryError) as error:
        raise TwinError(f"calibration {path} cannot be read: {_one_line(error)}") from None


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def load_calibration(path: str | Path | None = None, strict: bool = False) -> FittedField:
    """The fitted field model of a calibration file; the shipped PaCMag one by default."""
    return read_calibration(path, strict).field
