"""Truth: the Biot–Savart field of the PaCMag windings.

Each winding is a rectangular cross-section of uniform current density; a Gauss–Legendre grid
of circular filaments over it integrates that density, and each filament's field is the exact
field of a circular loop. That formula is M. Ortner et al.'s numerically stable form
(Magnetism 3(1), 11-31, 2023) — the one magpylib's `current_circle_Hfield` implements —
through Bulirsch's complete elliptic integral cel: both components share one AGM-like
iteration, and near the axis (ρ → 0) nothing is lost to cancellation. It runs compiled
(numba), so the truth can be the plant's field inside the physics step: the 3×3 filaments of
every winding at the magnets, with the gradient as the exact derivative of the same formula
(`_loop_field_dz`: one evaluation carrying ∂/∂z, the other derivatives from the field being
axisymmetric, curl- and divergence-free), ~7 µs for two magnets where central differences
(seven evaluations per magnet) took ~25-45. magpylib stays the independent check in the
tests.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from twin.field.coils import CoilPair, CoilSystem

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
        """B (n, 3) and dBdp (n, 3, 3), dBdp[k, i, j] = ∂B_i/∂p_j, the exact derivative of
        the loops' field (`_loop_field_dz`): one evaluation per point, where central
        differences took seven."""
        p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        c = np.ascontiguousarray(currents, dtype=float)
        return _kernels().field_and_gradient(p, c, *self._table)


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


def _loop_field_dz(
    radius: float, r: float, z: float, turns: float
) -> tuple[float, float, float, float]:
    """(H_r / ρ, H_z) in A/m² and A/m of one loop as `_loop_field`, and their derivatives
    along the axis, ∂/∂z: the same arithmetic carried forward in z (each quantity with its
    derivative, as forward-mode automatic differentiation does), so the derivative is that of
    the formula itself, not a difference quotient. H_r is the factor ρ/a times a regular
    function; that function is what is returned (finite on the axis, where H_r/ρ has its
    limit), which the gradient needs as it stands (see `_pair_gradient`)."""
    r = r / radius
    z = z / radius
    z2 = z * z
    dz2 = 2.0 * z
    x0 = z2 + (r + 1.0) ** 2
    inv_x0 = 1.0 / x0
    d_inv_x0 = -dz2 * inv_x0 * inv_x0
    k2 = 4.0 * r * inv_x0
    dk2 = 4.0 * r * d_inv_x0
    lower = z2 + (r - 1.0) ** 2
    q2 = lower * inv_x0
    dq2 = dz2 * inv_x0 + lower * d_inv_x0
    q = math.sqrt(q2)
    dq = 0.5 * dq2 / q
    p = 1.0 + q
    dp = dq
    pf = turns / (4.0 * math.pi * radius * math.sqrt(x0) * q2)
    dpf = -pf * (0.5 * dz2 * inv_x0 + dq2 / q2)
    four = 4.0 * inv_x0
    d_four = 4.0 * d_inv_x0
    # cel* for H_r without its factor ρ/a (k2 = 4ρ/a·inv_x0), and cel** for H_z
    cc_r = four * 4.0 * z * inv_x0
    dcc_r = 4.0 * (d_four * z * inv_x0 + four * inv_x0 + four * z * d_inv_x0)
    inv_p = 1.0 / p
    d_inv_p = -dp * inv_p * inv_p
    ss_r = 2.0 * cc_r * q * inv_p
    dss_r = 2.0 * ((dcc_r * q + cc_r * dq) * inv_p + cc_r * q * d_inv_p)
    k4 = k2 * k2
    dk4 = 2.0 * k2 * dk2
    cc_z = k4 - (q2 + 1.0) * four
    dcc_z = dk4 - (dq2 * four + (q2 + 1.0) * d_four)
    inner = k4 * inv_p - four * p
    d_inner = dk4 * inv_p + k4 * d_inv_p - (d_four * p + four * dp)
    ss_z = 2.0 * q * inner
    dss_z = 2.0 * (dq * inner + q * d_inner)
    qc, g, em, kk = q, 1.0, p, q
    dqc, dg, dem, dkk = dq, 0.0, dp, dq
    while abs(g - qc) > g * CEL_TOLERANCE:
        root = math.sqrt(kk)
        qc = 2.0 * root
        dqc = dkk / root
        kk, dkk = em * qc, dem * qc + em * dqc
        inv_p = 1.0 / p
        d_inv_p = -dp * inv_p * inv_p
        g = kk * inv_p
        dg = dkk * inv_p + kk * d_inv_p
        cc_r, ss_r, dcc_r, dss_r = (
            cc_r + ss_r * inv_p,
            2.0 * (ss_r + cc_r * g),
            dcc_r + dss_r * inv_p + ss_r * d_inv_p,
            2.0 * (dss_r + dcc_r * g + cc_r * dg),
        )
        cc_z, ss_z, dcc_z, dss_z = (
            cc_z + ss_z * inv_p,
            2.0 * (ss_z + cc_z * g),
            dcc_z + dss_z * inv_p + ss_z * d_inv_p,
            2.0 * (dss_z + dcc_z * g + cc_z * dg),
        )
        p, dp = p + g, dp + dg
        g, dg = em, dem
        em, dem = em + qc, dem + dqc
    denominator = em * (em + p)
    scale = (math.pi / 2) / denominator
    d_scale = -scale * (dem * (em + p) + em * (dem + dp)) / denominator
    sum_r = ss_r + cc_r * em
    d_sum_r = dss_r + dcc_r * em + cc_r * dem
    sum_z = ss_z + cc_z * em
    d_sum_z = dss_z + dcc_z * em + cc_z * dem
    inv_a = 1.0 / radius
    h_r = pf * sum_r * scale
    d_h_r = dpf * sum_r * scale + pf * (d_sum_r * scale + sum_r * d_scale)
    h_z = -pf * sum_z * scale
    d_h_z = -(dpf * sum_z * scale + pf * (d_sum_z * scale + sum_z * d_scale))
    # back from the loop's units: ρ/a·h_r/ρ = h_r/a, and ∂/∂z = (1/a)·∂/∂(z/a)
    return h_r * inv_a, h_z, d_h_r * inv_a * inv_a, d_h_z * inv_a


def _pair_gradient(
    x: np.ndarray,
    axis: int,
    offsets: np.ndarray,
    radii: np.ndarray,
    turns: np.ndarray,
    field: np.ndarray,
    gradient: np.ndarray,
) -> None:
    """B (3,) in T and ∂B_i/∂p_j (3, 3) in T/m of one pair's filaments for 1 A at x.

    The loops' field is axisymmetric, curl- and divergence-free, so its four cylindrical
    derivatives follow from the two along the axis: ∂B_ρ/∂z = ∂B_z/∂ρ and
    ∂B_ρ/∂ρ = −∂B_z/∂z − B_ρ/ρ. With u the position across the axis, B_u = (B_ρ/ρ)·u, so
    ∂B_u/∂u = (B_ρ/ρ)·1 − (u⊗u/ρ²)(∂B_z/∂z + 2B_ρ/ρ), ∂B_u/∂z = u·∂(B_ρ/ρ)/∂z = ∂B_z/∂u:
    finite and free of cancellation up to the axis, where u⊗u/ρ² (bounded by 1) multiplies
    a bracket that tends to 0."""
    r2 = 0.0
    for k in range(3):
        if k != axis:
            r2 += x[k] * x[k]
    r = math.sqrt(r2)
    along = x[axis]
    g, h_z, dg, dh_z = 0.0, 0.0, 0.0, 0.0
    for m in range(offsets.shape[0]):
        a, b, c, d = _loop_field_dz(radii[m], r, along - offsets[m], turns[m])
        g += a
        h_z += b
        dg += c
        dh_z += d
    g *= MU_0
    h_z *= MU_0
    dg *= MU_0
    dh_z *= MU_0
    bracket = (dh_z + 2.0 * g) / r2 if r2 > 0 else 0.0
    for i in range(3):
        if i == axis:
            field[i] = h_z
            for j in range(3):
                gradient[i, j] = dh_z if j == axis else x[j] * dg
        else:
            field[i] = g * x[i]
            for j in range(3):
                if j == axis:
                    gradient[i, j] = x[i] * dg
                else:
                    gradient[i, j] = (g if i == j else 0.0) - x[i] * x[j] * bracket


def _field_and_gradient_kernel(
    points: np.ndarray,
    currents: np.ndarray,
    axes: np.ndarray,
    offsets: np.ndarray,
    radii: np.ndarray,
    turns: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """B (n, 3) for the currents, and its exact gradient (n, 3, 3)."""
    n, pairs = points.shape[0], axes.shape[0]
    field = np.zeros((n, 3))
    gradient = np.zeros((n, 3, 3))
    b = np.empty(3)
    db = np.empty((3, 3))
    for i in range(n):
        for j in range(pairs):
            _pair_gradient(points[i], axes[j], offsets[j], radii[j], turns[j], b, db)
            current = currents[j]
            for k in range(3):
                field[i, k] += b[k] * current
                for m in range(3):
                    gradient[i, k, m] += db[k, m] * current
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
    for name in ("_loop_field", "_pair_field", "_point_field", "_loop_field_dz", "_pair_gradient"):
        module[name] = jit(module[name])
    return _Kernels(jit(_unit_field_kernel), jit(_field_and_gradient_kernel))
