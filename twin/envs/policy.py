"""The scenario's autopilot as the env's policy: it decides on the same estimate the env's
observations are made from (the loop's, at the control tick the env waits in) and hands its
decision back as an action — so the autopilot drives the task through `env.step` exactly as
it drives a headless run (tests/test_envs.py holds the tip paths together)."""

from __future__ import annotations

import dm_env
import numpy as np

from twin.envs.physics import LoopPhysics
from twin.scenario.navigation import autopilot_of


class AutopilotPolicy:
    """`policy(timestep) -> action` for an env from `twin.envs.load`."""

    def __init__(self, physics: LoopPhysics) -> None:
        self.physics = physics
        self.autopilot = autopilot_of(physics.parts, physics.scenario)

    def __call__(self, timestep: dm_env.TimeStep) -> np.ndarray:
        if timestep.first():
            self.autopilot.reset()
        physics = self.physics
        time, seen = physics.decision.truth.time, physics.decision.seen
        steering = self.autopilot.decide(time, seen)
        # The autopilot's own actuation runs too: the stage's set point it would ask for is
        # bounded by its own anti-windup window, and the action carries the resulting move.
        before = self.autopilot.actuation.stage_set
        self.autopilot.actuation.command(time, steering, seen)
        velocity = (self.autopilot.actuation.stage_set - before) / self.autopilot.dt
        return np.array([*steering.field_rate, steering.field, velocity])
