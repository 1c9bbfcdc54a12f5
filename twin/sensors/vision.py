"""A stand-in for the rig's stereo vision (paper IV-A): two orthogonal cameras give a 3D point
cloud of the (red-painted) tube, and a fourth-order 3D polynomial fitted along its length is
the ground-truth shape and tip.

Here the cloud is the plant's true centreline sampled evenly along the arc, with isotropic
Gaussian noise. The stand-in knows each point's arc length, which the real segmentation
only approximates; the fit is then a linear least squares in the normalised arc s/L.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from twin.loop import Channel, ReadsTheStateOnly
from twin.sensors.centreline import LinkFrames, arc_links, centreline_on

if TYPE_CHECKING:
    from twin.model.chain import Chain

POLYNOMIAL_ORDER = 4  # paper IV-A


@dataclass(frozen=True)
class VisionConfig:
    rate_hz: float = 30.0  # camera frame rate (assumed; the paper does not give it)
    points: int = 50  # centreline points per frame
    noise: float = 0.5e-3  # m, 1σ per axis of each point (assumed)
    seed: int = 0


@dataclass(frozen=True)
class VisionShape:
    """One frame: the noisy cloud and the polynomial fitted to it."""

    time: float
    length: float  # m, the tube length the arc is normalised by
    arcs: np.ndarray  # (P,) arc length of each cloud point
    points: np.ndarray  # (P, 3)
    coefficients: np.ndarray  # (POLYNOMIAL_ORDER + 1, 3), increasing powers of s/L

    def positions_at(self, arcs: np.ndarray) -> np.ndarray:
        return _powers(np.asarray(arcs) / self.length) @ self.coefficients

    @property
    def tip_position(self) -> np.ndarray:
        return self.positions_at(np.array([self.length]))[0]


def fit_centreline(arcs: np.ndarray, points: np.ndarray, length: float) -> np.ndarray:
    """Least-squares coefficients (POLYNOMIAL_ORDER + 1, 3) of p(s) = Σ c_n (s/L)ⁿ."""
    coefficients, *_ = np.linalg.lstsq(_powers(arcs / length), points, rcond=None)
    return coefficients


def _powers(u: np.ndarray) -> np.ndarray:
    return u[:, None] ** np.arange(POLYNOMIAL_ORDER + 1)


VISION: Channel[VisionShape] = Channel("vision")


class StereoVision(ReadsTheStateOnly):
    """The `Sensor` of the loop: a fitted centreline at the camera rate."""

    def __init__(self, chain: Chain, config: VisionConfig = VisionConfig()) -> None:
        self.channel = VISION
        self.rate_hz = config.rate_hz
        self.config = config
        self._length = chain.length
        self._link_starts = chain.link_starts
        self._arcs = np.linspace(0.0, chain.length, config.points)
        self._arcs.flags.writeable = False  # shared by every frame
        self._where = arc_links(self._link_starts, self._arcs)
        # fit_centreline's least squares on arcs that never change, as one matrix
        self._fit = np.linalg.pinv(_powers(self._arcs / self._length))
        self.reset()

    def reset(self) -> None:
        """Restart the noise sequence, so a reset run repeats itself exactly."""
        self._rng = np.random.default_rng(self.config.seed)

    def measure(self, truth: LinkFrames) -> VisionShape:
        points = centreline_on(truth, self._where) + self._noise()
        coefficients = self._fit @ points
        return VisionShape(truth.time, self._length, self._arcs, points, coefficients)

    def skip(self, time: float) -> None:
        self._noise()

    def _noise(self) -> np.ndarray:
        """(points, 3) noise of one frame's centreline."""
        return self._rng.normal(0.0, self.config.noise, (len(self._arcs), 3))
