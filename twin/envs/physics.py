"""dm_control's `Physics` over the twin's one `SimLoop`: stepping it runs the same loop as
every headless run — the magnet wrench applied on every physics step, the fibre, the stage's
sensing and the camera at their own rates, the fused estimator at the control rate.

One env step is one control period. The loop stops inside each control tick, after its
estimate and before its controller (`SimLoop.run_to_decision`): the agent sees the estimate
a controller would see at that tick, and its action is what the controller (`ActionDriver`)
answers there — no lag between what the agent saw and when its action takes effect.
"""

from __future__ import annotations

from dm_control.rl import control

from twin.loop import Command, Decision, Estimate, SimLoop
from twin.navigation.steering import Actuation, Steering
from twin.plant.plant import warnings_counted_not_printed
from twin.scenario.parts import Parts
from twin.scenario.schema import Scenario


class ActionDriver:
    """A `Controller` steered from outside the loop: every tick it actuates the `Steering`
    the task last set (rates integrate at each tick, so an action held for several control
    periods keeps turning the field and moving the stage)."""

    def __init__(self, actuation: Actuation, hold: Steering) -> None:
        self.actuation = actuation
        self.hold = hold  # what it does before the first action: nothing
        self.steering = hold

    def reset(self) -> None:
        self.actuation.reset()
        self.steering = self.hold

    def update(self, time: float, estimate: Estimate) -> Command:
        return self.actuation.command(time, self.steering, estimate)


class LoopPhysics(control.Physics):
    """`step(n)` advances the loop by n physics steps (whole control periods), stopping at
    the next control tick's decision; `decision` is that tick: the truth (for the reward)
    and the estimate with its readings (for the observations). `failure` says why the
    episode cannot go on: the loop stopped (the plant non-finite, MuJoCo reset its state,
    the estimator diverged), MuJoCo warned, or flexures went past their stops."""

    def __init__(
        self, loop: SimLoop, driver: ActionDriver, parts: Parts, scenario: Scenario
    ) -> None:
        self.loop = loop
        self.driver = driver
        self.parts = parts  # what the scene was built from (an autopilot policy needs it)
        self.scenario = scenario
        self._period_steps = round(loop.control_period / loop.plant.timestep)
        self._decision: Decision | None = None
        self.failure = ""  # why the episode cannot go on; empty while it can

    @property
    def decision(self) -> Decision:
        """The control tick the loop waits in (after a failure: the last one it reached)."""
        if self._decision is None:
            raise RuntimeError("the physics has not been reset: no control tick yet")
        return self._decision

    def step(self, n_sub_steps: int = 1) -> None:
        if n_sub_steps % self._period_steps:
            raise ValueError(
                f"{n_sub_steps} physics steps are not whole control periods of "
                f"{self._period_steps} steps"
            )
        for _ in range(n_sub_steps // self._period_steps):
            if self.failure:
                return
            self._advance()

    def time(self) -> float:
        return self.loop.time

    def timestep(self) -> float:
        return self.loop.plant.timestep

    def reset(self) -> None:
        with warnings_counted_not_printed():  # the plant's settle steps MuJoCo, too
            self.loop.reset()
        self._decision = None
        self.failure = ""

    def after_reset(self) -> None:
        self._advance()  # to the first control tick, at t = 0
        if self._decision is None:
            raise control.PhysicsError(f"the run failed before its first tick: {self.failure}")

    def check_divergence(self) -> None:
        if self.failure:
            raise control.PhysicsError(self.failure)

    def _advance(self) -> None:
        with warnings_counted_not_printed():
            decision = self.loop.run_to_decision()
        health = self.loop.health
        if decision is None:
            self.failure = health.stopped or "the loop stopped"
            return
        self._decision = decision
        # a warning means MuJoCo patched the state up (e.g. bad contact counts): not physics
        if health.mujoco_warnings:
            self.failure = "; ".join(
                f"MuJoCo warned {n}× '{w}'" for w, n in health.mujoco_warnings.items()
            )
        elif health.past_stop_ticks:  # the flexure model does not hold there (`plant.PAST_STOP`)
            self.failure = f"flexures went past their stops before t = {self.loop.time:.3f} s"
