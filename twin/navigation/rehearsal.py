"""A rehearsal: a person steers the field direction (θ_y, θ_z), its magnitude and the stage,
and hands over to the autopilot and takes back — one `Controller` in the one loop.

Handing over and taking back do not jump: the autopilot takes on the person's field angles,
magnitude and stage set point as its own state; taking back, the person's steering starts
from the autopilot's last. The steering is in SI; the viewer speaks degrees, mT and mm.

Other threads (the viewer's GUI) change the steering while the loop runs: every change and
every tick's read of it hold one lock, so a nudge is never lost to the stage's motion. The
switches themselves run between ticks (the viewer queues them to the sim thread)."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from twin.loop import Command, Estimate
from twin.navigation.autopilot import Autopilot
from twin.navigation.steering import LEAD_LIMIT
from twin.navigation.steering import Steering as Rates

Mode = Literal["manual", "autopilot"]


@dataclass(frozen=True)
class Steering:
    """What the person sets (or what the autopilot has now, for showing)."""

    angles: tuple[float, float]  # (θ_y, θ_z) of the field in the base frame, rad
    field: float  # T, the magnitude (ramped up over the first second, as every field)
    stage: float  # m, the stage's set point
    stage_speed: float = 0.0  # m/s: the set point moves on at this speed (0: it holds)


class Rehearsal:
    """Manual steering or the autopilot (`mode`), switching without a jump."""

    def __init__(self, autopilot: Autopilot, max_field: float) -> None:
        self.autopilot = autopilot
        self.max_field = max_field  # T, the most the magnitude may be set to
        self._settings = autopilot.settings  # a hand-over gives it the person's magnitude
        self._lock = threading.Lock()
        self.reset()

    def reset(self) -> None:
        """The start of a run: steered by hand, the field along the base axis at the
        autopilot's magnitude, the stage where it starts."""
        a = self.autopilot
        a.settings = self._settings
        a.reset()
        with self._lock:
            self._mode: Mode = "manual"
            self._steering = Steering((0.0, 0.0), a.settings.field, a.actuation.stage_start)

    @property
    def mode(self) -> Mode:
        return self._mode

    @property
    def steering(self) -> Steering:
        """The person's steering in manual mode; the autopilot's own in autopilot mode."""
        with self._lock:
            if self._mode == "manual":
                return self._steering
        a = self.autopilot
        angles = (float(a.field_angles[0]), float(a.field_angles[1]))
        return Steering(angles, a.settings.field, a.stage_set)

    @property
    def target(self) -> int:
        """The index of the target steered for (past the last: all done)."""
        return self.autopilot.current

    def steer(self, **changes: float | tuple[float, float]) -> None:
        """Set some of the steering's fields (SI), kept within the rig's bounds; a value that
        is not a number (a browser's box sends what is typed) is not taken."""
        taken = {k: v for k, v in changes.items() if np.isfinite(v).all()}
        with self._lock:
            self._steering = self._bounded(replace(self._steering, **taken))  # type: ignore[arg-type]

    def nudge(
        self,
        angles: tuple[float, float] = (0.0, 0.0),
        field: float = 0.0,
        stage: float = 0.0,
        stage_speed: float = 0.0,
    ) -> None:
        """Add to the steering (a key press): one read and write under the lock."""
        with self._lock:
            s = self._steering
            self._steering = self._bounded(
                Steering(
                    (s.angles[0] + angles[0], s.angles[1] + angles[1]),
                    s.field + field,
                    s.stage + stage,
                    s.stage_speed + stage_speed,
                )
            )

    def hand_over(self) -> None:
        """To the autopilot: it goes on from the person's angles, magnitude and stage."""
        if self._mode == "autopilot":
            return
        a = self.autopilot
        with self._lock:
            s = self._steering
            a.actuation.field_angles = np.array(s.angles, dtype=float)
            a.actuation.stage_set = s.stage
            a.settings = replace(a.settings, field=s.field)
            a.dwell.reset()
            a.backing_until = -math.inf
            self._mode = "autopilot"

    def take_back(self) -> None:
        """To the person: the steering starts from the autopilot's last, the stage held."""
        if self._mode == "manual":
            return
        a = self.autopilot
        with self._lock:
            angles = (float(a.field_angles[0]), float(a.field_angles[1]))
            self._steering = self._bounded(Steering(angles, a.settings.field, a.stage_set))
            self._mode = "manual"

    def aim_at(self, index: int) -> None:
        """Steer for target `index` from here (the autopilot's route to it)."""
        a = self.autopilot
        a.current = min(max(index, 0), len(a.routes) - 1)
        a.dwell.reset()

    def update(self, time: float, estimate: Estimate) -> Command:
        if self._mode == "autopilot":
            return self.autopilot.update(time, estimate)
        a = self.autopilot
        with self._lock:
            s = self._steering
            if s.stage_speed:
                s = self._steering = self._bounded(replace(s, stage=s.stage + s.stage_speed * a.dt))
        # the person's field and stage made as the autopilot's are (the same tilt clip and
        # inverse map), and left as the autopilot's state for a hand-over
        act = a.actuation
        act.field_angles = np.array(s.angles, dtype=float)
        act.stage_set = s.stage
        return act.command(time, Rates(np.zeros(2), s.field, 0.0), estimate)

    def _bounded(self, s: Steering) -> Steering:
        low, high = self.autopilot.settings.stroke
        stage = min(max(s.stage, low), high)
        return Steering(
            (_clip(s.angles[0], LEAD_LIMIT), _clip(s.angles[1], LEAD_LIMIT)),
            min(max(s.field, 0.0), self.max_field),
            stage,
            s.stage_speed if low < stage < high or s.stage_speed * stage < 0 else 0.0,
        )


def _clip(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)
