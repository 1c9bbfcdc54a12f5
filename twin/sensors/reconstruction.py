"""Shape from wavelengths alone (paper IV-B-1, after its ref. [27]; DOMAIN §4).

1. At each station a least-squares fit over all four cores of
       Δλ_i/λ_B − 1 = (1 − p_e)(e − r_c (κ₁ cos θ_i + κ₂ sin θ_i))
   gives the curvature vector κ and a common term e (axial strain plus temperature), which
   is thereby removed: for symmetric outer cores κ does not depend on e at all.
2. κ is interpolated along the arc, piecewise linearly between stations and extrapolated
   linearly from the two nearest stations to the base and the tip.
3. A Bishop (parallel-transport) frame is integrated from the known base frame: R′ = R[ω]×
   with ω = (0, −κ₂, κ₁) — the tube axis is the local x, the curvature lives in the local
   (y, z) plane, and ω_x = 0 because a Bishop frame does not twist — and p′ = R e_x.

The calibration registers the reconstruction to ground-truth shapes from open-loop data
(paper IV-B-1): the fibre's roll in the channel (an offset and a rate along the arc) and a
curvature gain (the paper's FBG underestimated curvature, Section V).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.optimize import least_squares

from twin.sensors.fbg import FbgMeasurement, Fibre

STEP = 0.5e-3  # m, integration step; each step is an exact rotation, so this only resolves κ(s)
CALIBRATION_POINTS = 20  # arc lengths per shape at which the registration compares positions


@dataclass(frozen=True)
class Calibration:
    """What registration to ground truth found; the default is the uncalibrated fibre."""

    twist_offset: float = 0.0  # rad, roll of the fibre relative to the tube at the base
    twist_rate: float = 0.0  # rad/m
    curvature_gain: float = 1.0  # tube curvature per measured fibre curvature


@dataclass(frozen=True)
class FibreShape:
    arcs: np.ndarray  # (M,) from 0 (base) to the tube length (tip)
    positions: np.ndarray  # (M, 3)
    rotations: np.ndarray  # (M, 3, 3) Bishop frames; column 0 is the tangent

    @property
    def tip_position(self) -> np.ndarray:
        return self.positions[-1]

    @property
    def tip_rotation(self) -> np.ndarray:
        return self.rotations[-1]

    def positions_at(self, arcs: np.ndarray) -> np.ndarray:
        return _positions_at(self.arcs, self.positions, arcs)


class Shape(Protocol):
    """A ground-truth shape as the calibration reads it (e.g. a `VisionShape`)."""

    def positions_at(self, arcs: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True, eq=False)
class ShapeReconstruction:
    fibre: Fibre
    length: float  # m, reconstruct from the base to here (the tube's tip)
    base_position: np.ndarray  # (3,) the fibre's fixed start: the first link's origin
    base_rotation: np.ndarray  # (3, 3) its frame; column 0 along the tube
    calibration: Calibration = field(default_factory=Calibration)

    @property
    def arcs(self) -> np.ndarray:
        return np.linspace(0.0, self.length, int(np.ceil(self.length / STEP)) + 1)

    def curvatures(self, measurement: FbgMeasurement) -> np.ndarray:
        """(K, 2) calibrated tube curvature at the stations."""
        return self._curvatures(measurement.wavelengths[None], self.calibration)[0]

    def shape(self, measurement: FbgMeasurement) -> FibreShape:
        positions, rotations = self._integrate(measurement.wavelengths[None], self.calibration)
        return FibreShape(self.arcs, positions[0], rotations[0])

    def _curvatures(self, wavelengths: np.ndarray, calibration: Calibration) -> np.ndarray:
        stations = np.asarray(self.fibre.stations)
        twist = calibration.twist_offset + calibration.twist_rate * stations
        return calibration.curvature_gain * station_curvatures(self.fibre, wavelengths, twist)

    def _integrate(
        self, wavelengths: np.ndarray, calibration: Calibration
    ) -> tuple[np.ndarray, np.ndarray]:
        """Shapes of a batch (B, K, C) of measurements: positions (B, M, 3), frames."""
        arcs = self.arcs
        middles = (arcs[:-1] + arcs[1:]) / 2
        # Linear, extrapolated linearly to base and tip: the bending moment, and so κ, varies
        # smoothly and roughly linearly along the hanging tube (tip moment against the
        # magnets' weight). A natural cubic spline did no better on the long tube's shapes
        # (mean tip error 0.175 vs 0.186 mm without noise), holding the end values worse.
        weights = interpolation_weights(np.asarray(self.fibre.stations), middles)
        along = np.einsum("mk,bkj->bmj", weights, self._curvatures(wavelengths, calibration))
        return integrate_bishop(np.diff(arcs), along, self.base_position, self.base_rotation)


def station_curvatures(fibre: Fibre, wavelengths: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """(..., K, 2) curvature vectors from wavelengths (..., K, C), for cores rolled by `twist`
    (K,): per station, least squares for (e, κ₁, κ₂) over all cores."""
    strains = (wavelengths / np.asarray(fibre.bragg_wavelengths)[:, None] - 1) / (
        1 - fibre.photoelastic
    )
    offsets = fibre.core_offsets(twist)  # (K, C, 2)
    design = np.concatenate([np.ones((*offsets.shape[:2], 1)), -offsets], axis=2)
    solution = np.einsum("kjc,...kc->...kj", np.linalg.pinv(design), strains)
    return solution[..., 1:]


def interpolation_weights(knots: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """(M, K) weights w with f(arcs) = w @ f(knots): piecewise linear between increasing
    knots, and linear from the nearest pair beyond either end."""
    right = np.clip(np.searchsorted(knots, arcs), 1, len(knots) - 1)
    left = right - 1
    fraction = (arcs - knots[left]) / (knots[right] - knots[left])
    weights = np.zeros((len(arcs), len(knots)))
    rows = np.arange(len(arcs))
    weights[rows, left] = 1 - fraction
    weights[rows, right] = fraction
    return weights


def integrate_bishop(
    steps: np.ndarray, curvatures: np.ndarray, base_position: np.ndarray, base_rotation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate R′ = R[ω]×, ω = (0, −κ₂, κ₁), p′ = R e_x over steps h (M,) with curvature
    (B, M, 2) held over each step: R ← R exp(hω), p ← p + h R J(hω) e_x, both exact for
    constant κ (J is the left Jacobian of SO(3)), so a circular arc comes out exactly."""
    omega = np.zeros((*curvatures.shape[:2], 3))
    omega[..., 1] = -curvatures[..., 1]
    omega[..., 2] = curvatures[..., 0]
    turns, advances = _exp_and_advance(steps[None, :, None] * omega)
    batch, count = curvatures.shape[:2]
    rotations = np.empty((batch, count + 1, 3, 3))
    positions = np.empty((batch, count + 1, 3))
    rotations[:, 0] = base_rotation
    positions[:, 0] = base_position
    for m in range(count):
        positions[:, m + 1] = positions[:, m] + steps[m] * np.einsum(
            "bij,bj->bi", rotations[:, m], advances[:, m]
        )
        rotations[:, m + 1] = rotations[:, m] @ turns[:, m]
    return positions, rotations


