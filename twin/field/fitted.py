"""The fitted field model: fast evaluation of β(p) (Eq. 11) and ∂B/∂p inside the physics step.

The expansion is folded, once, into coefficient tables on the Cartesian monomials x^a y^b z^c
of the position in metres, so that evaluating a few points is a fixed handful of small numpy
calls (powers of the coordinates, one gather, two products, one matrix product).
"""

from __future__ import annotations

import numpy as np

from twin.errors import TwinError
from twin.field.coils import workspace_contains
from twin.field.harmonic import derivative_matrix, exponents, field_basis

# Up to this many points the fixed-call path is faster; beyond it the row-by-row one is
# (measured at degree 7: they cross near 150 points).
SMALL_BATCH = 128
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
        self._powers = np.arange(top + 1, dtype=float)
        # Few points: one gather from the table of coordinate powers gives every factor.
        self._gather = np.stack([exps[:, 0], top + 1 + exps[:, 1], 2 * (top + 1) + exps[:, 2]])
        # Many points: monomial k is monomial `parent` times coordinate `axis`.
        self._steps = [_parent(exps, k) for k in range(1, len(exps))]
        # Unscale: the coefficient of q^e = (p / r0)^e on p^e is divided by r0^|e|.
        unscale = reference_radius ** -exps.sum(axis=1)[:, None, None]
        beta = np.einsum("mik,jk->mij", field_basis(degree), self.coefficients) * unscale
        slopes = [np.einsum("mn,nij->mij", derivative_matrix(top, a), beta) for a in range(3)]
        self._beta = beta.reshape(self._size, 9)
        # (K, 12, 3): B_i in rows 0-2, ∂B_i/∂p_j in row 3 + 3i + j; the last axis is the pair.
        table = np.concatenate([beta, np.stack(slopes, axis=2).reshape(-1, 9, 3)], axis=1)
        self._table = np.ascontiguousarray(table.transpose(2, 0, 1).reshape(3, -1))

    def unit_field(self, points: np.ndarray) -> np.ndarray:
        """β (n, 3, 3): column j is the field of 1 A in pair j (Eq. 11, B = β·I)."""
        return self._evaluate(points, self._beta).reshape(-1, 3, 3)

    def field_and_gradient(
        self, points: np.ndarray, currents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """B (n, 3) and dBdp (n, 3, 3) with dBdp[k, i, j] = ∂B_i/∂p_j."""
        out = self._evaluate(points, (currents @ self._table).reshape(self._size, 12))
        return out[:, :3], out[:, 3:].reshape(-1, 3, 3)

    def _evaluate(self, points: np.ndarray, table: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        if self.strict:
            self._check_inside(p)
        if len(p) <= SMALL_BATCH:
            powers = (p[:, :, None] ** self._powers).reshape(len(p), -1)
            factors = powers[:, self._gather]
            return (factors[:, 0] * factors[:, 1] * factors[:, 2]) @ table
        return np.vstack([(table.T @ self._monomial_rows(block)).T for block in _blocks(p)])

    def _monomial_rows(self, p: np.ndarray) -> np.ndarray:
        """(K, n) monomials of many points: one multiply of n-vectors per monomial."""
        coordinates = np.ascontiguousarray(p.T)
        rows = np.empty((self._size, len(p)))
        rows[0] = 1.0
        for k, parent, axis in self._steps:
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


def _parent(exps: np.ndarray, k: int) -> tuple[int, int, int]:
    axis = int(np.flatnonzero(exps[k])[0])
    lower = exps[k].copy()
    lower[axis] -= 1
    parent = int(np.flatnonzero((exps == lower).all(axis=1))[0])
    return k, parent, axis


def _blocks(p: np.ndarray) -> list[np.ndarray]:
    return [p[start : start + CHUNK] for start in range(0, len(p), CHUNK)]
