"""The fitted field model: fast evaluation of β(p) (Eq. 11) and ∂B/∂p inside the physics step.

The expansion is folded, once, into coefficient tables on the Cartesian monomials x^a y^b z^c
of the position in metres. A few points (each physics step asks for 2-3 magnets) go through one
compiled kernel, where numpy's per-call overhead on tiny arrays would dominate; many points go
through numpy, one multiply per monomial and one matrix product per block.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from twin.errors import TwinError
from twin.field.coils import workspace_contains
from twin.field.harmonic import derivative_matrix, exponents, field_basis

# Up to this many points the compiled kernel is faster; beyond it the row-by-row numpy one is
# (measured at degree 7, single-threaded BLAS: they cross between 200 and 250 points).
SMALL_BATCH = 200
CHUNK = 4096  # points per block of the row-by-row path: keeps its (K, n) rows in cache


class FittedField:
    """B = β(p)·I from a solid-harmonic expansion per coil pair; a `FieldSource`.

    `coefficients[j, k]` (T/A) weights basis field k of `harmonic.field_basis(degree)` for
    pair j, in the scaled position p / reference_radius. With `strict`, a point outside the
    calibrated workspace is an error instead of an extrapolation.
    """

    def __init__(
        self,
        coefficients: np.ndarray,
        degree: int,
        reference_radius: float,
        workspace_radius: float,
        workspace_height: float,
        strict: bool = False,
    ) -> None:
        self.coefficients = np.asarray(coefficients, dtype=float)
        self.degree = degree
        self.reference_radius = reference_radius
        self.workspace_radius = workspace_radius
        self.workspace_height = workspace_height
        self.strict = strict
        top = degree - 1  # the field is one degree below the potential
        exps = exponents(top)
        self._size = len(exps)
        # Monomial k is monomial `parent` times coordinate `axis`: row k of `_links`.
        self._links = np.array([(0, 0)] + [_parent(exps, k) for k in range(1, len(exps))])
        # Unscale: the coefficient of q^e = (p / r0)^e on p^e is divided by r0^|e|.
        unscale = reference_radius ** -exps.sum(axis=1)[:, None, None]
        beta = np.einsum("mik,jk->mij", field_basis(degree), self.coefficients) * unscale
        slopes = [np.einsum("mn,nij->mij", derivative_matrix(top, a), beta) for a in range(3)]
        self._beta = np.ascontiguousarray(beta)  # (K, 3, 3)
        # (3, K, 12), per pair: B_i in columns 0-2, ∂B_i/∂p_j in column 3 + 3i + j.
        table = np.concatenate([beta, np.stack(slopes, axis=2).reshape(-1, 9, 3)], axis=1)
        self._table = np.ascontiguousarray(table.transpose(2, 0, 1))

    def unit_field(self, points: np.ndarray) -> np.ndarray:
        """β (n, 3, 3): column j is the field of 1 A in pair j (Eq. 11, B = β·I)."""
        p = self._points(points)
        if len(p) <= SMALL_BATCH:
            return _kernels().unit_field(p, self._links, self._beta)
        return self._many(p, self._beta.reshape(self._size, 9)).reshape(-1, 3, 3)

    def field_and_gradient(
        self, points: np.ndarray, currents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """B (n, 3) and dBdp (n, 3, 3) with dBdp[k, i, j] = ∂B_i/∂p_j."""
        p = self._points(points)
        currents = np.asarray(currents, dtype=float)
        if len(p) <= SMALL_BATCH:
            return _kernels().field_and_gradient(p, self._links, self._table, currents)
        out = self._many(p, np.tensordot(currents, self._table, axes=1))
        return out[:, :3], out[:, 3:].reshape(-1, 3, 3)

    def _points(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        if p.ndim != 2:  # reshape costs a view even when the shape is right
            p = p.reshape(-1, 3)
        if self.strict:
            self._check_inside(p)
        return p

    def _many(self, p: np.ndarray, table: np.ndarray) -> np.ndarray:
        """(n, m): the monomials of many points contracted with the (K, m) table, by blocks."""
        return np.vstack([(table.T @ self._monomial_rows(block)).T for block in _blocks(p)])

    def _monomial_rows(self, p: np.ndarray) -> np.ndarray:
        """(K, n) monomials of many points: one multiply of n-vectors per monomial."""
        coordinates = np.ascontiguousarray(p.T)
        rows = np.empty((self._size, len(p)))
        rows[0] = 1.0
        for k, (parent, axis) in enumerate(self._links[1:].tolist(), start=1):
            np.multiply(rows[parent], coordinates[axis], out=rows[k])
        return rows

    def _check_inside(self, p: np.ndarray) -> None:
        outside = ~workspace_contains(p, self.workspace_radius, self.workspace_height)
        if outside.any():
            x, y, z = 1e3 * p[np.argmax(outside)]
            raise TwinError(
                f"point ({x:.1f}, {y:.1f}, {z:.1f}) mm is outside the calibrated workspace "
                f"(cylinder of radius {1e3 * self.workspace_radius:g} mm, height "
                f"{1e3 * self.workspace_height:g} mm about z) — the fitted field is not valid there"
            )


def _parent(exps: np.ndarray, k: int) -> tuple[int, int]:
    axis = int(np.flatnonzero(exps[k])[0])
    lower = exps[k].copy()
    lower[axis] -= 1
    parent = int(np.flatnonzero((exps == lower).all(axis=1))[0])
    return parent, axis


def _blocks(p: np.ndarray) -> list[np.ndarray]:
    return [p[start : start + CHUNK] for start in range(0, len(p), CHUNK)]


def _unit_field_kernel(points: np.ndarray, links: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """β (n, 3, 3) of a few (n, 3) points from the (K, 2) parent/axis links and (K, 3, 3) β."""
    size = beta.shape[0]
    out = np.zeros((points.shape[0], 3, 3))
    monomial = np.empty(size)
    monomial[0] = 1.0
    for i in range(points.shape[0]):
        for k in range(1, size):
            monomial[k] = monomial[links[k, 0]] * points[i, links[k, 1]]
        for k in range(size):
            for a in range(3):
                for b in range(3):
                    out[i, a, b] += monomial[k] * beta[k, a, b]
    return out


def _weighted_table_kernel(tables: np.ndarray, currents: np.ndarray) -> np.ndarray:
    """(K, W) Σ_j I_j·tables[j] of the per-pair (P, K, W) tables: the map for these currents."""
    pairs, size, width = tables.shape
    table = np.zeros((size, width))
    for j in range(pairs):
        for k in range(size):
            for m in range(width):
                table[k, m] += currents[j] * tables[j, k, m]
    return table


def _polynomial_field_kernel(
    points: np.ndarray, links: np.ndarray, table: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """B (n, 3) and dBdp (n, 3, 3) at the (n, 3) points of a current-weighted (K, 12)
    monomial table (B_i in columns 0-2, ∂B_i/∂p_j in 3 + 3i + j) and its (K, 2) parent/axis
    links. The quasi-static model evaluates its field with this same kernel."""
    size, width = table.shape
    n = points.shape[0]
    field = np.empty((n, 3))
    gradient = np.empty((n, 3, 3))
    monomial = np.empty(size)
    monomial[0] = 1.0
    row = np.empty(width)
    for i in range(n):
        for k in range(1, size):
            monomial[k] = monomial[links[k, 0]] * points[i, links[k, 1]]
        row[:] = 0.0
        for k in range(size):
            for m in range(width):
                row[m] += monomial[k] * table[k, m]
        for a in range(3):
            field[i, a] = row[a]
            for b in range(3):
                gradient[i, a, b] = row[3 + 3 * a + b]
    return field, gradient


def _field_and_gradient_kernel(
    points: np.ndarray, links: np.ndarray, tables: np.ndarray, currents: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """B (n, 3) and dBdp (n, 3, 3) of a few (n, 3) points from the (K, 2) parent/axis links,
    the (3, K, 12) per-pair tables and the (3,) currents."""
    return _polynomial_field_kernel(points, links, _weighted_table_kernel(tables, currents))


class _Kernels(NamedTuple):
    unit_field: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    field_and_gradient: Callable[
        [np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]
    ]
    weighted_table: Callable[[np.ndarray, np.ndarray], np.ndarray]
    polynomial_field: Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@functools.cache
def _kernels() -> _Kernels:
    """The small-batch kernels, compiled on first use rather than at import: importing numba
    alone takes ~0.2 s, which every `twin` command would pay. `cache=True` keeps the machine
    code in __pycache__: the first process after an edit compiles (~1 s), later ones load it
    (~0.25 s, mostly numba starting up)."""
    import numba

    jit = numba.njit(cache=True)
    # `_field_and_gradient_kernel` calls these by their global names: compiled in place first.
    module = globals()
    for name in ("_weighted_table_kernel", "_polynomial_field_kernel"):
        module[name] = jit(module[name])
    return _Kernels(
        jit(_unit_field_kernel),
        jit(_field_and_gradient_kernel),
        module["_weighted_table_kernel"],
        module["_polynomial_field_kernel"],
    )
