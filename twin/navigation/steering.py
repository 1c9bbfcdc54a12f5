"""From steering rates to the rig's command — shared by the autopilot and the dm_env task, so
an agent steers through the same integration, tilt clip, anti-windup and inverse map.

Navigation steers in rates, as a person at the rig does: the field's direction turns at
(θ̇_y, θ̇_z) with a magnitude |B|, and the stage moves at a velocity. `Actuation` holds what
those rates integrate to — the field's angles and the stage's set point — and turns one tick's
`Steering` into a `Command`: currents through the inverse map at the estimated magnet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.controller.programme import ramp
from twin.estimator.angles import tip_axis
from twin.field import FieldSource, currents_for_field
from twin.loop import Command, Estimate, Target
from twin.sensors.stage import STAGE

LEAD_LIMIT = math.radians(85)  # the field's angles stay where (θ_y, θ_z) are one-to-one
# m the stage's set point may lead its encoder: a blocked stage does not wind the set point
# up, and a hanging one (its servo sags ~0.5 mm under the tube's weight) is not held back
STAGE_LEAD = 3e-3


@dataclass(frozen=True)
class Steering:
    """One tick's decision, in rates."""

    field_rate: np.ndarray  # (2,) rad/s: (θ̇_y, θ̇_z) of the field in the base frame
    field: float  # T, the magnitude (ramped in over the first second, as every run's)
    stage_velocity: float  # m/s, + inserting
    target: Target | None = None  # what the decision aims at, for the record


class Actuation:
    """Integrates `Steering` into the field's angles and the stage's set point, and makes the
    command for them.

    `stage_lead` (m) bounds how far the set point may run ahead of (or behind) the encoder:
    a slide held back by a wall must not wind up a set point it would lunge to."""

    def __init__(
        self,
        dt: float,
        base_rotation: np.ndarray,
        field_model: FieldSource,
        limits: np.ndarray,
        max_tilt: float,
        stroke: tuple[float, float],
        stage_start: float,
        stage_lead: float = STAGE_LEAD,
    ) -> None:
        self.dt = dt
        self.base_rotation = base_rotation
        self.field_model = field_model
        self.limits = limits
        self.max_tilt = max_tilt
        self.stroke = stroke
        self.stage_start = stage_start
        self.stage_lead = stage_lead
        self.reset()

    def reset(self) -> None:
        self.field_angles = np.zeros(2)  # (θ_y, θ_z) of the field in the base frame, rad
        self.stage_set = self.stage_start  # m, where the stage is asked to go

    def command(self, time: float, steering: Steering, estimate: Estimate) -> Command:
        """The command for `steering` at `time` (s), from the estimate the controller sees
        (its magnet position for the inverse map, its stage reading for the set point)."""
        lead = np.clip(self.field_angles + steering.field_rate * self.dt, -LEAD_LIMIT, LEAD_LIMIT)
        axis, capped = clip_tilt(
            tip_axis(lead, self.base_rotation), self.base_rotation, self.max_tilt
        )
        field = ramp(time) * steering.field * axis
        result = currents_for_field(
            self.field_model, field, estimate.magnet_positions[0], self.limits
        )
        if not (capped or result.saturated):  # anti-windup, as the PI's
            self.field_angles = lead
        stage = estimate.readings.latest(STAGE)
        position = self.stage_set if stage is None else stage.position
        self.stage_set = float(
            np.clip(
                self.stage_set + steering.stage_velocity * self.dt,
                max(self.stroke[0], position - self.stage_lead),
                min(self.stroke[1], position + self.stage_lead),
            )
        )
        return Command(result.currents, field, result.saturated, steering.target, self.stage_set)


def clip_tilt(
    direction: np.ndarray, base_rotation: np.ndarray, max_tilt: float
) -> tuple[np.ndarray, bool]:
    """The world direction turned back to at most `max_tilt` from the base axis (about the
    same azimuth), and whether it had to be."""
    t = base_rotation.T @ (direction / np.linalg.norm(direction))
    lateral = math.hypot(t[1], t[2])
    if math.atan2(lateral, t[0]) <= max_tilt:
        return base_rotation @ t, False
    side = t[1:] / lateral if lateral > 0 else np.array([1.0, 0.0])
    clipped = np.array([math.cos(max_tilt), *(math.sin(max_tilt) * side)])
    return base_rotation @ clipped, True


class Dwell:
    """Whether a point has stayed within `radius` of a target for `hold` seconds: what
    "reached" means for the autopilot (on its estimate) and for the dm_env task (on the
    truth)."""

    def __init__(self, radius: float, hold: float) -> None:
        self.radius = radius
        self.hold = hold
        self.reset()

    def reset(self) -> None:
        self.since: float | None = None  # s, when the point came within radius

    def update(self, time: float, distance: float) -> bool:
        """True once the point, `distance` (m) from the target at `time` (s), has held."""
        if distance > self.radius:
            self.since = None
            return False
        if self.since is None:
            self.since = time
        # ticks' times carry rounding: a hold of k periods is met on the k-th, as the
        # navigation metrics count it
        return time - self.since >= self.hold - 1e-9
