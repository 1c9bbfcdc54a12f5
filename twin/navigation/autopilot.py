"""The autopilot: steers the tube along a phantom's centreline to each target in turn, with
what a rig has — the fused tip estimate (model + FBG), the stage's encoder and load cell,
the phantom's centreline and the target — never the plant's truth.

Every control tick:
- aim: a point `look_ahead` further along the route than the tip's projection on it (the
  turn from the route's tangent capped), or the target itself once the tip is within
  `aim_direct` of it; the wanted tip direction d points there from the estimated tip (near
  the target, from `look_ahead` behind it along its axis).
- field: the field's angles (θ_y, θ_z) integrate the tip's angle error, θ̇_B = k e
  (e = θ_d − θ_tip, the rate capped): the magnet lags the field by what the flexures and
  gravity resist, and the integral finds that lag. No proportional path: the quasi-static
  model in the estimate answers a field at once (it has no dynamics), and a direct path
  from estimate to field closes a loop that flips the estimate from tick to tick. The
  magnitude is constant (ramped up at the start as every field is); currents through the
  inverse map at the estimated magnet.
- stage: forward at up to `speed`, slowed while the tip points away from d; while the tip is
  off the route's lumen (in the wrong branch, or past a turn) it retracts; near the target
  it moves by the target's distance along the tip axis (back when it is behind the tip).
  While it backs out of the wrong branch the field holds: turning it towards the next
  branch from inside the last one would press the tube into the wall past its stops.
- walls: when the load cell reads more than `force_limit`, it backs off `back_off` at full
  speed and re-aims before going on.
- targets: one is done when the estimate has stayed within `reach` of it for `hold`; the
  next route starts from where the tip is. After the last, it holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.controller.programme import RAMP, ramp
from twin.estimator.angles import tip_angles, tip_axis
from twin.field import FieldSource, currents_for_field
from twin.loop import Command, Estimate, Target
from twin.navigation.route import Route
from twin.sensors.stage import STAGE

# m the stage's set point may lead its encoder: a blocked stage does not wind the set point
# up, and a hanging one (its servo sags ~0.5 mm under the tube's weight) is not held back
STAGE_LEAD = 3e-3
NEAR_GAIN = 2.0  # 1/s: the stage's speed per m of the target's distance along the tip axis
LEAD_LIMIT = math.radians(85)  # the field's angles stay where (θ_y, θ_z) are one-to-one


@dataclass(frozen=True)
class AutopilotSettings:
    """SI units; the scenario's `[control]` keys carry mm, mT and degrees."""

    field: float = 30e-3  # T
    look_ahead: float = 6e-3  # m
    aim_direct: float = 12e-3  # m
    gain: float = 1.5  # 1/s: rad/s the field turns per rad of tip-angle error
    max_rate: float = math.radians(60)  # rad/s, the fastest the field turns
    max_tilt: float = math.radians(75)  # the field's and the aim's angle from the base axis
    max_correction: float = math.radians(30)  # the aim's turn from the route's tangent
    speed: float = 5e-3  # m/s, the stage's forward speed
    slow_angle: float = math.radians(25)  # tip this far from d: the stage stops
    off_route: float = 0.8  # retract while the tip is off the route by this share of the lumen
    force_limit: float = 0.5  # N
    back_off: float = 3e-3  # m
    reach: float = 1.5e-3  # m
    hold: float = 0.6  # s
    stroke: tuple[float, float] = (-0.049, 0.049)  # m, the stage set point's range


