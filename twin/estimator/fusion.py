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
change with the control rate; R = diag(r_model I, r_fbg I). Eqs. 24-27 are
filterpy's predict/update. A dropped FBG sample updates with the model rows alone.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from twin.estimator.angles import rotation_towards, tip_angles, tip_axis
from twin.estimator.model import ModelEstimator
from twin.loop import Estimate
from twin.sensors import FbgMeasurement, ShapeReconstruction
from twin.sensors.reconstruction import interpolation_weights


@dataclass(frozen=True)
class Noise:
    """Standard deviations (SI: m for positions, rad for angles) of one fused quantity."""

    model_increment: float  # sqrt(q_v), per √s
    model_disturbance: float  # sqrt(q_d), per √s
    model: float  # sqrt(r_model)
    fbg: float  # sqrt(r_fbg)


class DisturbanceObserver:
    """One Kalman estimator of an n-vector from model and FBG measurements (Appendix B)."""

    def __init__(self, n: int, noise: Noise, dt: float) -> None:
        self.n = n
        self.noise = noise
        eye, zero = np.eye(n), np.zeros((n, n))
        self._C = np.block([[eye, eye], [eye, zero]])  # Eq. 25's C_d
        self._R = np.diag([noise.model**2] * n + [noise.fbg**2] * n)
        self.filter = KalmanFilter(dim_x=2 * n, dim_z=2 * n, dim_u=n)
        self.filter.F = np.eye(2 * n)
        self.filter.B = np.vstack([eye, zero])
        rates = [noise.model_increment**2] * n + [noise.model_disturbance**2] * n
        self.filter.Q = np.diag(rates) * dt
        self._last_model: np.ndarray | None = None

    def reset(self) -> None:
        self._last_model = None

    def update(self, model: np.ndarray, fbg: np.ndarray | None) -> np.ndarray:
        """The fused estimate after one model value and, if not dropped, one FBG value."""
        with np.errstate(invalid="ignore", over="ignore"):  # divergence is checked below
            return self._update(model, fbg)

    def _update(self, model: np.ndarray, fbg: np.ndarray | None) -> np.ndarray:
        f, n = self.filter, self.n
        if self._last_model is None:  # start on the FBG's word, the model's offset from it
            start = fbg if fbg is not None else model
            f.x = np.concatenate([start, model - start])
            f.P = np.diag([self.noise.fbg**2] * n + [self.noise.fbg**2] * n)
        else:
            f.predict(u=model - self._last_model)  # Eqs. 23-24
        self._last_model = model
        if fbg is None:
            f.update(model, R=self._R[:n, :n], H=self._C[:n])
        else:
            f.update(np.concatenate([model, fbg]), R=self._R, H=self._C)  # Eqs. 25-27
        f.P = (f.P + f.P.T) / 2  # keep P symmetric against round-off
        if not np.isfinite(f.P).all():  # a diverged filter must not pass as an estimate
            return np.full(n, np.nan)
        return f.x[:n].copy()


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
        self.base_rotation = base_rotation
        self.position = DisturbanceObserver(3, position_noise, dt)
        self.angles = DisturbanceObserver(2, angle_noise, dt)
        self._segment_weights: tuple[object, np.ndarray] | None = None

    def reset(self) -> None:
        self.model.reset()
        self.position.reset()
        self.angles.reset()

    def update(
        self, time: float, measurements: Mapping[str, object], currents: np.ndarray
    ) -> Estimate:
        model = self.model.update(time, measurements, currents)
        fbg = self._fbg_estimate(time, measurements.get("fbg"))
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
            segment_positions=model.segment_positions + shift,
            magnet_positions=model.magnet_positions + shift,
            converged=model.converged,
            sources=sources,
            dropped=() if fbg is not None else ("fbg",),
        )

    def _weights(self) -> np.ndarray:
        """(S, M) interpolation from the reconstruction's grid to the segment ends: what
        `FibreShape.positions_at` computes, made once per reconstruction."""
        held = self._segment_weights
        if held is None or held[0] is not self.reconstruction:
            grid = self.reconstruction.arcs
            held = (self.reconstruction, interpolation_weights(grid, self.segment_arcs))
            self._segment_weights = held
        return held[1]

    def _fbg_estimate(self, time: float, measurement: object) -> Estimate | None:
        if not isinstance(measurement, FbgMeasurement):
            return None  # no sample yet, or the sensor dropped out
        shape = self.reconstruction.shape(measurement)
        return Estimate(
            time=time,
            tip_position=shape.tip_position,
            tip_rotation=shape.tip_rotation,
            segment_positions=np.einsum("am,...mi->...ai", self._weights(), shape.positions),
            magnet_positions=shape.tip_position[None, :],
        )
