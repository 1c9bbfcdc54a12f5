"""PI control of the tip orientation (paper IV-B-3, Eqs. 13-14, Fig. 6 block II-III).

    ė = θ_des - θ_est,  τ̇ = K_P e + K_I ∫e dt   (Eq. 13),  τ = ∫τ̇ dt

about the base frame's y and z axes. The field comes from τ = μ_est × B (Eq. 14), which
fixes only B's part perpendicular to μ: the twin takes the minimum-norm perpendicular part
B⊥ = (τ × μ)/|μ|² and adds a constant holding field along μ, which keeps the magnet's
orientation stable (a field across the dipole alone would leave it balanced on a knife edge)
and adds no torque. The currents then come from the inverse field map at the estimated
magnet position. While the coils saturate the integrators hold (anti-windup).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.controller.programme import ramp
from twin.controller.targets import Targets
from twin.estimator.angles import tip_angles
from twin.field import FieldSource, currents_for_field
from twin.field.wrench import cross
from twin.loop import Command, Estimate, Target


@dataclass(frozen=True)
class Gains:
    proportional: float  # K_P, N·m/(rad·s)
    integral: float  # K_I, N·m/(rad·s²)


class OrientationPI:
    def __init__(
        self,
        targets: Targets,
        gains: Gains,
        dt: float,
        dipole: float,
        hold_field: float,
        max_field: float,
        base_rotation: np.ndarray,
        field_model: FieldSource,
        limits: np.ndarray,
    ) -> None:
        self.targets = targets
        self.gains = gains
        self.dt = dt
        self.dipole = dipole  # |μ| of all tip magnets together, A·m²
        self.hold_field = hold_field
        self.max_field = max_field
        self.base_rotation = base_rotation
        self.field_model = field_model
        self.limits = limits
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(2)
        self.torque = np.zeros(2)  # about the base frame's y and z, N·m

    def update(self, time: float, estimate: Estimate) -> Command:
        target = Target(self.targets.position_at(time), self.targets.angles_at(time))
        error = target.angles - tip_angles(estimate.tip_rotation, self.base_rotation)
        integral = self.integral + error * self.dt
        rate = self.gains.proportional * error + self.gains.integral * integral  # Eq. 13
        torque = self.torque + rate * self.dt
        field, capped = self._field(torque, estimate.tip_rotation[:, 0], ramp(time))
        result = currents_for_field(
            self.field_model, field, estimate.magnet_positions[0], self.limits
        )
        if not (capped or result.saturated):  # anti-windup: integrate only what was made
            self.integral, self.torque = integral, torque
        return Command(result.currents, field, capped or result.saturated, target)

    def _field(self, torque: np.ndarray, axis: np.ndarray, hold: float) -> tuple[np.ndarray, bool]:
        mu = self.dipole * axis
        tau = self.base_rotation @ np.array([0.0, torque[0], torque[1]])
        field = cross(tau, mu) / (mu @ mu) + hold * self.hold_field * axis  # Eq. 14 inverted
        size = float(np.linalg.norm(field))
        if size > self.max_field:
            return field * (self.max_field / size), True
        return field, False
