"""Tip orientation as the two angles the controller steers (paper IV-B-3): θ_y, the tip
axis's rotation about the base frame's y, and θ_z, about its z. No torque acts about the
dipole's own axis, so the roll is neither controlled nor fused."""

from __future__ import annotations

import numpy as np


def tip_angles(tip_rotation: np.ndarray, base_rotation: np.ndarray) -> np.ndarray:
    """(θ_y, θ_z) of the tip axis (column 0 of `tip_rotation`) in the base frame, rad."""
    t = base_rotation.T @ tip_rotation[:, 0]
    # a rotation about +y turns x towards -z; one about +z turns x towards +y
    return np.array([np.arctan2(-t[2], t[0]), np.arctan2(t[1], t[0])])


def tip_axis(angles: np.ndarray, base_rotation: np.ndarray) -> np.ndarray:
    """The world-frame unit tip axis with the given (θ_y, θ_z): the inverse of `tip_angles`."""
    t = np.array([1.0, np.tan(angles[1]), -np.tan(angles[0])])
    return base_rotation @ (t / np.linalg.norm(t))


def rotation_towards(axis: np.ndarray) -> np.ndarray:
    """The smallest rotation that takes world x onto `axis` (the roll it leaves is zero)."""
    # Rodrigues' formula I + [v]× + [v]×²/(1 + c) with v = x × axis = (0, −a₂, a₁) and
    # c = x·axis = a₀, written out: numpy's cross, matmul and dot on 3-vectors cost ~30 µs.
    a0, a1, a2 = (float(a) for a in axis)
    if a0 < -1 + 1e-12:
        return np.diag([-1.0, -1.0, 1.0])
    v1, v2 = -a2, a1
    f = 1 + a0
    return np.array(
        [
            [1.0 + (-(v2 * v2) - v1 * v1) / f, -v2, v1],
            [v2, 1.0 + (-(v2 * v2)) / f, (v2 * v1) / f],
            [-v1, (v1 * v2) / f, 1.0 + (-(v1 * v1)) / f],
        ]
    )
