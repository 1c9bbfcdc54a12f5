"""Truth: the Biot–Savart field of the PaCMag windings.

Each winding is a rectangular cross-section of uniform current density; a Gauss–Legendre grid
of circular filaments over it integrates that density, and each filament's field is the exact
field of a circular loop. That formula is M. Ortner et al.'s numerically stable form
(Magnetism 3(1), 11-31, 2023) — the one magpylib's `current_circle_Hfield` implements —
through Bulirsch's complete elliptic integral cel: both components share one AGM-like
iteration, and near the axis (ρ → 0) nothing is lost to cancellation. It runs compiled
(numba), so the truth can be the plant's field inside the physics step: the 3×3 filaments of
every winding at the magnets and the gradient's six stencil points, ~20 µs for two magnets.
magpylib stays the independent check in the tests.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from twin.field.coils import CoilPair, CoilSystem

# Central-difference step for the gradient: truncation ~ (h/d)²/6 and round-off ~ ε·d/h, with
# d >= 10 mm from the workspace to the nearest turn, are both below 1e-6 relative.
GRADIENT_STEP = 1e-5
MU_0 = 1.25663706127e-06  # magpylib's mu_0 (CODATA 2018), so that the two agree to round-off
CEL_TOLERANCE = 1e-8  # as magpylib's: the iteration converges quadratically past it


@dataclass(frozen=True)
class Filaments:
    """The circular filaments standing in for one pair's two windings."""

    axis: int  # 0, 1, 2: the pair's axis in the world frame
    offsets: np.ndarray  # (m,) filament centres along the axis
    radii: np.ndarray  # (m,)
    turns: np.ndarray  # (m,) turns each filament carries: its share of the cross-section


def pair_filaments(pair: CoilPair, n_axial: int, n_radial: int) -> Filaments:
    nodes_a, weights_a = np.polynomial.legendre.leggauss(n_axial)
    nodes_r, weights_r = np.polynomial.legendre.leggauss(n_radial)
    axial, radial = np.meshgrid(
        nodes_a * pair.width / 2, pair.radius + nodes_r * pair.depth / 2, indexing="ij"
    )
    share = np.outer(weights_a, weights_r) / 4  # Gauss-Legendre weights sum to 2 per side
    offsets = np.concatenate([axial.ravel() + pair.spacing / 2, axial.ravel() - pair.spacing / 2])
    return Filaments(
        axis=pair.axis,
        offsets=offsets,
        radii=np.tile(radial.ravel(), 2),
        turns=np.tile(share.ravel() * pair.turns, 2),
    )


class _Table(NamedTuple):
    """Filaments of several pairs as the kernels read them: (P,) axes, (P, m) the rest."""

    axes: np.ndarray
    offsets: np.ndarray
    radii: np.ndarray
    turns: np.ndarray


def _table(filaments: tuple[Filaments, ...]) -> _Table:
    return _Table(
        np.array([f.axis for f in filaments], dtype=np.int64),
        np.ascontiguousarray([f.offsets for f in filaments], dtype=float),
        np.ascontiguousarray([f.radii for f in filaments], dtype=float),
        np.ascontiguousarray([f.turns for f in filaments], dtype=float),
    )


def filament_field(points: np.ndarray, f: Filaments) -> np.ndarray:
    """B (n, 3) in T of the filaments at the points, for 1 A in every turn."""
    p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    return _kernels().unit_field(p, *_table((f,)))[:, :, 0]