class Autopilot:
    """A `Controller`: routes (one per target, in order) through the fused estimate."""

    def __init__(
        self,
        routes: list[Route],
        settings: AutopilotSettings,
        dt: float,
        base_rotation: np.ndarray,
        field_model: FieldSource,
        limits: np.ndarray,
        stage_start: float,
    ) -> None:
        self.routes = routes
        self.settings = settings
        self.dt = dt
        self.base_rotation = base_rotation
        self.field_model = field_model
        self.limits = limits
        self.stage_start = stage_start
        self.reset()

    def reset(self) -> None:
        self.current = 0  # index of the route being followed
        self.field_angles = np.zeros(2)  # (θ_y, θ_z) of the field in the base frame, rad
        self.stage_set = self.stage_start
        self.backing_until = -math.inf
        self.backing_from = self.stage_start
        self.within_since: float | None = None
        self.done_at: list[float] = []  # when the autopilot believed each target reached

    @property
    def route(self) -> Route:
        return self.routes[min(self.current, len(self.routes) - 1)]

    def update(self, time: float, estimate: Estimate) -> Command:
        s = self.settings
        tip = estimate.tip_position
        stage = estimate.readings.latest(STAGE)
        position = self.stage_set if stage is None else stage.position
        force = 0.0 if stage is None else stage.force
        self._advance_target(time, tip)
        route = self.route
        progress, off = route.project(tip)
        near = float(np.linalg.norm(route.end - tip)) < s.aim_direct
        aim = self._aim(route, tip, estimate.tip_rotation[:, 0], progress, near)
        wanted = direction_angles(aim, self.base_rotation)
        angles = tip_angles(estimate.tip_rotation, self.base_rotation)
        error = wanted - angles
        if not near and off > s.off_route * route.lumen_at(progress):
            error = np.zeros(2)  # backing out of the wrong branch: hold the field, not pull
        turn = np.clip(s.gain * error, -s.max_rate, s.max_rate) * self.dt
        lead = np.clip(self.field_angles + turn, -LEAD_LIMIT, LEAD_LIMIT)
        axis, capped = self._clip(tip_axis(lead, self.base_rotation))
        field = ramp(time) * s.field * axis
        result = currents_for_field(
            self.field_model, field, estimate.magnet_positions[0], self.limits
        )
        if not (capped or result.saturated):  # anti-windup, as the PI's
            self.field_angles = lead
        velocity = self._stage_velocity(time, route, estimate, progress, off, near, error, force)
        velocity = velocity if time >= RAMP else 0.0
        self.stage_set = float(
            np.clip(
                self.stage_set + velocity * self.dt,
                max(s.stroke[0], position - STAGE_LEAD),
                min(s.stroke[1], position + STAGE_LEAD),
            )
        )
        target = Target(route.end, wanted)
        return Command(result.currents, field, result.saturated, target, self.stage_set)

    def _advance_target(self, time: float, tip: np.ndarray) -> None:
        if self.current >= len(self.routes):
            return
        s = self.settings
        if np.linalg.norm(self.route.end - tip) > s.reach:
            self.within_since = None
            return
        if self.within_since is None:
            self.within_since = time
        if time - self.within_since >= s.hold:
            self.done_at.append(time)
            self.current += 1
            self.within_since = None

    def _stage_velocity(
        self,
        time: float,
        route: Route,
        estimate: Estimate,
        progress: float,
        off: float,
        near: bool,
        error: np.ndarray,
        force: float,
    ) -> float:
        s = self.settings
        if self.current >= len(self.routes):
            return 0.0  # every target done: hold
        if force > s.force_limit and time >= self.backing_until:
            self.backing_until = time + s.back_off / s.speed
        if time < self.backing_until:
            return -s.speed
        tip, estimate_axis = estimate.tip_position, estimate.tip_rotation[:, 0]
        pointing = max(0.0, 1.0 - float(np.linalg.norm(error)) / s.slow_angle)
        if near:
            # moving the tip along its axis shortens its way to the target by `along`
            along = float((route.end - tip) @ estimate_axis)
            return float(np.clip(NEAR_GAIN * along, -s.speed, s.speed))
        if off > s.off_route * route.lumen_at(progress):
            return -s.speed  # in the wrong branch or cut a corner: back out until on it
        return s.speed * pointing

    def _aim(
        self, route: Route, tip: np.ndarray, axis: np.ndarray, progress: float, near: bool
    ) -> np.ndarray:
        """The wanted tip direction: at the target when near it; else along the route's
        tangent, turned towards the route `look_ahead` ahead by at most `max_correction`
        (a tip far off the route must not ask for a direction across it)."""
        if near:  # from behind the tip: the way from the tip itself vanishes at the target
            return self._clip(route.end - (tip - self.settings.look_ahead * axis))[0]
        tangent = route.tangent_at(progress)
        towards = route.point_at(progress + self.settings.look_ahead) - tip
        across = towards - (towards @ tangent) * tangent
        size = float(np.linalg.norm(across))
        limit = self.settings.look_ahead * math.tan(self.settings.max_correction)
        if size > limit:
            across *= limit / size
        return self._clip(tangent * self.settings.look_ahead + across)[0]

    def _clip(self, direction: np.ndarray) -> tuple[np.ndarray, bool]:
        """The world direction turned back to at most `max_tilt` from the base axis (about
        the same azimuth), and whether it had to be."""
        t = self.base_rotation.T @ (direction / np.linalg.norm(direction))
        lateral = math.hypot(t[1], t[2])
        if math.atan2(lateral, t[0]) <= self.settings.max_tilt:
            return self.base_rotation @ t, False
        tilt = self.settings.max_tilt
        side = t[1:] / lateral if lateral > 0 else np.array([1.0, 0.0])
        clipped = np.array([math.cos(tilt), *(math.sin(tilt) * side)])
        return self.base_rotation @ clipped, True


def direction_angles(direction: np.ndarray, base_rotation: np.ndarray) -> np.ndarray:
    """(θ_y, θ_z) of a world direction, as `tip_angles` gives them for a tip axis."""
    frame = np.zeros((3, 3))
    frame[:, 0] = direction / np.linalg.norm(direction)
    return tip_angles(frame, base_rotation)
