"""Open-loop scenarios: a tip trajectory or a field/current schedule, with the quasi-static
model as the estimator whose predictions the plant is compared against (Table II)."""

from __future__ import annotations

import numpy as np

from twin.controller.programme import (
    CurrentSchedule,
    FieldSchedule,
    TrajectoryProgramme,
    line_path,
    square_path,
)
from twin.errors import TwinError
from twin.estimator.model import ModelEstimator
from twin.field import FieldSource, currents_for_field
from twin.loop import Controller, SimLoop
from twin.model.mjcf import mount_rotation
from twin.quasistatic import QuasiStaticModel
from twin.scenario.parts import Parts
from twin.scenario.schema import Scenario, Schedule, Trajectory

FEASIBILITY_SAMPLES = 64


def build_open_loop(parts: Parts, scenario: Scenario) -> SimLoop:
    model = QuasiStaticModel(parts.nominal, scenario.fidelity, scenario.configuration)
    controller = programme(scenario, parts.nominal.length, parts.field_map, parts.limits)
    check_feasible(scenario, controller, model.solve(no_field).magnet_positions[0])
    estimator = ModelEstimator(model, parts.field_map)
    return SimLoop(parts.plant, estimator, controller, scenario.rates.control_hz)


def programme(
    scenario: Scenario, length: float, field_map: FieldSource, limits: np.ndarray
) -> Controller:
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


def check_feasible(scenario: Scenario, controller: Controller, tip: np.ndarray) -> None:
    """Refuse, before running, a programme whose field the coils cannot make at the tip."""
    c = scenario.control
    if isinstance(c, Schedule) and c.kind == "currents":
        return  # currents beyond the limits are scaled and reported as saturation
    times = (
        np.linspace(0, scenario.duration_s, FEASIBILITY_SAMPLES)
        if isinstance(c, Trajectory)
        else np.array([row[0] for row in c.points])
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


def no_field(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros((len(points), 3)), np.zeros((len(points), 3, 3))
