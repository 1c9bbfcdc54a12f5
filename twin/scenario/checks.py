"""Checks a scenario can only pass against the coils and the tube, run when it is built and
before anything runs: each failure names the scenario key to change."""

from __future__ import annotations

import itertools
import math

import numpy as np

from twin.controller.programme import FieldProgramme
from twin.errors import TwinError
from twin.field import CoilSystem, FieldSource, beyond_limits, currents_for_field
from twin.navigation.route import Route
from twin.scenario.schema import ClosedLoop, Scenario, Schedule, Trajectory

FEASIBILITY_SAMPLES = 64


def check_path_in_workspace(
    config: Trajectory | ClosedLoop, coils: CoilSystem, rotation: np.ndarray
) -> None:
    """The path's farthest points, set off across the base axis from the straight tube's tip
    (the workspace centre: `mount_position`), must lie in the coils' workspace, where the
    field map holds."""
    offsets = config.extremes()
    points = offsets @ rotation[:, 1:].T
    outside = ~coils.contains(points)
    if outside.any():
        far = 1e3 * offsets[np.argmax(outside)]
        keys = "control.amplitude_mm" + (
            " or control.centre_mm" if isinstance(config, ClosedLoop) else ""
        )
        raise TwinError(
            f"the tip path reaches ({far[0]:.1f}, {far[1]:.1f}) mm across the base axis, "
            f"outside the {coils.name} workspace — lower {keys}"
        )


def strongest_field(field_map: FieldSource, points: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """The largest |B| (T) the coils can make at each of the (n, 3) points: the field is
    linear in the currents, so its largest magnitude is at a corner of the box of limits."""
    beta = field_map.unit_field(np.atleast_2d(points))
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=3))) * limits
    return np.linalg.norm(np.einsum("nij,cj->nci", beta, corners), axis=2).max(axis=1)


def check_closed_loop_fields(
    config: ClosedLoop, field_map: FieldSource, tip: np.ndarray, limits: np.ndarray
) -> None:
    strongest = 1e3 * float(strongest_field(field_map, tip, limits)[0])
    for key in ("max_field_mT", "plan_field_mT"):
        value = getattr(config, key)
        if value > strongest:
            raise TwinError(
                f"control.{key} = {value:g} mT: the coils make at most {strongest:.1f} mT at "
                "the tip, in any direction — lower it"
            )


def check_route_fields(
    field_mT: float, field_map: FieldSource, routes: list[Route], limits: np.ndarray
) -> None:
    """The autopilot asks for `field_mT` wherever its routes take the tip: refused where the
    coils cannot make it in any direction (it would saturate there, steering nowhere)."""
    for route in routes:
        strongest = 1e3 * strongest_field(field_map, route.points, limits)
        k = int(np.argmin(strongest))
        if field_mT > strongest[k]:
            at = ", ".join(f"{1e3 * v:.1f}" for v in route.points[k])
            raise TwinError(
                f"control.field_mT = {field_mT:g} mT: on the way to target {route.target!r} the "
                f"coils make at most {strongest[k]:.1f} mT, at ({at}) mm — lower it"
            )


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


def check_currents_within_limits(config: Schedule, limits: np.ndarray) -> None:
    """A current schedule asks the amplifiers directly: a row beyond a coil's limit is a run
    that would not do what it says (the currents would be cut), so it is refused."""
    rows = config.rows()
    beyond = beyond_limits(rows[:, 1:], limits)
    if beyond is not None:
        row, pair = beyond
        raise TwinError(
            f"control.points row {row + 1}: {rows[row, 1 + pair]:g} A on pair {pair + 1} "
            f"exceeds its {limits[pair]:g} A limit — lower it"
        )


# Beyond this angle between the entry's axis and the tube's, pushing the stage slides the tube
# across the entry rather than into it.
MAX_ENTRY_ANGLE_DEG = 60.0


def check_way_in(route: Route, tip: np.ndarray, tube_axis: np.ndarray) -> None:
    """Refuse a navigation whose phantom the stage cannot push the tube into: its entry faces
    away from the tube's axis, or the tip at rest (`tip`, m) is already past the entry and
    outside the lumen, so that inserting slides it by the phantom. Either ran to the end of
    the run, every target missed, with nothing wrong in its health."""
    angle = math.degrees(math.acos(min(1.0, float(route.tangent_at(0.0) @ tube_axis))))
    where = f"the phantom's entry on the way to target '{route.target}'"
    if angle > MAX_ENTRY_ANGLE_DEG:
        raise TwinError(
            f"{where} faces {angle:.0f}° off the tube's axis: the stage cannot push the tube "
            "in — give the phantom its placement for this configuration, or turn it "
            "(phantom.orientation_deg)"
        )
    s, off = route.project(tip)
    past = s - route.arcs[1]  # the route's second point is the entry
    if past > 0 and off > route.lumen_at(s):
        raise TwinError(
            f"the tube's tip at rest is {1e3 * past:.1f} mm past {where}, "
            f"{1e3 * off:.1f} mm off its centreline, outside the lumen — move the phantom "
            "forward (phantom.position_mm) or retract the stage (stage.start_mm)"
        )
