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
    x = np.array([1.0, 0.0, 0.0])
    v = np.cross(x, axis)
    c = float(x @ axis)
    if c < -1 + 1e-12:
        return np.diag([-1.0, -1.0, 1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)  # Rodrigues' formula
