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
    phi = Rotation.from_matrix(np.swapaxes(before, 1, 2) @ after).as_rotvec()
    return np.stack([phi[:, 2], -phi[:, 1]], axis=1) / gauge
