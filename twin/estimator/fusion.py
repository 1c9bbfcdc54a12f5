"""Observer-based fusion of the model's and the FBG's tip pose (paper IV-B-2, Appendix B).

Position and orientation are fused separately, each by a Kalman state estimator (filterpy)
on a disturbance-augmented linear model. For a quantity v (the tip position, or the angles
(θ_y, θ_z)) the state is x = [v, d]: d is the model's slowly varying error (its disturbance).

    x_{k+1} = A_d x_k + B_d u_k,  A_d = I, B_d = [I; 0], u_k = Δv_model    (Eq. 23)
    y_k = C_d x_k,  C_d = [[I, I], [I, 0]],  y = [v_model; v_FBG]           (l = 2n rows)

so the model drives the prediction with its increments (it is smooth but biased) and the
FBG anchors the absolute value (unbiased after calibration, but noisy). The covariances:
Q = diag(q_v I, q_d I)·Δt: q_v is the variance rate (per second) of the model's increment
error and q_d the random-walk rate of its disturbance, so the filter's behaviour does not
change with the control rate; R = diag(r_model I, r_fbg I). Eqs. 24-27 are filterpy's
predict/update, written out (`_observe_kernel`) on arrays made once: filterpy's own copies,
checks and deepcopy cost ~50 µs a tick for two 4–6-state filters, the arithmetic ~1 µs
(tests/test_estimator_fusion.py keeps filterpy as the reference, equal to 1e-12). A dropped
FBG sample updates with the model rows alone.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from twin.estimator.angles import rotation_towards, tip_angles, tip_axis
from twin.estimator.model import ModelEstimator
from twin.loop import Estimate, Readings
from twin.sensors import FBG, FbgMeasurement, ShapeReconstruction
from twin.sensors.reconstruction import interpolation_weights
from twin.sensors.stage import STAGE


@dataclass(frozen=True)
class Noise:
    """Standard deviations (SI: m for positions, rad for angles) of one fused quantity."""

    model_increment: float  # sqrt(q_v), per √s
    model_disturbance: float  # sqrt(q_d), per √s
    model: float  # sqrt(r_model)
    fbg: float  # sqrt(r_fbg)


class KalmanArrays:
    """The filter's state and model, as filterpy's `KalmanFilter` names them; updated in
    place, so what a caller holds (or sets, e.g. `P[:] = inf`) is what the next step sees."""

    def __init__(self, n: int, Q: np.ndarray) -> None:
        eye, zero = np.eye(n), np.zeros((n, n))
        self.x = np.zeros(2 * n)
        self.P = np.eye(2 * n)
        self.F = np.eye(2 * n)  # A_d = I (the kernel relies on it)
        self.B = np.vstack([eye, zero])  # B_d = [I; 0] (the kernel relies on it)
        self.Q = Q


class DisturbanceObserver:
    """One Kalman estimator of an n-vector from model and FBG measurements (Appendix B)."""

    def __init__(self, n: int, noise: Noise, dt: float) -> None:
        self.n = n
        self.noise = noise
        eye, zero = np.eye(n), np.zeros((n, n))
        self._C = np.block([[eye, eye], [eye, zero]])  # Eq. 25's C_d
        self._R = np.diag([noise.model**2] * n + [noise.fbg**2] * n)
        self._C_model = np.ascontiguousarray(self._C[:n])  # the rows of a dropped FBG tick
        self._R_model = np.ascontiguousarray(self._R[:n, :n])
        rates = [noise.model_increment**2] * n + [noise.model_disturbance**2] * n
        self.filter = KalmanArrays(n, np.diag(rates) * dt)
        self._start_P = np.diag([noise.fbg**2] * n + [noise.fbg**2] * n)
        self._z = np.empty(2 * n)
        self._last_model = np.empty(n)
        self._started = False

    def reset(self) -> None:
        self._started = False

    def update(self, model: np.ndarray, fbg: np.ndarray | None) -> np.ndarray:
        """The fused estimate after one model value and, if not dropped, one FBG value."""
        f, n = self.filter, self.n
        predict = self._started
        if not predict:  # start on the FBG's word, the model's offset from it
            start = fbg if fbg is not None else model
            f.x[:n] = start
            f.x[n:] = model - start
            f.P[:] = self._start_P
            self._started = True
        if fbg is None:
            z, H, R = model, self._C_model, self._R_model
        else:
            z, H, R = self._z, self._C, self._R
            z[:n] = model
            z[n:] = fbg
        finite = _kernels().observe(
            f.x, f.P, f.Q, np.asarray(model, dtype=float), self._last_model, z, H, R, predict
        )  # Eqs. 23-27, and P made symmetric against round-off
        if not finite:  # a diverged filter must not pass as an estimate
            return np.full(n, np.nan)
        return f.x[:n].copy()


def _observe_kernel(
    x: np.ndarray,
    P: np.ndarray,
    Q: np.ndarray,
    model: np.ndarray,
    last_model: np.ndarray,
    z: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    predict: bool,
) -> bool:
    """One predict (if `predict`) with u = model − last_model, then one update with z, H, R,
    in place on x, P; `last_model` becomes `model`. filterpy's equations in its order:
        x ← F x + B u, P ← F P Fᵀ + Q        (F = I, B = [I; 0])
        y = z − H x, S = H P Hᵀ + R, K = P Hᵀ S⁻¹, x ← x + K y,
        P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ  (Joseph form), then P ← (P + Pᵀ)/2.
    False (x, P left as they are) where P is not finite: the filter has diverged."""
    n = model.shape[0]
    if predict:
        x[:n] += model - last_model  # B u with B = [I; 0]
        P += Q  # F P Fᵀ + Q with F = I
    last_model[:] = model
    if not np.isfinite(P).all():
        return False
    y = z - H @ x
    PHT = P @ H.T
    K = PHT @ np.linalg.inv(H @ PHT + R)
    x += K @ y
    IKH = np.eye(x.shape[0]) - K @ H
    joseph = IKH @ P @ IKH.T + K @ R @ K.T
    P[:] = (joseph + joseph.T) / 2
    return bool(np.isfinite(P).all())


class _Kernels:
    def __init__(self, observe: Callable[..., bool]) -> None:
        self.observe = observe


@functools.cache
def _kernels() -> _Kernels:
    """Compiled on first use, not at import, as `twin.field.fitted._kernels` (importing numba
    alone takes ~0.2 s); `cache=True` keeps the machine code in __pycache__."""
    import numba

    return _Kernels(numba.njit(cache=True)(_observe_kernel))


class FusionEstimator:
    """Model + FBG, fused: the estimate the closed-loop controller acts on."""

    def __init__(
        self,
        model: ModelEstimator,
        reconstruction: ShapeReconstruction,
        segment_arcs: np.ndarray,
        base_rotation: np.ndarray,
        position_noise: Noise,
        angle_noise: Noise,
        dt: float,
    ) -> None:
        self.model = model
        self.reconstruction = reconstruction
        self.segment_arcs = segment_arcs
        self._arc_share = (segment_arcs / segment_arcs[-1])[:, None]  # 0 at the base, 1 at the tip
        self.base_rotation = base_rotation
        self.position = DisturbanceObserver(3, position_noise, dt)
        self.angles = DisturbanceObserver(2, angle_noise, dt)
        self._segment_weights: tuple[object, np.ndarray] | None = None

    def reset(self) -> None:
        self.model.reset()
        self.position.reset()
        self.angles.reset()

    def update(self, time: float, measurements: Readings, currents: np.ndarray) -> Estimate:
        model = self.model.update(time, measurements, currents)
        stage = measurements.latest(STAGE)
        fbg = self._fbg_estimate(
            time, measurements.latest(FBG), 0.0 if stage is None else stage.position
        )
        model_angles = tip_angles(model.tip_rotation, self.base_rotation)
        position = self.position.update(
            model.tip_position, None if fbg is None else fbg.tip_position
        )
        angles = self.angles.update(
            model_angles, None if fbg is None else tip_angles(fbg.tip_rotation, self.base_rotation)
        )
        shift = position - model.tip_position
        sources = {"model": model} if fbg is None else {"model": model, "fbg": fbg}
        return Estimate(
            time=time,
            tip_position=position,
            tip_rotation=rotation_towards(tip_axis(angles, self.base_rotation)),
            segment_positions=self._shape_to(position, model if fbg is None else fbg),
            magnet_positions=model.magnet_positions + shift,
            converged=model.converged,
            sources=sources,
            dropped=() if fbg is not None else ("fbg",),
        )

    def _shape_to(self, tip: np.ndarray, source: Estimate) -> np.ndarray:
        """The fusion fuses the tip alone (Eqs. 23-27); the shape drawn with it is the
        fibre's (which, unlike the model, feels a phantom's walls), or the model's on a
        dropped FBG tick, bent to the fused tip by a correction growing with arc length from
        the base, which does not move. Moving the model's whole shape by the tip's correction
        instead put the segments 12.3 mm (mean) from the plant's in `artery_horizontal` (0.37
        mm this way) and 1.49 mm in free space (0.84 mm, `closed_line_rig_100Hz`)."""
        return source.segment_positions + self._arc_share * (tip - source.tip_position)

    def _weights(self) -> np.ndarray:
        """(S, M) interpolation from the reconstruction's grid to the segment ends: what
        `FibreShape.positions_at` computes, made once per reconstruction."""
        held = self._segment_weights
        if held is None or held[0] is not self.reconstruction:
            grid = self.reconstruction.arcs
            held = (self.reconstruction, interpolation_weights(grid, self.segment_arcs))
            self._segment_weights = held
        return held[1]

    def _fbg_estimate(
        self, time: float, measurement: FbgMeasurement | None, stage: float
    ) -> Estimate | None:
        """The fibre's shape, from a base the stage has moved `stage` (m) along its axis:
        the stage translates the whole fibre, so the shape is reconstructed once and moved."""
        if measurement is None:
            return None  # no sample yet, or the sensor dropped out
        shape = self.reconstruction.shape(measurement)
        shift = stage * self.base_rotation[:, 0]
        return Estimate(
            time=time,
            tip_position=shape.tip_position + shift,
            tip_rotation=shape.tip_rotation,
            segment_positions=self._weights() @ shape.positions + shift,
            magnet_positions=shape.tip_position[None, :] + shift,
        )
