"""The inverse field map: coil currents for a wanted field at a point (paper Eq. 11, Sec. IV-B).

B = β(p)·I with β invertible in the workspace (three orthogonal pairs), so I = β⁻¹·B. When that
asks more of a channel than its limit, the whole current vector is scaled down until the most
loaded channel sits at its limit: the field keeps its direction and loses magnitude. Direction
is what steers the tip (μ × B; the flexures' motion limits bound the shape), so this is the
best feasible field for the controller, where a per-channel clip would also turn the field.
The result says so (`saturated`, `scale`); nothing is clipped silently.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from twin.errors import TwinError
from twin.field.source import FieldSource


class InverseResult(NamedTuple):  # a NamedTuple: this is built every control step
    currents: np.ndarray  # (3,) A, within the limits
    saturated: bool  # the wanted field needed more current than some channel allows
    scale: float  # the applied field over the wanted one: 1, or < 1 when saturated


FINITE, NOT_FINITE, SINGULAR = 0, 1, 2


def currents_for_field(
    model: FieldSource, B_wanted: np.ndarray, p: np.ndarray, limits: np.ndarray
) -> InverseResult:
    """Currents (3,) that make the field B_wanted (3,) T at the point p (3,) m."""
    # Plain asarray and [None], not reshape: this runs every control step, at ~3 µs in all.
    b, point = np.asarray(B_wanted, dtype=float), np.asarray(p, dtype=float)
    # β (3, 3): column j is the field per A of pair j; NaN in, NaN out, caught in the solve.
    beta = model.unit_field(point[None])[0]
    status, currents, load = _compiled_solve()(beta, b, point, limits)
    if status == NOT_FINITE:
        for name, v in (("wanted field B (T)", B_wanted), ("position p (m)", p)):
            values = np.asarray(v).ravel().tolist()
            if not all(map(math.isfinite, values)):
                raise TwinError(f"{name} must be 3 finite numbers, got {values}")
    if status != FINITE:
        raise TwinError(f"the pairs' fields are parallel at p = {point} m — no inverse there")
    if load <= 1.0:
        return InverseResult(currents, False, 1.0)
    return InverseResult(currents / load, True, 1.0 / load)


def _solve(
    beta: np.ndarray, b: np.ndarray, p: np.ndarray, limits: np.ndarray
) -> tuple[int, np.ndarray, float]:
    """Cramer's rule on β·I = b, compiled by `_compiled_solve`: a status (FINITE, NOT_FINITE
    for a NaN or infinite request, SINGULAR where β cannot be inverted), I (3,) and the load
    max |I_j| / limit_j (1 at the limit)."""
    currents = np.empty(3)
    for v in (b[0], b[1], b[2], p[0], p[1], p[2]):
        if not math.isfinite(v):
            return NOT_FINITE, currents, 0.0
    (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = beta[:, 0], beta[:, 1], beta[:, 2]
    # k_j = c_(j+1) × c_(j+2) for the columns c_j; I_j = b·k_j / det, det = c_0·k_0.
    k0 = (y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2)
    k1 = (y2 * z0 - z2 * y0, z2 * x0 - x2 * z0, x2 * y0 - y2 * x0)
    k2 = (y0 * z1 - z0 * y1, z0 * x1 - x0 * z1, x0 * y1 - y0 * x1)
    det = x0 * k0[0] + y0 * k0[1] + z0 * k0[2]
    size = (x0 * x0 + y0 * y0 + z0 * z0) * (x1 * x1 + y1 * y1 + z1 * z1)
    size *= x2 * x2 + y2 * y2 + z2 * z2
    if not abs(det) > 1e-9 * math.sqrt(size):  # `not >`: a NaN det is singular too
        return SINGULAR, currents, 0.0
    load = 0.0
    for j, k in enumerate((k0, k1, k2)):
        currents[j] = (b[0] * k[0] + b[1] * k[1] + b[2] * k[2]) / det
        load = max(load, abs(currents[j]) / limits[j])
    return FINITE, currents, load


@functools.cache
def _compiled_solve() -> Callable[..., tuple[int, np.ndarray, float]]:
    """`_solve` compiled on first use (numba's import alone is ~0.2 s, not for every `twin`
    command); in Python floats the solve and its bookkeeping cost more than β itself."""
    import numba

    return numba.njit(cache=True)(_solve)
