"""`twin bench loop`: the closed loop's real-time factor at 6.5 Hz and 100 Hz control, where
its time goes, and how close it runs to the bare physics.

Each scenario is built once (the fibre calibrated as in a run), warmed up, and run from
reset: `ROUNDS` times as `twin run` runs it, for `real_time_factor`; then with every stage's
method wrapped in a timing proxy, for the breakdown. The proxies live here only, so the loop
itself carries no instrumentation; they cost a few hundred ns per call, which lands in
`record_us`. Rows for both kinds of vision (`VISION`).

    plant_mujoco_us_per_step  mj_step1/2 and the wrench, per physics step
    plant_field_us_per_step   the plant's field and gradient at the magnets, per physics step
    sensors_us_per_tick       every sensor's measure, per control tick
    fusion_us, control_us     estimator and controller update, per control tick
    record_us                 the rest, per control tick: the loop's state copies, samples,
                              health counts
    mj_step_real_time_factor  bare mj_step on the same model and state (the fastest of the
                              rounds, each timed after a run): the ceiling
    share_of_ceiling          real_time_factor / mj_step_real_time_factor

`fusion_update_us` and `control_update_us` repeat one update on the last tick's inputs
(best of five), as a steadier figure than the in-loop means.
"""

from __future__ import annotations

import functools
import itertools
import time
from collections.abc import Callable
from typing import Any

import mujoco

from twin.bench.timing import emit, us_per_call
from twin.loop import SimLoop
from twin.paths import SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.schema import load_scenario

SIMULATED = 10.0  # s of each closed-loop scenario
# s run first and reset: the process's one-time costs (the compiled kernels loaded from their
# cache, ~0.3 s; the renderer made) are no part of the loop's speed
WARM_UP = 1.0
CEILING_STEPS = 2000  # bare mj_steps timed for the ceiling
# The loop and its ceiling are timed this many times, alternating, and each one's fastest
# run kept: timed once each, the 100 Hz row's share of the ceiling read 0.62 one day and
# 0.42 the next, on the same code.
ROUNDS = 3
# The scenarios' rendered stereo pair (two software-GL renders per vision frame, ~30 ms on
# this machine's llvmpipe), and the stand-in that reads the true centreline plus noise:
# without a GPU the first bounds the loop, the second shows what the rest of it costs.
VISION = ("rendered", "ideal")


class _Clock:
    def __init__(self) -> None:
        self.seconds = 0.0

    def wrap(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        return timed


class _TimedField:
    """The plant's field source behind a clock (the plant may share it with the model)."""

    def __init__(self, field: Any, clock: _Clock) -> None:
        self.field = field
        self.field_and_gradient = clock.wrap(field.field_and_gradient)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.field, name)


def breakdown(loop: SimLoop, duration: float) -> dict[str, float]:
    """Run `loop` from reset for `duration` s with its stages timed; per-step/tick means."""
    clocks = {k: _Clock() for k in ("step", "field", "sensors", "fusion", "control")}
    plant, field = loop.plant, loop.plant.field
    stages = [
        (plant, "step", clocks["step"]),
        (loop.estimator, "update", clocks["fusion"]),
        (loop.controller, "update", clocks["control"]),
        *((s, "measure", clocks["sensors"]) for s in loop.sensors),
    ]
    for obj, name, clock in stages:
        setattr(obj, name, clock.wrap(getattr(obj, name)))
    plant.field = _TimedField(field, clocks["field"])
    try:
        loop.reset()  # settles the plant: steps that are no part of the run
        for clock in clocks.values():
            clock.seconds = 0.0
        start = time.perf_counter()
        loop.run(duration)
        wall = time.perf_counter() - start
    finally:
        for obj, name, _ in stages:
            delattr(obj, name)  # the class's method shows through again
        plant.field = field
    steps, ticks = round(loop.time / plant.timestep), max(loop.health.ticks, 1)
    seconds = {k: c.seconds for k, c in clocks.items()}
    rest = wall - sum(v for k, v in seconds.items() if k != "field")
    return {
        "plant_mujoco_us_per_step": (seconds["step"] - seconds["field"]) / steps * 1e6,
        "plant_field_us_per_step": seconds["field"] / steps * 1e6,
        "sensors_us_per_tick": seconds["sensors"] / ticks * 1e6,
        "fusion_us": seconds["fusion"] / ticks * 1e6,
        "control_us": seconds["control"] / ticks * 1e6,
        "record_us": rest / ticks * 1e6,
    }


def ceiling(loop: SimLoop) -> float:
    """Real-time factor of bare mj_step on the plant's model, from its current state."""
    model = loop.plant.model
    data = mujoco.MjData(model)
    mujoco.mj_copyData(data, model, loop.plant.data)
    mujoco.mj_step(model, data, 10)
    start = time.perf_counter()
    mujoco.mj_step(model, data, CEILING_STEPS)
    return model.opt.timestep * CEILING_STEPS / (time.perf_counter() - start)


def run(as_json: bool) -> None:
    rows = []
    for name, vision in itertools.product(("closed_line_rig_6Hz", "closed_line_rig_100Hz"), VISION):
        scenario = load_scenario(SCENARIOS / f"{name}.toml")
        sensors = scenario.sensors.model_copy(update={"vision": vision})
        scenario = scenario.model_copy(update={"sensors": sensors})
        loop = build_loop(scenario)
        loop.run(WARM_UP)
        rtf = bare = 0.0
        for _ in range(ROUNDS):  # alternating, best of: noise on a shared machine only slows
            loop.reset()
            start = time.perf_counter()
            loop.run(SIMULATED)
            rtf = max(rtf, SIMULATED / (time.perf_counter() - start))
            bare = max(bare, ceiling(loop))
        last = loop.samples[-1]
        state, measurements = loop.plant.state(), last.readings
        fusion_us = us_per_call(
            functools.partial(loop.estimator.update, state.time, measurements, state.currents)
        )
        control_us = us_per_call(
            functools.partial(loop.controller.update, state.time, last.estimate)
        )
        stages = breakdown(loop, SIMULATED)
        rows.append(
            {
                "scenario": name,
                "vision": vision,
                "control_hz": scenario.rates.control_hz,
                "fidelity": scenario.fidelity,
                "real_time_factor": rtf,
                "mj_step_real_time_factor": bare,
                "share_of_ceiling": rtf / bare,
                **stages,
                "fusion_update_us": fusion_us,
                "control_update_us": control_us,
            }
        )
    emit("closed loop (spherical long tube, rig-like)", rows, as_json)
