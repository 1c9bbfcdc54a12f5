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

import functools
from collections.abc import Callable, Sequence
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

    @functools.cached_property
    def arcs(self) -> np.ndarray:
        arcs = np.linspace(0.0, self.length, int(np.ceil(self.length / STEP)) + 1)
        arcs.flags.writeable = False  # shared by every shape reconstructed
        return arcs

    @functools.cached_property
    def _grid(self) -> tuple[np.ndarray, np.ndarray]:
        """The integration steps (M,) and the (M, K) weights that carry κ from the stations
        to each step's middle: fixed by the fibre and the length, so made once."""
        arcs = self.arcs
        middles = (arcs[:-1] + arcs[1:]) / 2
        return np.diff(arcs), interpolation_weights(np.asarray(self.fibre.stations), middles)

    @functools.cached_property
    def _solver(self) -> np.ndarray:
        """The per-station least-squares solver of `station_curvatures` for this calibration's
        twist: it depends on nothing measured, so it is made once."""
        return station_solver(self.fibre, self._twist(self.calibration))

    def curvatures(self, measurement: FbgMeasurement) -> np.ndarray:
        """(K, 2) calibrated tube curvature at the stations."""
        return self._curvatures(measurement.wavelengths[None], self.calibration)[0]

    def shape(self, measurement: FbgMeasurement) -> FibreShape:
        positions, rotations = self._integrate(measurement.wavelengths[None], self.calibration)
        return FibreShape(self.arcs, positions[0], rotations[0])

    def positions_at(
        self, wavelengths: np.ndarray, arcs: np.ndarray, calibration: Calibration
    ) -> np.ndarray:
        """(B, A, 3) positions at `arcs` on the shapes of a batch (B, K, C) of measurements,
        the fibre registered as `calibration` says."""
        positions, _ = self._integrate(wavelengths, calibration)
        return _positions_at(self.arcs, positions, arcs)

    def _twist(self, calibration: Calibration) -> np.ndarray:
        return calibration.twist_offset + calibration.twist_rate * np.asarray(self.fibre.stations)

    def _curvatures(self, wavelengths: np.ndarray, calibration: Calibration) -> np.ndarray:
        solver = (
            self._solver
            if calibration is self.calibration
            else station_solver(self.fibre, self._twist(calibration))
        )
        return calibration.curvature_gain * solve_stations(self.fibre, wavelengths, solver)

    def _integrate(
        self, wavelengths: np.ndarray, calibration: Calibration
    ) -> tuple[np.ndarray, np.ndarray]:
        """Shapes of a batch (B, K, C) of measurements: positions (B, M, 3), frames."""
        steps, weights = self._grid
        # Linear, extrapolated linearly to base and tip: the bending moment, and so κ, varies
        # smoothly and roughly linearly along the hanging tube (tip moment against the
        # magnets' weight). A natural cubic spline did no better on the long tube's shapes
        # (mean tip error 0.175 vs 0.186 mm without noise), holding the end values worse.
        along = np.einsum("mk,bkj->bmj", weights, self._curvatures(wavelengths, calibration))
        return integrate_bishop(steps, along, self.base_position, self.base_rotation)


