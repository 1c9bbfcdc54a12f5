"""`load`: from a phantom, a target and options to a ready dm_env environment."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
from dm_control.rl import control
from dm_env import TimeStep

from twin.envs.options import OPTION_OF_KEY, WHERE, Options, navigation_scenario, parse_options
from twin.envs.physics import ActionDriver, LoopPhysics
from twin.envs.task import NavigationTask
from twin.errors import TwinError
from twin.loop import SimLoop
from twin.model.mjcf import mount_rotation
from twin.navigation.steering import Actuation, Steering
from twin.scenario.fused import control_period_of
from twin.scenario.navigation import build_navigation, routes_of, stage_range
from twin.scenario.parts import Parts, build_parts
from twin.scenario.schema import Scenario

HOLD = Steering(np.zeros(2), 0.0, 0.0)  # before the first action: no field, the stage still


class NavigationEnv(control.Environment):
    """dm_control's environment with typed access to the twin's physics and task, and a
    `close` that frees the tip camera's GL context."""

    def __init__(self, physics: LoopPhysics, task: NavigationTask, options: Options) -> None:
        period = physics.loop.control_period
        # dm_control ends an episode once its step count reaches time_limit / period, which
        # rounding can put a hair above the whole number (0.14 s at 50 Hz: 7.000000000000001,
        # run 8 steps): half a period less ends it on the whole number of periods exactly.
        super().__init__(
            physics,
            task,
            time_limit=(options.episode_periods - 0.5) * period,
            control_timestep=period,
        )
        self.options = options
        self._closed = False

    def reset(self) -> TimeStep:
        self._check_open()
        return super().reset()

    def step(self, action: Any) -> TimeStep:
        self._check_open()
        timestep = super().step(action)
        # At the time limit dm_control gives discount 1 without asking the task: an episode
        # that failed or succeeded on its last step ends with discount 0 all the same.
        if timestep.last() and (ended := self._task.get_termination(self._physics)) is not None:
            return timestep._replace(discount=ended)
        return timestep

    def _check_open(self) -> None:
        if self._closed:  # the tip camera's GL context is gone: it failed deep in the renderer
            raise RuntimeError("this environment is closed — load() a new one")

    @property
    def physics(self) -> LoopPhysics:
        return self._physics

    @property
    def task(self) -> NavigationTask:
        return self._task

    def close(self) -> None:
        self._closed = True
        for camera in self.physics.parts.cameras:
            close = getattr(camera, "close", None)
            if close is not None:
                close()


def load(phantom: str, target: str, **options: Any) -> NavigationEnv:
    """The task of steering to `target` of `phantom` (a shipped phantom's name or a phantom
    folder); bad input (an unknown phantom, target or option) raises `TwinError`, one line."""
    o = parse_options(options)
    try:
        scenario = navigation_scenario(phantom, target, o)
        parts = build_parts(scenario)
        (route,) = routes_of(parts, scenario)
    except TwinError as error:
        raise TwinError(_as_options(str(error))) from None
    driver = ActionDriver(_actuation(parts, scenario, o), HOLD)
    # one sample kept: the env observes the loop's decisions, not its record
    loop: SimLoop = build_navigation(parts, scenario, controller=driver, keep_samples=1)
    return NavigationEnv(LoopPhysics(loop, driver, parts, scenario), NavigationTask(route, o), o)


def _as_options(message: str) -> str:
    for key, option in OPTION_OF_KEY.items():
        message = re.sub(rf"(?<![\w.]){re.escape(key)}(?![\w.])", option, message)
    return message if message.startswith(WHERE) else f"{WHERE}: {message}"


def _actuation(parts: Parts, scenario: Scenario, o: Options) -> Actuation:
    dt = control_period_of(parts, scenario)
    assert scenario.stage is not None
    return Actuation(
        dt,
        mount_rotation(scenario.configuration),
        parts.field_map,
        parts.limits,
        o.max_tilt,
        stage_range(),
        scenario.stage.start_mm * 1e-3,
    )
