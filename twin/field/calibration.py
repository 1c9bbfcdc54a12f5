"""Synthetic calibration of PaCMag and the least-squares fit of its field model (Eq. 11).

A real calibration moves a 3-axis Hall probe through the workspace and records B for several
current vectors; here the Biot–Savart truth plays the coils, with seeded probe noise and probe
position error. One linear least-squares solve fits the expansion coefficients of all three
pairs at once. The result is stored as JSON under assets/calibration/, with the plan and the
coil file's hash so that a test can refit it and see that it is current.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from twin.atomic import write_text
from twin.errors import TwinError, validation_message
from twin.field.biot_savart import BiotSavartField
from twin.field.coils import CoilSystem
from twin.field.fitted import FittedField
from twin.field.harmonic import basis_size, field_basis, monomials
from twin.paths import CALIBRATION

FORMAT = "twin-field-calibration/1"
DEFAULT_FILE = CALIBRATION / "pacmag.json"
MAX_DEGREE = 12  # beyond it the fit only follows the probe noise (see tools/field_error_table.py)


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
    """Least-squares coefficients (3 pairs, basis) and the RMS residual (T) of the fit."""
    basis = np.einsum(
        "pm,mik->pik", monomials(m.positions / reference_radius, degree - 1), field_basis(degree)
    )
    # B(p, I) = Σ_j I_j Σ_k c_jk G_k(p): one row per measured component, one column per (j, k).
    design = np.einsum("vj,pik->vpijk", m.currents, basis).reshape(m.fields.size, -1)
    scale = np.linalg.norm(design, axis=0)  # equilibrates the columns across degrees
    solution, *_ = np.linalg.lstsq(design / scale, m.fields.ravel(), rcond=None)
    coefficients = (solution / scale).reshape(3, -1)
    residual = design @ coefficients.ravel() - m.fields.ravel()
    return coefficients, float(np.sqrt(np.mean(residual**2)))


def calibrate(coils: CoilSystem, plan: CalibrationPlan) -> Calibration:
    if not 1 <= plan.degree <= MAX_DEGREE:
        raise TwinError(f"degree {plan.degree} must be between 1 and {MAX_DEGREE}")
    if plan.current_vectors < 3:
        raise TwinError("a calibration needs at least 3 current vectors, one per pair")
    # Each point fixes at most the 3 components of each pair's field there.
    if 3 * plan.points < basis_size(plan.degree):
        raise TwinError(
            f"degree {plan.degree} has {basis_size(plan.degree)} coefficients per pair but "
            f"{plan.points} points give {3 * plan.points} field components — measure more "
            "points or lower the degree"
        )
    coefficients, residual = fit(measure(coils, plan), plan.degree, coils.bounding_radius)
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
            f"{source} was fitted for another version of the coil file — run `twin field fit`"
        )


class _Plan(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    degree: Annotated[int, Field(ge=1, le=MAX_DEGREE)]
    points: Annotated[int, Field(ge=1)]
    current_vectors: Annotated[int, Field(ge=3)]
    probe_noise_T: Annotated[float, Field(ge=0)]
    position_error_m: Annotated[float, Field(ge=0)]
    seed: int


class _File(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    format: str
    coils_name: str
    coils_sha256: str
    plan: _Plan
    reference_radius_m: Annotated[float, Field(gt=0)]
    workspace_radius_m: Annotated[float, Field(gt=0)]
    workspace_height_m: Annotated[float, Field(gt=0)]
    residual_rms_T: Annotated[float, Field(ge=0)]
    coefficients_T_per_A: Annotated[list[list[float]], Field(min_length=3, max_length=3)]


def save_calibration(c: Calibration, path: Path = DEFAULT_FILE) -> None:
    f, plan = c.field, c.plan
    document = {
        "format": FORMAT,
        "coils_name": c.coils_name,
        "coils_sha256": c.coils_sha256,
        "plan": {
            "degree": plan.degree,
            "points": plan.points,
            "current_vectors": plan.current_vectors,
            "probe_noise_T": plan.probe_noise,
            "position_error_m": plan.position_error,
            "seed": plan.seed,
        },
        "reference_radius_m": f.reference_radius,
        "workspace_radius_m": f.workspace_radius,
        "workspace_height_m": f.workspace_height,
        "residual_rms_T": c.residual_rms,
        "coefficients_T_per_A": f.coefficients.tolist(),
    }
    write_text(Path(path), json.dumps(document, indent=1) + "\n")


def read_calibration(path: str | Path | None = None, strict: bool = False) -> Calibration:
    path = Path(path) if path is not None else DEFAULT_FILE
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise TwinError(f"calibration {path} does not exist — run `twin field fit`") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise TwinError(f"calibration {path} cannot be read: {error}") from None
    try:
        f = _File.model_validate(raw)
    except ValidationError as error:
        raise TwinError(validation_message(error, path)) from None
    p = f.plan
    if f.format != FORMAT:
        raise TwinError(f"{path}: format '{f.format}' is not {FORMAT} — run `twin field fit`")
    if any(len(row) != basis_size(p.degree) for row in f.coefficients_T_per_A):
        raise TwinError(
            f"{path}: each pair needs {basis_size(p.degree)} coefficients for degree {p.degree}"
        )
    field = FittedField(
        np.array(f.coefficients_T_per_A),
        p.degree,
        f.reference_radius_m,
        f.workspace_radius_m,
        f.workspace_height_m,
        strict=strict,
    )
    plan = CalibrationPlan(
        p.degree, p.points, p.current_vectors, p.probe_noise_T, p.position_error_m, p.seed
    )
    return Calibration(field, plan, f.coils_name, f.coils_sha256, f.residual_rms_T)


def load_calibration(path: str | Path | None = None, strict: bool = False) -> FittedField:
    """The fitted field model of a calibration file; the shipped PaCMag one by default."""
    return read_calibration(path, strict).field
