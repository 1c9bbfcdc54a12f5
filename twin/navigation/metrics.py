"""What a navigation run achieved, from its recorded truth: each target reached or not (the
tip within `reached_mm` of it, held `reached_hold_s`), how close it came, the tip's path and
its progress along each route, the walls' force and the stage's travel."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from twin.loop import Health, Sample
from twin.navigation.progress import reached_targets, target_positions
from twin.navigation.route import Route, route_to
from twin.scenario.schema import Navigation, Scenario

MM = 1e3
LUMEN_SLACK = 1e-3  # m beyond the lumen's clearance a tip still counts as inside


def scenario_routes(scenario: Scenario) -> list[Route]:
    """The route to each declared target, with the phantom placed as the scenario places it."""
    assert isinstance(scenario.control, Navigation)
    part = scenario.navigated().part()
    return [route_to(part, target) for target in scenario.control.targets]


def navigation_metrics(
    samples: Sequence[Sample], health: Health, scenario: Scenario, routes: Sequence[Route]
) -> dict[str, Any]:
    c = scenario.control
    assert isinstance(c, Navigation)
    times = np.array([s.truth.time for s in samples])
    tips = np.array([s.truth.tip_position for s in samples]).reshape(-1, 3)
    stage = np.array([s.truth.stage_position for s in samples])
    force = np.array([s.truth.wall_force for s in samples] or [0.0])
    states = reached_targets(
        times, tips, target_positions(routes), c.reached_mm / MM, c.reached_hold_s
    )
    targets: list[dict[str, Any]] = [
        {
            "name": t.name,
            "reached": t.reached,
            # to the ns: MuJoCo's time, summed step by step, reads 15.250000000000984
            "time_s": None if t.time is None else round(t.time, 9),
            "closest_mm": t.closest * MM if len(tips) else float("nan"),
        }
        for t in states
    ]
    progress = [progress_in_lumen(route, tips) for route in routes]
    return {
        "targets": targets,
        "success_rate": sum(t["reached"] for t in targets) / len(targets),
        "reached_mm": c.reached_mm,
        "reached_hold_s": c.reached_hold_s,
        "path_length_mm": float(np.linalg.norm(np.diff(tips, axis=0), axis=1).sum() * MM),
        # how far along each target's route (entry approach to target) the tip got inside
        # the lumen, 0..1
        "path_ratio": float(np.mean(progress)),
        "wall_force_N": {
            "max": float(force.max()),
            "mean": float(force.mean()),
            "above_limit_fraction": float((force > health.walls.force_limit).mean()),
        },
        "stage_travel_mm": float(np.abs(np.diff(stage)).sum() * MM),
        "collider": health.walls.representation,
    }


def progress_in_lumen(route: Route, tips: np.ndarray) -> float:
    """The furthest progress along `route` of the tips (n, 3) that were inside its lumen
    (within LUMEN_SLACK of its clearance): a tip beside or under the phantom projects onto
    the route all the same, and read as 43 % of the way in for a tube that never entered."""
    best = 0.0
    for tip in tips:
        s, off = route.project(tip)
        if off <= route.lumen_at(s) + LUMEN_SLACK:
            best = max(best, route.progress_at(s))
    return best


def missed_targets(metrics: dict[str, Any]) -> list[str]:
    """One line per declared target the run did not reach."""
    nav = metrics["navigation"]
    return [
        f"target {t['name']} missed: closest {t['closest_mm']:.2f} mm (reached = within "
        f"{nav['reached_mm']:g} mm for {nav['reached_hold_s']:g} s)"
        for t in nav["targets"]
        if not t["reached"]
    ]