class BiotSavartField:
    """The exact field of the windings; a `FieldSource`."""

    def __init__(self, coils: CoilSystem) -> None:
        self.coils = coils
        self._filaments = tuple(
            pair_filaments(p, coils.loops_axial, coils.loops_radial) for p in coils.pairs
        )
        self._table = _table(self._filaments)

    def unit_field(self, points: np.ndarray) -> np.ndarray:
        """β (n, 3, 3): column j is the field of 1 A in pair j (Eq. 11, B = β·I)."""
        p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        return _kernels().unit_field(p, *self._table)

    def field_and_gradient(
        self, points: np.ndarray, currents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """B (n, 3) and dBdp (n, 3, 3), dBdp[k, i, j] = ∂B_i/∂p_j by central differences
        with step `GRADIENT_STEP`: (B(p + h e_j) − B(p − h e_j)) / 2h."""
        p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        c = np.ascontiguousarray(currents, dtype=float)
        return _kernels().field_and_gradient(p, c, GRADIENT_STEP, *self._table)


def _loop_field(radius: float, r: float, z: float, turns: float) -> tuple[float, float]:
    """(H_r, H_z) in A/m of a circular loop of `turns` A·turns at ρ = r, z from its centre:
    Ortner et al.'s form as magpylib writes it, with each repeated division made once as a
    reciprocal (a change in the last bit)."""
    r = r / radius
    z = z / radius
    z2 = z * z
    x0 = z2 + (r + 1.0) ** 2
    inv_x0 = 1.0 / x0
    k2 = 4.0 * r * inv_x0
    q2 = (z2 + (r - 1.0) ** 2) * inv_x0
    q = math.sqrt(q2)
    p = 1.0 + q
    pf = turns / (4.0 * math.pi * radius * math.sqrt(x0) * q2)
    # cel*, for H_r, and cel**, for H_z: one iteration, as only (cc, ss) differ between them
    cc_r = k2 * 4.0 * z * inv_x0
    ss_r = 2.0 * cc_r * q / p
    k4 = k2 * k2
    cc_z = k4 - (q2 + 1.0) * (4.0 * inv_x0)
    ss_z = 2.0 * q * (k4 / p - (4.0 * inv_x0) * p)
    qc, g, em, kk = q, 1.0, p, q
    while abs(g - qc) > g * CEL_TOLERANCE:
        qc = 2.0 * math.sqrt(kk)
        kk = em * qc
        inv_p = 1.0 / p
        g = kk * inv_p
        cc_r, ss_r = cc_r + ss_r * inv_p, 2.0 * (ss_r + cc_r * g)
        cc_z, ss_z = cc_z + ss_z * inv_p, 2.0 * (ss_z + cc_z * g)
        p = p + g
        g = em
        em = em + qc
    scale = (math.pi / 2) / (em * (em + p))
    return pf * (ss_r + cc_r * em) * scale, -pf * (ss_z + cc_z * em) * scale


def _pair_field(
    r: float, along: float, offsets: np.ndarray, radii: np.ndarray, turns: np.ndarray
) -> tuple[float, float]:
    """μ0 H_r and μ0 H_z in T of one pair's filaments for 1 A, at distance r from its axis and
    `along` it from the pair's centre."""
    h_r, h_z = 0.0, 0.0
    for m in range(offsets.shape[0]):
        a, b = _loop_field(radii[m], r, along - offsets[m], turns[m])
        h_r += a
        h_z += b
    return MU_0 * h_r, MU_0 * h_z


def _point_field(
    x: np.ndarray,
    axes: np.ndarray,
    offsets: np.ndarray,
    radii: np.ndarray,
    turns: np.ndarray,
    out: np.ndarray,
) -> None:
    """β (3, P) of the P pairs at the point x (3,), into `out`."""
    for j in range(axes.shape[0]):
        axis = axes[j]
        r2 = 0.0
        for k in range(3):
            if k != axis:
                r2 += x[k] * x[k]
        r = math.sqrt(r2)
        b_r, b_z = _pair_field(r, x[axis], offsets[j], radii[j], turns[j])
        safe_r = r if r > 0 else 1.0  # on the axis H_r is 0, so any direction will do
        for k in range(3):
            out[k, j] = b_r * x[k] / safe_r if k != axis else b_z


def _unit_field_kernel(
    points: np.ndarray, axes: np.ndarray, offsets: np.ndarray, radii: np.ndarray, turns: np.ndarray
) -> np.ndarray:
    """β (n, 3, P) of the P pairs at the (n, 3) points."""
    beta = np.empty((points.shape[0], 3, axes.shape[0]))
    for i in range(points.shape[0]):
        _point_field(points[i], axes, offsets, radii, turns, beta[i])
    return beta


def _field_and_gradient_kernel(
    points: np.ndarray,
    currents: np.ndarray,
    step: float,
    axes: np.ndarray,
    offsets: np.ndarray,
    radii: np.ndarray,
    turns: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """B (n, 3) for the currents, and its central-difference gradient (n, 3, 3)."""
    n, pairs = points.shape[0], axes.shape[0]
    field = np.empty((n, 3))
    gradient = np.empty((n, 3, 3))
    x = np.empty(3)
    beta = np.empty((3, pairs))
    b = np.empty((7, 3))  # at p, p + h e_j (j = 0, 1, 2), p − h e_j
    for i in range(n):
        for s in range(7):
            x[:] = points[i]
            if s > 0:
                x[(s - 1) % 3] += step if s < 4 else -step
            _point_field(x, axes, offsets, radii, turns, beta)
            for k in range(3):
                total = 0.0
                for j in range(pairs):
                    total += beta[k, j] * currents[j]
                b[s, k] = total
        for k in range(3):
            field[i, k] = b[0, k]
            for j in range(3):
                gradient[i, k, j] = (b[1 + j, k] - b[4 + j, k]) / (2 * step)
    return field, gradient


class _Kernels(NamedTuple):
    unit_field: Callable[..., np.ndarray]
    field_and_gradient: Callable[..., tuple[np.ndarray, np.ndarray]]


@functools.cache
def _kernels() -> _Kernels:
    """Compiled on first use, not at import, as `twin.field.fitted._kernels` (importing numba
    alone takes ~0.2 s); `cache=True` keeps the machine code in __pycache__."""
    import numba

    jit = numba.njit(cache=True)
    # The kernels call the helpers by their global names, so those must be compiled first;
    # they stay callable from Python (as the tests call `_loop_field`).
    module = globals()
    for name in ("_loop_field", "_pair_field", "_point_field"):
        module[name] = jit(module[name])
    return _Kernels(jit(_unit_field_kernel), jit(_field_and_gradient_kernel))
