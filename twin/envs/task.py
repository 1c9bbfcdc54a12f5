"""The navigation task: steer the tube along the phantom's centreline to one target.

Observations are what a rig has — the fused estimate (model + FBG), the stage's encoder and
load cell, the field it commanded, the tip camera — never the plant's truth. Reward and
success are judged on the truth, as RL benchmarks judge them (CathSim, stEVE): a policy is
scored on where the tube really is, not on where it believes it is.

Action (float64, 4): θ̇_y, θ̇_z of the field's direction (rad/s), the field's magnitude at the
tip (T), the stage's velocity (m/s, + inserting) — integrated each control tick by the same
`Actuation` the autopilot steers through (tilt clipped, anti-windup, currents at the
estimated magnet, the field ramped in over the first second as in every run).

Reward per step: `progress_reward` × the step's gain in progress along the route (0 at the
approach in front of the entry, 1 at the target), less `force_penalty_per_N_s` × the true
wall force above its limit × the period, plus `success_bonus` on success.

Episodes end with discount 0 on success (the true tip within `reached_mm` of the target for
`reached_hold_s`, as the navigation metrics count "reached") or on a health failure (the
plant non-finite, MuJoCo reset its state, the estimator diverged, MuJoCo warned, flexures
past their stops: `LoopPhysics.failure` says which), whose step is paid nothing; at the time
limit with discount 1. Saturated coils are no failure — the rig saturates too — but the
`saturated` observation says so, and `field` is what the currents made.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from dm_control.rl import control
from dm_env import specs

from twin.envs.options import Options
from twin.envs.physics import LoopPhysics
from twin.navigation.route import Route
from twin.navigation.steering import Dwell, Steering
from twin.sensors.camera import TIP_CAMERA
from twin.sensors.stage import STAGE

Observation = OrderedDict[str, np.ndarray]


class NavigationTask(control.Task):
    def __init__(self, route: Route, options: Options) -> None:
        self.route = route
        self.options = options
        self._dwell = Dwell(options.reached_mm * 1e-3, options.reached_hold_s)
        rate, field, speed = options.max_steer_rate, options.max_field, options.max_stage_speed
        self._action_spec = specs.BoundedArray(
            (4,),
            np.float64,
            minimum=[-rate, -rate, 0.0, -speed],
            maximum=[rate, rate, field, speed],
            name="field_rate_y,field_rate_z,field,stage_velocity",
        )
        shapes = {
            "tip_position": (3,),  # m, the fused estimate
            "tip_direction": (3,),  # unit tube axis at the tip, estimated
            "stage_position": (1,),  # m, the encoder
            "wall_force": (1,),  # N, the load cell
            # T at the tip for the last period: what the commanded currents make there, by
            # the controller's field map at the estimated magnet (less than the action asked
            # for when the coils saturate)
            "field": (3,),
            "saturated": (1,),  # 1: the coils could not make the field the action asked for
            "field_angles": (2,),  # rad, (θ_y, θ_z): what the action's rates integrate
            "progress": (1,),  # 0..1 along the route, of the estimate
            "distance": (1,),  # m, estimate to target
            "to_target": (3,),  # m, the target less the estimated tip
        }
        self._observation_spec: OrderedDict[str, specs.Array] = OrderedDict(
            (name, specs.Array(shape, np.float64, name=name)) for name, shape in shapes.items()
        )
        if options.images:
            px = options.image_px
            self._observation_spec["image"] = specs.Array((px, px, 3), np.uint8, name="image")
        self._reward = 0.0
        self._discount: float | None = None
        self._progress: float | None = None  # of the truth at the tick the env waits in

    def action_spec(self, physics: LoopPhysics) -> specs.BoundedArray:
        return self._action_spec

    def observation_spec(self, physics: LoopPhysics) -> OrderedDict[str, specs.Array]:
        return self._observation_spec

    def initialize_episode(self, physics: LoopPhysics) -> None:
        self._dwell.reset()
        self._reward = 0.0
        self._discount = None
        self._progress = None  # the first tick is reached after this (`after_reset`)

    def before_step(self, action: np.ndarray, physics: LoopPhysics) -> None:
        spec = self._action_spec
        a = np.asarray(action, dtype=float)
        if a.shape != spec.shape or not np.isfinite(a).all():
            raise ValueError(
                f"an action is {spec.shape[0]} finite numbers ({spec.name}), got {a!r}"
            )
        a = np.clip(a, spec.minimum, spec.maximum)  # the rig saturates; it does not refuse
        physics.driver.steering = Steering(a[:2], float(a[2]), float(a[3]))
        if self._progress is None:
            self._progress = self.route.progress(physics.decision.truth.tip_position)

    def after_step(self, physics: LoopPhysics) -> None:
        o = self.options
        truth = physics.decision.truth
        progress = self.route.progress(truth.tip_position)
        assert self._progress is not None, "before_step sets it"
        excess = max(0.0, truth.wall_force - o.force_limit_N)
        reward = o.progress_reward * (progress - self._progress)
        self._progress = progress
        reward -= o.force_penalty_per_N_s * excess * physics.loop.control_period
        distance = float(np.linalg.norm(truth.tip_position - self.route.end))
        if physics.failure:  # nothing of a step the physics failed in is paid for
            reward = 0.0
            self._discount = 0.0
        elif self._dwell.update(truth.time, distance):
            reward += o.success_bonus
            self._discount = 0.0
        self._reward = reward

    def get_reward(self, physics: LoopPhysics) -> float:
        return self._reward

    def get_termination(self, physics: LoopPhysics) -> float | None:
        return self._discount

    def get_observation(self, physics: LoopPhysics) -> Observation:
        seen = physics.decision.seen
        tip = seen.tip_position
        stage = seen.readings.latest(STAGE)
        samples = physics.loop.samples
        command = samples[-1].command if samples else None
        field = np.zeros(3)
        if command is not None:
            beta = physics.driver.actuation.field_model.unit_field(seen.magnet_positions[:1])[0]
            field = beta @ command.currents
        to_target = self.route.end - tip
        obs: Observation = OrderedDict(
            tip_position=tip.copy(),
            tip_direction=seen.tip_rotation[:, 0].copy(),
            stage_position=np.array(
                [physics.driver.actuation.stage_set if stage is None else stage.position]
            ),
            wall_force=np.array([0.0 if stage is None else stage.force]),
            field=field,
            saturated=np.array([float(command is not None and command.saturated)]),
            field_angles=physics.driver.actuation.field_angles.copy(),
            progress=np.array([self.route.progress(tip)]),
            distance=np.array([np.linalg.norm(to_target)]),
            to_target=to_target,
        )
        if self.options.images:
            frame = seen.readings.latest(TIP_CAMERA)
            px = self.options.image_px
            obs["image"] = np.zeros((px, px, 3), np.uint8) if frame is None else frame.image
        return obs
