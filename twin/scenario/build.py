"""From a validated scenario to a ready `SimLoop`."""

from __future__ import annotations

from twin.loop import SimLoop, period_steps
from twin.navigation.replay import Recording
from twin.scenario.closed_loop import build_closed_loop
from twin.scenario.navigation import build_navigation
from twin.scenario.open_loop import build_open_loop
from twin.scenario.parts import build_parts
from twin.scenario.schema import ClosedLoop, Navigation, Scenario


def build_loop(scenario: Scenario, recording: Recording | None = None) -> SimLoop:
    """`recording`: a navigation rehearsal to replay in place of the autopilot."""
    parts = build_parts(scenario)
    period_steps(scenario.rates.control_hz, parts.plant.timestep, "rates.control_hz")
    if isinstance(scenario.control, ClosedLoop):
        return build_closed_loop(parts, scenario)
    if isinstance(scenario.control, Navigation):
        return build_navigation(parts, scenario, recording)
    return build_open_loop(parts, scenario)