def _exp_and_advance(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """exp([θ]×) and J(θ) e_x for rotation vectors θ (..., 3), by Rodrigues' formula with
    sin t/t, (1 − cos t)/t², (t − sin t)/t³ written so that t → 0 loses no precision."""
    t = np.linalg.norm(theta, axis=-1)[..., None, None]
    a = np.sinc(t / np.pi)
    b = 0.5 * np.sinc(t / (2 * np.pi)) ** 2
    c = np.divide(1 - a, t**2, out=np.full_like(t, 1 / 6), where=t > 0)
    hat = np.zeros((*theta.shape[:-1], 3, 3))
    hat[..., 0, 1], hat[..., 0, 2], hat[..., 1, 2] = -theta[..., 2], theta[..., 1], -theta[..., 0]
    hat = hat - np.swapaxes(hat, -1, -2)
    squared = hat @ hat
    identity = np.eye(3)
    turn = identity + a * hat + b * squared
    jacobian = identity + b * hat + c * squared
    return turn, jacobian[..., :, 0]


def _positions_at(grid: np.ndarray, positions: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """Positions (..., A, 3) at `arcs` from positions (..., M, 3) on the integration grid,
    linearly between grid points (chord error ≤ κ STEP²/8 ≈ 0.3 µm)."""
    return np.einsum("am,...mi->...ai", interpolation_weights(grid, arcs), positions)


def calibrate(
    reconstruction: ShapeReconstruction, pairs: Sequence[tuple[FbgMeasurement, Shape]]
) -> Calibration:
    """Register the fibre to ground-truth shapes (paper IV-B-1): the twist offset, twist rate
    and curvature gain that minimise the position error at points along every shape."""
    grid = reconstruction.arcs
    arcs = reconstruction.length * np.arange(1, CALIBRATION_POINTS + 1) / CALIBRATION_POINTS
    wavelengths = np.stack([measurement.wavelengths for measurement, _ in pairs])
    targets = np.stack([truth.positions_at(arcs) for _, truth in pairs])

    def residuals(x: np.ndarray) -> np.ndarray:
        calibration = Calibration(*x)
        positions, _ = reconstruction._integrate(wavelengths, calibration)
        return (_positions_at(grid, positions, arcs) - targets).ravel()

    start = _initial_guess(reconstruction, wavelengths, targets)
    scale = np.array([1.0, 1.0 / reconstruction.length, 1.0])
    solution = least_squares(residuals, start, x_scale=scale)
    offset, rate, gain = solution.x
    return Calibration(float(np.angle(np.exp(1j * offset))), float(rate), float(gain))


def _initial_guess(
    reconstruction: ShapeReconstruction, wavelengths: np.ndarray, targets: np.ndarray
) -> np.ndarray:
    """Twist offset and gain from the tips' sideways deflection seen from the base: for small
    bending a roll φ of the cores rolls the reconstructed shape by −φ about the base axis."""
    positions, _ = reconstruction._integrate(wavelengths, Calibration())
    across = reconstruction.base_rotation[:, 1:]
    seen = (targets[:, -1] - reconstruction.base_position) @ across
    sensed = (positions[:, -1] - reconstruction.base_position) @ across
    seen_c, sensed_c = seen[:, 0] + 1j * seen[:, 1], sensed[:, 0] + 1j * sensed[:, 1]
    roll = np.angle(np.sum(seen_c * np.conj(sensed_c)))
    gain = np.sum(np.abs(seen_c)) / np.sum(np.abs(sensed_c))
    return np.array([roll, 0.0, gain])
