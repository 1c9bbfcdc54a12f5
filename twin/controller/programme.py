"""Open-loop programmes: a tip trajectory or an explicit field/current schedule.

A trajectory is a path of wanted lateral tip offsets d in the plane across the base axis a.
Each offset becomes a tip direction through a constant-curvature arc of the tube's length L
(|d| = L(1 - cos φ)/φ, direction cos φ·a + sin φ·d/|d|), and the field points along it
with magnitude B_max: the magnet aligns with the field until the flexures' stops hold it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

from twin.field import FieldSource, currents_for_field
from twin.loop import Command, Estimate

Path = Callable[[float], np.ndarray]  # time -> lateral offset (2,) in the base frame's (y, z)

RAMP = 1.0  # s: fields are brought up gradually, as a rig would, not stepped onto the tube


def ramp(t: float) -> float:
    """0 → 1 over the first RAMP seconds. A field stepped onto the tube slams its flexures
    into their stops faster than a timestep can catch (a transient past-stop in the health)."""
    return min(max(t / RAMP, 0.0), 1.0)


def square_path(amplitude: float, period: float) -> Path:
    corners = amplitude * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 1]], dtype=float)

    def path(t: float) -> np.ndarray:
        phase = (t / period) % 1.0 * 4
        k = int(phase)
        return corners[k] + (phase - k) * (corners[k + 1] - corners[k])

    return path


def line_path(amplitude: float, period: float, angle: float) -> Path:
    """Back and forth through the centre along the direction `angle` (rad, from y towards z),
    ±amplitude along the line."""
    direction = np.array([math.cos(angle), math.sin(angle)])

    def path(t: float) -> np.ndarray:
        phase = (t / period) % 1.0
        return amplitude * (1 - 4 * abs(phase - 0.5)) * direction  # triangle wave, +a at t=0

    return path


def arc_angle(offset: float, length: float) -> float:
    """Bending angle φ of a constant-curvature arc whose tip is `offset` off its base axis."""
    if offset <= 0:
        return 0.0
    reach = length * 2 / math.pi  # the offset at φ = 90°; the tube cannot get near it
    if offset >= reach:
        return math.pi / 2
    return brentq(lambda phi: length * (1 - math.cos(phi)) / phi - offset, 1e-12, math.pi / 2)


class FieldProgramme:
    """An open-loop programme of wanted fields at the tip, made through the inverse map at
    the estimated magnet position; subclasses say which field is wanted when."""

    def __init__(self, field_model: FieldSource, limits: np.ndarray) -> None:
        self.field_model = field_model
        self.limits = limits

    def reset(self) -> None:
        pass

    def wanted_field(self, t: float) -> np.ndarray:
        raise NotImplementedError

    def update(self, time: float, estimate: Estimate) -> Command:
        wanted = self.wanted_field(time)
        result = currents_for_field(
            self.field_model, wanted, estimate.magnet_positions[0], self.limits
        )
        return Command(result.currents, wanted, result.saturated)


class TrajectoryProgramme(FieldProgramme):
    def __init__(
        self,
        path: Path,
        base_rotation: np.ndarray,
        length: float,
        B_max: float,
        settle: float,
        field_model: FieldSource,
        limits: np.ndarray,
    ) -> None:
        super().__init__(field_model, limits)
        self.path = path
        self.axis = base_rotation[:, 0]
        self.lateral = base_rotation[:, 1:]  # world directions of the base frame's y and z
        self.length = length
        self.B_max = B_max
        self.settle = settle

    def wanted_field(self, t: float) -> np.ndarray:
        offset = self.lateral @ self.path(max(t - self.settle, 0.0))
        size = float(np.linalg.norm(offset))
        phi = arc_angle(size, self.length)
        side = offset / size if size > 0 else np.zeros(3)
        direction = math.cos(phi) * self.axis + math.sin(phi) * side
        return ramp(t) * self.B_max * direction


def interpolate(rows: np.ndarray, t: float) -> np.ndarray:
    """Row [t, x, y, z] of a schedule at time t, linearly interpolated, held after its end."""
    return np.array([np.interp(t, rows[:, 0], rows[:, k]) for k in (1, 2, 3)])


class FieldSchedule(FieldProgramme):
    """Rows [t, Bx, By, Bz] (T): the wanted field at the tip, through the inverse map."""

    def __init__(self, rows: np.ndarray, field_model: FieldSource, limits: np.ndarray) -> None:
        super().__init__(field_model, limits)
        self.rows = rows

    def wanted_field(self, t: float) -> np.ndarray:
        return interpolate(self.rows, t)


class CurrentSchedule:
    """Rows [t, I1, I2, I3] (A) straight to the amplifiers; a row beyond a channel's limit is
    scaled down as a whole (keeping the field's direction) and reported as saturated."""

    def __init__(self, rows: np.ndarray, field_model: FieldSource, limits: np.ndarray) -> None:
        self.rows = rows
        self.field_model = field_model
        self.limits = limits

    def reset(self) -> None:
        pass

    def update(self, time: float, estimate: Estimate) -> Command:
        currents = interpolate(self.rows, time)
        ratio = float(np.max(np.abs(currents) / self.limits))
        if ratio > 1:
            currents = currents / ratio
        B = self.field_model.field_and_gradient(estimate.magnet_positions[:1], currents)[0][0]
        return Command(currents, B, ratio > 1)
