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

from twin.controller.programme import RAMP
from twin.estimator.angles import tip_angles
from twin.field import FieldSource
from twin.loop import Command, Estimate, Target
from twin.navigation.route import Route
from twin.navigation.steering import Actuation, Dwell, Steering, clip_tilt
from twin.sensors.stage import STAGE

NEAR_GAIN = 2.0  # 1/s: the stage's speed per m of the target's distance along the tip axis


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
    """A `Controller`: routes (one per target, in order) through the fused estimate.

    `decide` is the autopilot's judgement, in rates (`Steering`); `update` turns it into the
    command through the same `Actuation` the dm_env task steers with, so the task can be
    driven by the autopilot's decisions (`twin.envs.AutopilotPolicy`)."""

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
        self.actuation = Actuation(
            dt,
            base_rotation,
            field_model,
            limits,
            settings.max_tilt,
            settings.stroke,
            stage_start,
        )
        self.dwell = Dwell(settings.reach, settings.hold)
        self.reset()

    def reset(self) -> None:
        self.current = 0  # index of the route being followed
        self.actuation.reset()
        self.dwell.reset()
        self.backing_until = -math.inf

    @property
    def field_angles(self) -> np.ndarray:
        """(θ_y, θ_z) of the field in the base frame, rad."""
        return self.actuation.field_angles

    @property
    def stage_set(self) -> float:
        """m, where the stage is asked to go."""
        return self.actuation.stage_set

    @property
    def route(self) -> Route:
        return self.routes[min(self.current, len(self.routes) - 1)]

    def update(self, time: float, estimate: Estimate) -> Command:
        return self.actuation.command(time, self.decide(time, estimate), estimate)

    def decide(self, time: float, estimate: Estimate) -> Steering:
        """This tick's steering; it moves on to the next target once one is reached."""
        s = self.settings
        tip = estimate.tip_position
        stage = estimate.readings.latest(STAGE)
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
        rate = np.clip(s.gain * error, -s.max_rate, s.max_rate)
        velocity = self._stage_velocity(time, route, estimate, progress, off, near, error, force)
        velocity = velocity if time >= RAMP else 0.0
        return Steering(rate, s.field, velocity, Target(route.end, wanted))

    def _advance_target(self, time: float, tip: np.ndarray) -> None:
        if self.current >= len(self.routes):
            return
        if self.dwell.update(time, float(np.linalg.norm(self.route.end - tip))):
            self.current += 1
            self.dwell.reset()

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
        return clip_tilt(direction, self.base_rotation, self.settings.max_tilt)


def direction_angles(direction: np.ndarray, base_rotation: np.ndarray) -> np.ndarray:
    """(θ_y, θ_z) of a world direction, as `tip_angles` gives them for a tip axis."""
    frame = np.zeros((3, 3))
    frame[:, 0] = direction / np.linalg.norm(direction)
    return tip_angles(frame, base_rotation)