def station_curvatures(fibre: Fibre, wavelengths: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """(..., K, 2) curvature vectors from wavelengths (..., K, C), for cores rolled by `twist`
    (K,): per station, least squares for (e, κ₁, κ₂) over all cores."""
    return solve_stations(fibre, wavelengths, station_solver(fibre, twist))


def station_solver(fibre: Fibre, twist: np.ndarray) -> np.ndarray:
    """(K, 3, C) pseudo-inverses of each station's design matrix, for cores rolled by `twist`."""
    offsets = fibre.core_offsets(twist)  # (K, C, 2)
    design = np.concatenate([np.ones((*offsets.shape[:2], 1)), -offsets], axis=2)
    return np.linalg.pinv(design)


def solve_stations(fibre: Fibre, wavelengths: np.ndarray, solver: np.ndarray) -> np.ndarray:
    """(..., K, 2) curvature vectors from wavelengths (..., K, C) by a `station_solver`."""
    strains = (wavelengths / np.asarray(fibre.bragg_wavelengths)[:, None] - 1) / (
        1 - fibre.photoelastic
    )
    solution = np.einsum("kjc,...kc->...kj", solver, strains)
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
    constant κ (J is the left Jacobian of SO(3)), so a circular arc comes out exactly.

    The recursion runs compiled (numba): step by step in numpy it cost ~1 ms a shape."""
    return _kernels().bishop(
        np.ascontiguousarray(steps, dtype=float),
        np.ascontiguousarray(curvatures, dtype=float),
        np.ascontiguousarray(base_position, dtype=float),
        np.ascontiguousarray(base_rotation, dtype=float),
    )


def _sinc(x: float) -> float:
    """numpy's sinc, sin(πx)/(πx), as numpy computes it (x = 0 stands in as 1e-20)."""
    y = np.pi * (x if x != 0.0 else 1.0e-20)
    return np.sin(y) / y


def _bishop_kernel(
    steps: np.ndarray, curvatures: np.ndarray, base_position: np.ndarray, base_rotation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """`integrate_bishop`'s recursion, with exp([θ]×) and J(θ) e_x by Rodrigues' formula:
    sin t/t, (1 − cos t)/t² = ½ sinc²(t/2) and (1 − sin t/t)/t², written as the numpy
    version was (tests/test_sensors_fbg.py keeps it as the reference)."""
    batch, count = curvatures.shape[0], curvatures.shape[1]
    rotations = np.empty((batch, count + 1, 3, 3))
    positions = np.empty((batch, count + 1, 3))
    hat = np.zeros((3, 3))
    squared = np.empty((3, 3))
    turn = np.empty((3, 3))
    advance = np.empty(3)
    for b in range(batch):
        rotations[b, 0] = base_rotation
        positions[b, 0] = base_position
        for m in range(count):
            h = steps[m]
            t0, t1, t2 = 0.0, h * -curvatures[b, m, 1], h * curvatures[b, m, 0]
            t = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            a = _sinc(t / np.pi)
            s = _sinc(t / (2 * np.pi))
            half = 0.5 * s**2
            c = (1 - a) / t**2 if t > 0 else 1 / 6
            hat[0, 1], hat[0, 2], hat[1, 2] = -t2, t1, -t0
            hat[1, 0], hat[2, 0], hat[2, 1] = t2, -t1, t0
            for i in range(3):
                for j in range(3):
                    total = 0.0
                    for k in range(3):
                        total += hat[i, k] * hat[k, j]
                    squared[i, j] = total
            for i in range(3):
                for j in range(3):
                    turn[i, j] = (1.0 if i == j else 0.0) + a * hat[i, j] + half * squared[i, j]
                advance[i] = (1.0 if i == 0 else 0.0) + half * hat[i, 0] + c * squared[i, 0]
            for i in range(3):
                moved = 0.0
                for j in range(3):
                    moved += rotations[b, m, i, j] * advance[j]
                positions[b, m + 1, i] = positions[b, m, i] + h * moved
                for j in range(3):
                    total = 0.0
                    for k in range(3):
                        total += rotations[b, m, i, k] * turn[k, j]
                    rotations[b, m + 1, i, j] = total
    return positions, rotations


def _positions_at(grid: np.ndarray, positions: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """Positions (..., A, 3) at `arcs` from positions (..., M, 3) on the integration grid,
    linearly between grid points (chord error ≤ κ STEP²/8 ≈ 0.3 µm). A matmul, not an
    einsum: numpy's einsum does not reach BLAS, 13 µs against 1.3 for (40, 60) @ (60, 3)."""
    return interpolation_weights(grid, arcs) @ positions


def calibrate(
    reconstruction: ShapeReconstruction, pairs: Sequence[tuple[FbgMeasurement, Shape]]
) -> Calibration:
    """Register the fibre to ground-truth shapes (paper IV-B-1): the twist offset, twist rate
    and curvature gain that minimise the position error at points along every shape."""
    arcs = reconstruction.length * np.arange(1, CALIBRATION_POINTS + 1) / CALIBRATION_POINTS
    wavelengths = np.stack([measurement.wavelengths for measurement, _ in pairs])
    targets = np.stack([truth.positions_at(arcs) for _, truth in pairs])

    def residuals(x: np.ndarray) -> np.ndarray:
        return (reconstruction.positions_at(wavelengths, arcs, Calibration(*x)) - targets).ravel()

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


class _Kernels:
    def __init__(self, bishop: Callable[..., tuple[np.ndarray, np.ndarray]]) -> None:
        self.bishop = bishop


@functools.cache
def _kernels() -> _Kernels:
    """Compiled on first use, not at import, as `twin.field.fitted._kernels` (importing numba
    alone takes ~0.2 s); `cache=True` keeps the machine code in __pycache__."""
    import numba

    jit = numba.njit(cache=True)
    globals()["_sinc"] = jit(_sinc)  # the kernel calls it by its global name
    return _Kernels(jit(_bishop_kernel))
