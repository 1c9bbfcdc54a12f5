"""Truth: the Biot–Savart field of the PaCMag windings.

Each winding is a rectangular cross-section of uniform current density; a Gauss–Legendre grid
of circular filaments over it integrates that density, and magpylib's exact loop formula gives
each filament's field. This is slow (milliseconds per point): it makes calibration data and
validates the fitted model, and never runs inside the physics step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from magpylib import mu_0
from magpylib.core import current_circle_Hfield

from twin.field.coils import CoilPair, CoilSystem

# Central-difference step for the gradient: truncation ~ (h/d)²/6 and round-off ~ ε·d/h, with
# d >= 10 mm from the workspace to the nearest turn, are both below 1e-6 relative.
GRADIENT_STEP = 1e-5
# Filament-point pairs per call of the loop formula: keeps its temporaries in cache.
CHUNK = 8192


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


def filament_field(points: np.ndarray, f: Filaments) -> np.ndarray:
    """B (n, 3) in T of the filaments at the points, for 1 A in every turn."""
    out = np.empty_like(points)
    step = max(1, CHUNK // len(f.offsets))
    for start in range(0, len(points), step):
        out[start : start + step] = _filament_field(points[start : start + step], f)
    return out


def _filament_field(p: np.ndarray, f: Filaments) -> np.ndarray:
    rho = p.copy()
    rho[:, f.axis] = 0.0  # the part of each point's position across the pair's axis
    r = np.linalg.norm(rho, axis=1)
    z = p[:, f.axis, None] - f.offsets
    shape = z.shape
    h = current_circle_Hfield(
        r0=np.broadcast_to(f.radii, shape).ravel(),
        r=np.broadcast_to(r[:, None], shape).ravel(),
        z=z.ravel(),
        i0=np.broadcast_to(f.turns, shape).ravel(),
    )
    h_r = h[0].reshape(shape).sum(axis=1)
    h_z = h[2].reshape(shape).sum(axis=1)
    safe_r = np.where(r > 0, r, 1.0)  # on the axis H_r is 0, so any direction will do
    b = mu_0 * h_r[:, None] * rho / safe_r[:, None]
    b[:, f.axis] = mu_0 * h_z
    return b


class BiotSavartField:
    """The exact field of the windings; a `FieldSource`."""

    def __init__(self, coils: CoilSystem) -> None:
        self.coils = coils
        self._filaments = tuple(
            pair_filaments(p, coils.loops_axial, coils.loops_radial) for p in coils.pairs
        )

    def unit_field(self, points: np.ndarray) -> np.ndarray:
        """β (n, 3, 3): column j is the field of 1 A in pair j (Eq. 11, B = β·I)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        beta = np.empty((len(p), 3, 3))
        for j, filaments in enumerate(self._filaments):
            beta[:, :, j] = filament_field(p, filaments)
        return beta

    def field_and_gradient(
        self, points: np.ndarray, currents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """B (n, 3) and dBdp (n, 3, 3), dBdp[k, i, j] = ∂B_i/∂p_j by central differences."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        steps = np.vstack([np.zeros(3), GRADIENT_STEP * np.eye(3), -GRADIENT_STEP * np.eye(3)])
        stencil = p[None, :, :] + steps[:, None, :]  # (7, n, 3)
        b = (self.unit_field(stencil.reshape(-1, 3)) @ np.asarray(currents, dtype=float)).reshape(
            7, len(p), 3
        )
        gradient = (b[1:4] - b[4:7]) / (2 * GRADIENT_STEP)  # (j, n, i)
        return b[0], gradient.transpose(1, 2, 0)
