"""Open-loop scenarios: a tip trajectory or a field/current schedule, with the quasi-static
model as the estimator whose predictions the plant is compared against (Table II)."""

from __future__ import annotations

import numpy as np

from twin.controller.programme import (
    CurrentSchedule,
    FieldProgramme,
    FieldSchedule,
    TrajectoryProgramme,
    line_path,
    square_path,
)
from twin.errors import TwinError
from twin.estimator.model import ModelEstimator
from twin.field import FieldSource, currents_for_field
from twin.loop import SimLoop
from twin.model.mjcf import mount_rotation
from twin.quasistatic import QuasiStaticModel, uniform_field
from twin.scenario.parts import Parts
from twin.scenario.schema import Scenario, Schedule, Trajectory

FEASIBILITY_SAMPLES = 64


def build_open_loop(parts: Parts, scenario: Scenario) -> SimLoop:
    model = QuasiStaticModel(parts.nominal, scenario.fidelity, scenario.configuration)
    controller = programme(scenario, parts.nominal.length, parts.field_map, parts.limits)
    if isinstance(controller, FieldProgramme):  # currents beyond the limits are only scaled
        tip = model.solve(uniform_field(np.zeros(3))).magnet_positions[0]
        check_feasible(scenario, controller, tip)
    estimator = ModelEstimator(model, parts.field_map)
    return SimLoop(parts.plant, estimator, controller, scenario.rates.control_hz)


def programme(
    scenario: Scenario, length: float, field_map: FieldSource, limits: np.ndarray
) -> FieldProgramme | CurrentSchedule:
    c = scenario.control
    if isinstance(c, Trajectory):
        amplitude, period = c.amplitude_mm * 1e-3, c.period_s
        path = (
            square_path(amplitude, period)
            if c.shape == "square"
            else line_path(amplitude, period, c.slope)
        )
        return TrajectoryProgramme(
            path,
            mount_rotation(scenario.configuration),
            length,
            c.B_max_mT * 1e-3,
            c.settle_s,
            field_map,
            limits,
        )
    rows = np.array(c.points, dtype=float)
    if c.kind == "currents":
        return CurrentSchedule(rows, field_map, limits)
    rows[:, 1:] *= 1e-3
    return FieldSchedule(rows, field_map, limits)


def check_feasible(scenario: Scenario, controller: FieldProgramme, tip: np.ndarray) -> None:
    """Refuse, before running, a programme whose field the coils cannot make at the tip."""
    c = scenario.control
    times = (
        np.array([row[0] for row in c.points])
        if isinstance(c, Schedule)
        else np.linspace(0, scenario.duration_s, FEASIBILITY_SAMPLES)
    )
    for t in times:
        wanted = controller.wanted_field(t)
        result = currents_for_field(controller.field_model, wanted, tip, controller.limits)
        if result.saturated:
            raise TwinError(
                f"the coils cannot make {1e3 * np.linalg.norm(wanted):.1f} mT at the tip at "
                f"t = {t:.2f} s (only {100 * result.scale:.0f} % of it within the current "
                "limits) — lower control.B_max_mT or the schedule's field"
            )
