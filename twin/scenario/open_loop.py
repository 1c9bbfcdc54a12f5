"""Open-loop scenarios: a tip trajectory or a field/current schedule, with the quasi-static
model as the estimator whose predictions the plant is compared against (Table II)."""

from __future__ import annotations

import numpy as np

from twin.controller.programme import (
    CurrentSchedule,
    FieldProgramme,
    FieldSchedule,
    TrajectoryProgramme,
)
from twin.controller.stage import StageSchedule
from twin.estimator.model import ModelEstimator
from twin.loop import Controller, SimLoop
from twin.quasistatic import uniform_field
from twin.scenario.checks import (
    check_currents_within_limits,
    check_feasible,
    check_path_in_workspace,
)
from twin.scenario.parts import Parts
from twin.scenario.schema import Scenario, Schedule, Trajectory


def build_open_loop(parts: Parts, scenario: Scenario) -> SimLoop:
    model = parts.quasi_static(scenario)
    if isinstance(scenario.control, Trajectory):
        check_path_in_workspace(scenario.control, parts.coils, parts.mount(scenario)[1])
    controller = programme(parts, scenario)
    if isinstance(controller, FieldProgramme):  # currents beyond the limits are only scaled
        tip = model.solve(uniform_field(np.zeros(3))).magnet_positions[0]
        check_feasible(scenario, controller, tip)
    estimator = ModelEstimator(model, parts.field_map)
    steering: Controller = controller
    if scenario.stage is not None and scenario.stage.schedule:
        steering = StageSchedule(controller, scenario.stage.rows())
    return SimLoop(
        parts.plant,
        estimator,
        steering,
        scenario.rates.control_hz,
        parts.cameras,
        walls=parts.walls,
        stop_safety=parts.stop_safety,
    )


def programme(parts: Parts, scenario: Scenario) -> FieldProgramme | CurrentSchedule:
    c = scenario.control
    field_map, limits = parts.field_map, parts.limits
    if isinstance(c, Trajectory):
        return TrajectoryProgramme(
            c.path(),
            parts.mount(scenario)[1],
            parts.nominal.length,
            c.B_max_mT * 1e-3,
            c.settle_s,
            field_map,
            limits,
        )
    assert isinstance(c, Schedule)
    if c.kind == "currents":
        check_currents_within_limits(c, limits)
        return CurrentSchedule(c.rows(), field_map, limits)
    return FieldSchedule(c.rows(), field_map, limits)
