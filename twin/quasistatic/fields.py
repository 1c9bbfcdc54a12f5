"""Simple analytic fields in the `Field` shape, for tests, benchmarks and what-if studies.

The coil model (`twin.field`) provides the same callable shape for the real PaCMag field.
"""

from __future__ import annotations

import numpy as np

from twin.errors import TwinError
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
