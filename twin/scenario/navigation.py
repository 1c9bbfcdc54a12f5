"""Navigation scenarios (paper IV-C, Fig. 9): the tube on the stage steered through a
phantom to its targets — FBG and the stage's own sensing, model + FBG fused, and the
autopilot (or a recorded rehearsal replayed) choosing the field and the stage."""

from __future__ import annotations

from twin.loop import Controller, SimLoop
from twin.model.mjcf import STAGE_STROKE
from twin.navigation.autopilot import Autopilot
from twin.navigation.replay import Recording, ReplayDriver
from twin.navigation.route import Route, route_to
from twin.scenario.checks import check_route_fields, check_way_in
from twin.scenario.fused import (
    control_period_of,
    fibre_sensor,
    fused_estimator,
    fused_loop,
    reconstruction_of,
)
from twin.scenario.parts import Parts
from twin.scenario.schema import Navigation, Scenario
from twin.sensors.stage import StageSensor, StageSensorConfig

STROKE_MARGIN = 1e-3  # m the autopilot keeps from the stage's end stops


def routes_of(parts: Parts, scenario: Scenario) -> list[Route]:
    """The route to each declared target, in order."""
    assert isinstance(scenario.control, Navigation)
    section = scenario.navigated()
    part = parts.phantoms[scenario.phantom.index(section)]
    return [route_to(part, target) for target in scenario.control.targets]


def stage_range() -> tuple[float, float]:
    """m: the range a navigation controller keeps the stage's set point in."""
    half = STAGE_STROKE / 2 - STROKE_MARGIN
    return (-half, half)


def autopilot_of(parts: Parts, scenario: Scenario) -> Autopilot:
    """The scenario's autopilot, as its headless run steers with it."""
    c = scenario.control
    assert isinstance(c, Navigation) and scenario.stage is not None
    return Autopilot(
        routes_of(parts, scenario),
        c.autopilot(scenario.contact.force_limit_N, stage_range()),
        control_period_of(parts, scenario),
        parts.mount(scenario)[1],
        parts.field_map,
        parts.limits,
        scenario.stage.start_mm * 1e-3,
    )


def build_navigation(
    parts: Parts,
    scenario: Scenario,
    recording: Recording | None = None,
    controller: Controller | None = None,
    keep_samples: int | None = None,
) -> SimLoop:
    """The loop of a navigation scenario, steered by the autopilot, by `recording`, or by
    `controller` (the dm_env task's driver); `keep_samples` as `SimLoop`'s."""
    assert isinstance(scenario.control, Navigation) and scenario.stage is not None
    s = scenario.sensors
    routes = routes_of(parts, scenario)  # an unknown target is refused here, whoever steers
    check_way_in(routes[0], parts.plant.state().tip_position, parts.mount(scenario)[1][:, 0])
    if controller is None and recording is None:  # the autopilot's field, along its routes
        check_route_fields(scenario.control.field_mT, parts.field_map, routes, parts.limits)
    stage = StageSensor(StageSensorConfig(rate_hz=s.fbg_rate_hz, seed=scenario.mismatch.seed + 2))
    estimator = fused_estimator(parts, scenario, reconstruction_of(parts, scenario))
    if controller is None:
        period = control_period_of(parts, scenario)
        controller = (
            ReplayDriver(recording, period, parts.limits)
            if recording
            else autopilot_of(parts, scenario)
        )
    fbg = fibre_sensor(parts, scenario)
    return fused_loop(
        parts, scenario, estimator, controller, fbg, (stage, *parts.cameras), keep_samples
    )
