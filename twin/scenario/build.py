"""From a validated scenario to a ready `SimLoop`: plant (with any mismatch), model estimator
and open-loop programme."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from twin.controller.programme import (
    CurrentSchedule,
    FieldSchedule,
    TrajectoryProgramme,
    line_path,
    square_path,
)
from twin.design import Design, load_design
from twin.errors import TwinError
from twin.estimator.model import ModelEstimator
from twin.field import (
    BiotSavartField,
    FieldSource,
    currents_for_field,
    load_calibration,
    load_coils,
)
from twin.loop import Controller, SimLoop
from twin.model.chain import build_chain
from twin.model.mjcf import ModelOptions, mount_rotation
from twin.plant import Plant
from twin.quasistatic import QuasiStaticModel
from twin.scenario.schema import Mismatch, Scenario, Schedule, Trajectory

FEASIBILITY_SAMPLES = 64


def build_loop(scenario: Scenario) -> SimLoop:
    design = load_design(scenario.manipulator)
    coils = load_coils()
    field_map = load_calibration()
    nominal = build_chain(design, magnet_count=scenario.magnets)
    m = scenario.mismatch
    plant = Plant(
        build_chain(mismatched(design, m), magnet_count=scenario.magnets),
        design.name,
        ModelOptions(
            scenario.fidelity, scenario.configuration, base_tilt=math.radians(m.base_tilt_deg)
        ),
        field_map if m.plant_field == "fitted" else BiotSavartField(coils),
        moment_scale=m.moment_scale,
    )
    model = QuasiStaticModel(nominal, scenario.fidelity, scenario.configuration)
    controller = programme(scenario, nominal.length, field_map, coils.current_limits)
    check_feasible(scenario, controller, model.solve(lambda p: _no_field(p)).magnet_positions[0])
    return SimLoop(plant, ModelEstimator(model, field_map), controller, scenario.rates.control_hz)


def mismatched(design: Design, m: Mismatch) -> Design:
    """The plant's design: stiffness through E (Eq. 6 is linear in it), mass through density."""
    return replace(
        design,
        E=design.E * m.stiffness_scale,
        density=design.density * m.mass_scale,
        magnets=replace(design.magnets, mass=design.magnets.mass * m.mass_scale),
    )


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


def _no_field(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros((len(points), 3)), np.zeros((len(points), 3, 3))
