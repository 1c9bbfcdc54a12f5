"""Simple analytic fields in the `Field` shape, for tests, benchmarks and what-if studies.

The coil model (`twin.field`) provides the same callable shape for the real PaCMag field.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from twin.errors import TwinError
from twin.quasistatic.kernels import kernels

if TYPE_CHECKING:  # equilibrium imports this module
    from twin.quasistatic.equilibrium import Field


def uniform_field(B: np.ndarray) -> Field:
    """B (T) everywhere, no gradient."""
    return linear_field(B, np.zeros((3, 3)))


def linear_field(B0: np.ndarray, G: np.ndarray) -> Field:
    """B(p) = B0 + G·p with a constant gradient G (T/m), G[i, j] = ∂B_i/∂p_j.

    A source-free field in free space is curl- and divergence-free: G must be symmetric
    and traceless.
    """
    B0 = np.asarray(B0, dtype=float)
    G = np.asarray(G, dtype=float)
    if B0.shape != (3,) or G.shape != (3, 3):
        raise TwinError(f"field needs B0 of shape (3,) and G (3, 3), got {B0.shape}, {G.shape}")
    scale = max(float(np.abs(G).max()), 1e-300)
    if np.abs(G - G.T).max() > 1e-9 * scale or abs(np.trace(G)) > 1e-9 * scale:
        raise TwinError("field gradient G must be symmetric and traceless (curl- and div-free)")

    def field(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return B0 + points @ G.T, np.broadcast_to(G, (len(points), 3, 3))

    return field


class PolynomialField:
    """B and ∂B/∂p as polynomials in the position: a `Field` whose coefficients the solver
    reads itself, evaluating them inside its compiled kernel (`kernels._evaluate_kernel`)
    with the chain and its load, instead of calling back into Python every iterate.

    `links` (K, 2) builds monomial k as monomial links[k, 0] times coordinate links[k, 1];
    `table` (K, 12) holds B_i in columns 0-2 and ∂B_i/∂p_j in column 3 + 3i + j — the
    current-weighted form of `twin.field.FittedField`'s tables (`from_tables`).
    """

    def __init__(self, links: np.ndarray, table: np.ndarray) -> None:
        self.links = np.ascontiguousarray(links, dtype=np.int64)
        self.table = np.ascontiguousarray(table, dtype=float)
        if self.links.ndim != 2 or self.links.shape[1] != 2:
            raise TwinError(f"links must be (K, 2), got {self.links.shape}")
        if self.table.shape != (len(self.links), 12):
            raise TwinError(f"table must be ({len(self.links)}, 12), got {self.table.shape}")

    @classmethod
    def from_tables(
        cls, links: np.ndarray, tables: np.ndarray, currents: np.ndarray
    ) -> PolynomialField:
        """From per-pair (P, K, 12) tables and the (P,) currents, weighted as the fitted
        model weights them, so both give the same field to the bit."""
        t = np.ascontiguousarray(tables, dtype=float)
        c = np.ascontiguousarray(currents, dtype=float)
        return cls(links, kernels().weight(t, c))

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        return kernels().polynomial(p, self.links, self.table)
