"""The fitted field model against the Biot–Savart truth on held-out points."""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.field.biot_savart import BiotSavartField
from twin.field.calibration import sample_cylinder
from twin.field.coils import CoilSystem
from twin.field.source import FieldSource

HELD_OUT_POINTS = 4000
HELD_OUT_SEED = 20_240_601  # not a calibration seed: held-out points are never fitted


def held_out_points(coils: CoilSystem, n: int, seed: int) -> np.ndarray:
    """Half uniform over the workspace volume, half over its boundary, where errors peak."""
    rng = np.random.default_rng(seed)
    radius, height = coils.workspace_radius, coils.workspace_height
    inside = sample_cylinder(n - n // 2, radius, height, rng)
    m = n // 2
    angle = 2 * np.pi * rng.random(m)
    on_side = rng.random(m) < height / (height + radius)  # side area 2πRH vs caps 2πR²
    r = np.where(on_side, radius, radius * np.sqrt(rng.random(m)))
    z = np.where(on_side, height * (rng.random(m) - 0.5), np.sign(rng.random(m) - 0.5) * height / 2)
    boundary = np.column_stack([r * np.cos(angle), r * np.sin(angle), z])
    return np.vstack([inside, boundary])


def compare(
    model: FieldSource, coils: CoilSystem, n: int = HELD_OUT_POINTS, seed: int = HELD_OUT_SEED
) -> dict[str, Any]:
    """Errors of each pair's field at its current limit, relative to |B| point by point."""
    truth = BiotSavartField(coils)
    points = held_out_points(coils, n, seed)
    limits = coils.current_limits
    fitted = model.unit_field(points) * limits  # (n, 3 components, 3 pairs)
    exact = truth.unit_field(points) * limits
    error = 100 * np.linalg.norm(fitted - exact, axis=1) / np.linalg.norm(exact, axis=1)
    residual = np.sum((fitted - exact) ** 2)
    spread = np.sum((exact - exact.mean(axis=0)) ** 2)
    gradient_error = [_gradient_error(model, truth, points, current) for current in np.diag(limits)]
    centre = np.zeros((1, 3))
    return {
        "held_out_points": n,
        "rms_error_percent": float(np.sqrt(np.mean(error**2))),
        "max_error_percent": float(error.max()),
        "rms_error_percent_per_pair": np.sqrt(np.mean(error**2, axis=0)).tolist(),
        "r2": float(1 - residual / spread),
        "gradient_rms_error_percent": float(np.sqrt(np.mean(np.square(gradient_error)))),
        "centre_field_mT_per_pair": _centre_mT(model.unit_field(centre)[0], limits),
        "centre_field_truth_mT_per_pair": _centre_mT(truth.unit_field(centre)[0], limits),
    }


def _gradient_error(
    model: FieldSource, truth: FieldSource, points: np.ndarray, currents: np.ndarray
) -> float:
    """RMS error of ∂B/∂p over the RMS of the true ∂B/∂p, in percent (it vanishes at the
    centre of a symmetric pair, so a point-by-point ratio would mean nothing)."""
    _, fitted = model.field_and_gradient(points, currents)
    _, exact = truth.field_and_gradient(points, currents)
    return float(100 * np.sqrt(np.sum((fitted - exact) ** 2) / np.sum(exact**2)))


def _centre_mT(beta: np.ndarray, limits: np.ndarray) -> list[float]:
    return (1e3 * np.linalg.norm(beta, axis=0) * limits).tolist()
