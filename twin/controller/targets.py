"""Desired tip trajectories for closed-loop control: tip positions mapped to orientations.

The controller steers the tip's orientation, so each wanted tip position on the path is
turned into the orientation the tube has when its tip is there. That map comes from the
quasi-static model, not from a constant-curvature guess: under gravity the tube is far
from an arc. For each path point the direction of a uniform planning field of fixed
magnitude is found (Newton, finite differences) that puts the model's tip there; the tip
orientation of that equilibrium is the target. A tip orientation fixes the tip torque and
with it the whole shape, so the target does not depend on the planning field's magnitude
beyond the reach it allows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.controller.programme import Path
from twin.errors import TwinError
from twin.estimator.angles import tip_angles, tip_axis
from twin.quasistatic import Equilibrium, QuasiStaticModel, uniform_field

SAMPLES_PER_PERIOD = 120
TOLERANCE = 1e-6  # m, tip position
FD_STEP = 1e-4  # rad


@dataclass(frozen=True)
class Targets:
    """One period of the path, sampled: wanted tip angles and positions over time.

    Before the path starts (`settle`) the target glides from the tube's rest pose to the
    path's first point over the first half of the settling time and waits there: a step
    in the target would slam the flexures onto their stops."""

    period: float
    settle: float
    times: np.ndarray  # (T,) from 0 to one period
    angles: np.ndarray  # (T, 2) θ_y, θ_z in the base frame, rad
    positions: np.ndarray  # (T, 3) world, m
    rest_angles: np.ndarray  # (2,)
    rest_position: np.ndarray  # (3,)

    def angles_at(self, t: float) -> np.ndarray:
        return self._at(t, self.angles, self.rest_angles)

    def position_at(self, t: float) -> np.ndarray:
        return self._at(t, self.positions, self.rest_position)

    def _at(self, t: float, values: np.ndarray, rest: np.ndarray) -> np.ndarray:
        if t < self.settle:
            glide = min(2 * t / self.settle, 1.0) if self.settle > 0 else 1.0
            return rest + glide * (values[0] - rest)
        phase = (t - self.settle) % self.period
        return np.array([np.interp(phase, self.times, values[:, k]) for k in range(len(rest))])


def plan_targets(
    path: Path,
    period: float,
    settle: float,
    centre: np.ndarray,
    model: QuasiStaticModel,
    base_position: np.ndarray,
    base_rotation: np.ndarray,
    plan_field: float,
) -> Targets:
    rest = model.solve(uniform_field(np.zeros(3)))
    times = np.linspace(0.0, period, SAMPLES_PER_PERIOD + 1)
    direction = np.zeros(2)  # field direction as (θ_y, θ_z) of its axis, warm-started
    angles, positions = [], []
    for t in times:
        wanted = centre + path(t)
        direction, equilibrium = _reach(
            wanted, direction, model, base_position, base_rotation, plan_field
        )
        angles.append(tip_angles(equilibrium.tip_rotation, base_rotation))
        positions.append(equilibrium.tip_position)
    return Targets(
        period,
        settle,
        times,
        np.array(angles),
        np.array(positions),
        tip_angles(rest.tip_rotation, base_rotation),
        rest.tip_position,
    )


def _reach(
    wanted: np.ndarray,
    direction: np.ndarray,
    model: QuasiStaticModel,
    base_position: np.ndarray,
    base_rotation: np.ndarray,
    plan_field: float,
) -> tuple[np.ndarray, Equilibrium]:
    def lateral(d: np.ndarray) -> tuple[np.ndarray, Equilibrium]:
        B = plan_field * tip_axis(d, base_rotation)
        eq = model.solve(uniform_field(B))
        return (base_rotation.T @ (eq.tip_position - base_position))[1:], eq

    for _ in range(30):
        here, eq = lateral(direction)
        miss = here - wanted
        if np.linalg.norm(miss) < TOLERANCE:
            return direction, eq
        jacobian = np.column_stack(
            [(lateral(direction + FD_STEP * e)[0] - here) / FD_STEP for e in np.eye(2)]
        )
        step = np.linalg.lstsq(jacobian, -miss, rcond=None)[0]
        direction = direction + np.clip(step, -0.3, 0.3)
        if np.any(np.abs(direction) > 1.4):
            break
    raise TwinError(
        f"the tip cannot reach ({1e3 * wanted[0]:.1f}, {1e3 * wanted[1]:.1f}) mm across the "
        "base axis with the planning field — reduce control.amplitude_mm, move "
        "control.centre_mm, or raise control.plan_field_mT"
    )
