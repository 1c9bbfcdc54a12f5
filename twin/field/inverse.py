"""The inverse field map: coil currents for a wanted field at a point (paper Eq. 11, Sec. IV-B).

B = β(p)·I with β invertible in the workspace (three orthogonal pairs), so I = β⁻¹·B. When that
asks more of a channel than its limit, the whole current vector is scaled down until the most
loaded channel sits at its limit: the field keeps its direction and loses magnitude. Direction
is what steers the tip (μ × B; the flexures' motion limits bound the shape), so this is the
best feasible field for the controller, where a per-channel clip would also turn the field.
The result says so (`saturated`, `scale`); nothing is clipped silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.errors import TwinError
from twin.field.source import FieldSource


@dataclass(frozen=True)
class InverseResult:
    currents: np.ndarray  # (3,) A, within the limits
    saturated: bool  # the wanted field needed more current than some channel allows
    scale: float  # the applied field over the wanted one: 1, or < 1 when saturated


def currents_for_field(
    model: FieldSource, B_wanted: np.ndarray, p: np.ndarray, limits: np.ndarray
) -> InverseResult:
    """Currents (3,) that make the field B_wanted (3,) T at the point p (3,) m."""
    b = _finite_vector(B_wanted, "wanted field B (T)")
    point = _finite_vector(p, "position p (m)")
    c0, c1, c2 = model.unit_field(np.array([point]))[0].T.tolist()  # field per A of each pair
    # Cramer's rule on the 3×3 system, in Python floats: a few µs where np.linalg.solve's
    # call overhead alone is several.
    k0, k1, k2 = _cross(c1, c2), _cross(c2, c0), _cross(c0, c1)
    det = _dot(c0, k0)
    if not abs(det) > 1e-9 * math.sqrt(_dot(c0, c0) * _dot(c1, c1) * _dot(c2, c2)):
        raise TwinError(f"the pairs' fields are parallel at p = {point} m — no inverse there")
    currents = [_dot(b, k0) / det, _dot(b, k1) / det, _dot(b, k2) / det]
    load = max(abs(i) / float(limit) for i, limit in zip(currents, limits, strict=True))
    if load <= 1.0:
        return InverseResult(np.array(currents), False, 1.0)
    return InverseResult(np.array(currents) / load, True, 1.0 / load)


def _finite_vector(v: np.ndarray, name: str) -> list[float]:
    values = np.ravel(v).tolist()
    if len(values) != 3 or not all(math.isfinite(x) for x in values):
        raise TwinError(f"{name} must be 3 finite numbers, got {values}")
    return values


def _cross(a: list[float], b: list[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a: list[float], b: list[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
