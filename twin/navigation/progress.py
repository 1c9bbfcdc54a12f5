"""Which targets the tip has reached: within `reach` of a target, held for `hold` (the
scenario's `control.reached_mm` and `reached_hold_s`; tighter than CathSim's 4 mm and stEVE's
5 mm). One test for the viewer's live target colours and the headless metrics alike: the
viewer feeds a `ReachTracker` tick by tick, a finished run's record goes through
`reached_targets` at once — the same tracker.

It is measured on the tip's truth (the plant's), as the metrics are: the autopilot has its
own test on its estimate (`AutopilotSettings.reach`, `hold`) to decide when to go on."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from twin.loop import Sample
from twin.navigation.route import Route
from twin.navigation.steering import Dwell


@dataclass(frozen=True)
class TargetState:
    name: str
    position: np.ndarray  # (3,) m, world
    reached: bool
    time: float | None  # s: when the tip had stayed within reach for the hold (None: not yet)
    closest: float  # m: the tip's closest approach so far (inf before the first tick)


class ReachTracker:
    """Every target's state, updated one tick at a time; targets in their declared order."""

    def __init__(self, targets: Mapping[str, np.ndarray], reach: float, hold: float) -> None:
        self.names = tuple(targets)
        self.positions = np.array([targets[n] for n in self.names], dtype=float).reshape(-1, 3)
        self.reach = reach
        self.hold = hold
        self.reset()

    def reset(self) -> None:
        n = len(self.names)
        self._closest = np.full(n, math.inf)
        self._dwells = [Dwell(self.reach, self.hold) for _ in range(n)]
        self._reached_at: list[float | None] = [None] * n

    def update(self, time: float, tip: np.ndarray) -> None:
        distance = np.linalg.norm(self.positions - tip, axis=1)
        self._closest = np.minimum(self._closest, distance)
        for k, (d, dwell) in enumerate(zip(distance, self._dwells, strict=True)):
            if dwell.update(time, float(d)) and self._reached_at[k] is None:
                self._reached_at[k] = time

    def __call__(self, sample: Sample) -> None:
        """As a loop's `on_sample` observer: the tick's true tip."""
        self.update(sample.truth.time, sample.truth.tip_position)

    @property
    def states(self) -> tuple[TargetState, ...]:
        return tuple(
            TargetState(name, self.positions[k], at is not None, at, float(self._closest[k]))
            for k, (name, at) in enumerate(zip(self.names, self._reached_at, strict=True))
        )


def reached_targets(
    times: Iterable[float],
    tips: Iterable[np.ndarray],
    targets: Mapping[str, np.ndarray],
    reach: float,
    hold: float,
) -> tuple[TargetState, ...]:
    """Each target's state after a whole record: tip positions (m, world) at `times` (s)."""
    tracker = ReachTracker(targets, reach, hold)
    for time, tip in zip(times, tips, strict=True):
        tracker.update(time, np.asarray(tip, dtype=float))
    return tracker.states


def target_positions(routes: Iterable[Route]) -> dict[str, np.ndarray]:
    """The targets' world positions, in order, from their routes (each ends on its target)."""
    return {route.target: route.end for route in routes}
