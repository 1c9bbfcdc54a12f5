"""The plant's true centreline at any arc length, from its rigid link frames.

The tube is a chain of rigid links (paper III-A): between joints the centreline is straight
along the link's x axis, and all bending is concentrated at the joints.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation


class LinkFrames(Protocol):
    """What the sensors read of `PlantState`: the time and every link frame."""

    time: float
    link_positions: np.ndarray  # (2N+1, 3)
    link_rotations: np.ndarray  # (2N+1, 3, 3); column 0 is the local tube axis


def frames_at(
    truth: LinkFrames, link_starts: np.ndarray, arcs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Centreline positions (M, 3) and link rotations (M, 3, 3) at arc lengths `arcs`."""
    links = np.searchsorted(link_starts, arcs, side="right") - 1
    rotations = truth.link_rotations[links]
    along = (arcs - link_starts[links])[:, None]
    return truth.link_positions[links] + along * rotations[:, :, 0], rotations


def gauge_curvatures(
    truth: LinkFrames, link_starts: np.ndarray, stations: np.ndarray, gauge: float
) -> np.ndarray:
    """True curvature vectors (K, 2) at the stations, in the tube's local (y, z) axes.

    A rigid-link chain has no pointwise curvature, so it is averaged over a gauge: the
    rotation vector φ of R(s − g/2)ᵀ R(s + g/2) divided by g. φ is an eigenvector of that
    relative rotation, so it has the same components in the local frames at both ends of the
    gauge (and at its middle): the result does not depend on which frame it is read in.
    The curvature vector κ = (κ₁, κ₂) is the tangent's rate of turn, t′ = R (0, κ₁, κ₂):
    it points to the centre of curvature, and the angular rate is ω = (0, −κ₂, κ₁).
    """
    _, before = frames_at(truth, link_starts, stations - gauge / 2)
    _, after = frames_at(truth, link_starts, stations + gauge / 2)
    phi = rotation_vectors(np.swapaxes(before, 1, 2) @ after)
    return np.stack([phi[:, 2], -phi[:, 1]], axis=1) / gauge


def rotation_vectors(rotations: np.ndarray) -> np.ndarray:
    """(K, 3) rotation vectors of rotation matrices (K, 3, 3): what scipy's
    `Rotation.from_matrix(r).as_rotvec()` gives, to round-off, at a tenth of its cost.

    sin θ n is the skew part of R and cos θ = (tr R − 1)/2, so θ = atan2(|sin θ n|, cos θ)
    loses no precision as θ → 0; near θ = π the skew part vanishes and scipy takes over
    (a gauge's bend never comes near it)."""
    r = rotations
    skew = 0.5 * np.stack(
        [r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1
    )
    cos = 0.5 * (r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2] - 1.0)
    if not (cos > 0.0).all():  # beyond 90°: the quaternion route holds up to π
        return Rotation.from_matrix(r).as_rotvec()
    sin = np.sqrt(np.einsum("ki,ki->k", skew, skew))
    angle = np.arctan2(sin, cos)
    scale = np.divide(angle, sin, out=np.ones_like(sin), where=sin > 0)  # θ / sin θ → 1
    return skew * scale[:, None]
