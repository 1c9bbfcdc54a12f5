"""The plant's true centreline at any arc length, from its rigid link frames.

The tube is a chain of rigid links (paper III-A): between joints the centreline is straight
along the link's x axis, and all bending is concentrated at the joints.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np
from scipy.spatial.transform import Rotation


class LinkFrames(Protocol):
    """What the sensors read of `PlantState`: the time and every link frame."""

    @property
    def time(self) -> float: ...

    @property
    def link_positions(self) -> np.ndarray:
        """(2N+1, 3) m."""
        ...

    @property
    def link_rotations(self) -> np.ndarray:
        """(2N+1, 3, 3); column 0 is the local tube axis."""
        ...


class ArcLinks(NamedTuple):
    """Which link each arc length lies on, and how far along it: fixed by the chain and the
    arcs, so a sensor that samples the same arcs every tick finds them once."""

    links: np.ndarray  # (M,) int
    along: np.ndarray  # (M, 1) m from the link's start


def arc_links(link_starts: np.ndarray, arcs: np.ndarray) -> ArcLinks:
    links = np.searchsorted(link_starts, arcs, side="right") - 1
    return ArcLinks(links, (arcs - link_starts[links])[:, None])


def frames_at(
    truth: LinkFrames, link_starts: np.ndarray, arcs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Centreline positions (M, 3) and link rotations (M, 3, 3) at arc lengths `arcs`."""
    return frames_on(truth, arc_links(link_starts, arcs))


def frames_on(truth: LinkFrames, where: ArcLinks) -> tuple[np.ndarray, np.ndarray]:
    """`frames_at` on arcs located once by `arc_links`."""
    rotations = truth.link_rotations[where.links]
    return truth.link_positions[where.links] + where.along * rotations[:, :, 0], rotations


def centreline_on(truth: LinkFrames, where: ArcLinks) -> np.ndarray:
    """The positions of `frames_on` alone (M, 3), without gathering the rotations."""
    axes = truth.link_rotations[where.links, :, 0]
    return truth.link_positions[where.links] + where.along * axes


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
    return gauge_curvatures_on(truth.link_rotations, gauge_links(link_starts, stations, gauge))


class GaugeLinks(NamedTuple):
    """The links at either end of each station's gauge (a rigid link's frame holds along
    it, so only the link matters): fixed by the chain and the stations."""

    before: np.ndarray  # (K,) int, the link at s − g/2
    after: np.ndarray  # (K,) int, the link at s + g/2
    gauge: float


def gauge_links(link_starts: np.ndarray, stations: np.ndarray, gauge: float) -> GaugeLinks:
    before = np.searchsorted(link_starts, stations - gauge / 2, side="right") - 1
    after = np.searchsorted(link_starts, stations + gauge / 2, side="right") - 1
    return GaugeLinks(before, after, gauge)


def gauge_curvatures_on(link_rotations: np.ndarray, where: GaugeLinks) -> np.ndarray:
    """`gauge_curvatures` on gauges located once by `gauge_links`, compiled: the relative
    rotation, its rotation vector (as `rotation_vectors`) and κ in one sweep (~2 µs where
    numpy's dozen small calls took ~100 µs)."""
    rotations = np.ascontiguousarray(link_rotations, dtype=float)
    curvatures, small = _kernels().gauge(rotations, where.before, where.after, where.gauge)
    if small:
        return curvatures
    before, after = rotations[where.before], rotations[where.after]
    phi = rotation_vectors(np.swapaxes(before, 1, 2) @ after)  # beyond 90°: scipy's route
    return np.stack([phi[:, 2], -phi[:, 1]], axis=1) / where.gauge


def _gauge_kernel(
    rotations: np.ndarray, before: np.ndarray, after: np.ndarray, gauge: float
) -> tuple[np.ndarray, bool]:
    """κ (K, 2) from R_beforeᵀ R_after at each station, and whether every relative turn is
    below 90° (else the caller takes the quaternion route of `rotation_vectors`)."""
    count = before.shape[0]
    curvatures = np.empty((count, 2))
    r = np.empty((3, 3))
    for k in range(count):
        a, b = rotations[before[k]], rotations[after[k]]
        for i in range(3):
            for j in range(3):
                r[i, j] = a[0, i] * b[0, j] + a[1, i] * b[1, j] + a[2, i] * b[2, j]
        s0 = 0.5 * (r[2, 1] - r[1, 2])
        s1 = 0.5 * (r[0, 2] - r[2, 0])
        s2 = 0.5 * (r[1, 0] - r[0, 1])
        cos = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
        if not cos > 0.0:
            return curvatures, False
        sin = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        scale = np.arctan2(sin, cos) / sin if sin > 0 else 1.0
        curvatures[k, 0] = s2 * scale / gauge
        curvatures[k, 1] = -(s1 * scale) / gauge
    return curvatures, True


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


class _Kernels(NamedTuple):
    gauge: Callable[..., tuple[np.ndarray, bool]]


@functools.cache
def _kernels() -> _Kernels:
    """Compiled on first use, not at import, as `twin.field.fitted._kernels` (importing numba
    alone takes ~0.2 s); `cache=True` keeps the machine code in __pycache__."""
    import numba

    return _Kernels(numba.njit(cache=True)(_gauge_kernel))
