"""Contacts that hold: the tube pushed at the stage's top speed and steered into the walls stays
inside the lumen, never collides with itself, and agrees with the mesh-SDF oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.bench.phantom import MAX_FIELD, insert, scene, steering

LIMIT = 0.5e-3  # m: penetration and excess beyond the lumen radius
TURN = 1.1  # s: the field turns once the stage has moved 30 mm (the tip 16-30 mm in)
STAGE_END = 28e-3  # m: the stage's position at the end of an insertion (~59 mm in)


def _check_inside(run, plant) -> None:
    assert np.isfinite(run.worst_excess), "no segment ever entered the phantom"
    assert run.worst_excess <= LIMIT, f"a segment left the lumen by {run.worst_excess * 1e3:.2f} mm"
    assert plant.worst_wall_depth <= LIMIT, f"{plant.worst_wall_depth * 1e3:.2f} mm penetration"
    assert run.self_contacts == 0, "the tube collided with itself"


# Steered towards the external branch (negative angles) the tip runs into the fork's divider
# at the stage's top speed and the stage buckles the tube behind it: the contacts' hard case,
# swept because where the buckled tube lands changes with a few degrees.
ANGLES = [
    ("vertical", 45.0),
    *(("horizontal", a) for a in (-50.0, -45.0, -40.0, -30.0, 30.0, 45.0, 50.0)),
]


@pytest.mark.parametrize(("placement", "angle_deg"), ANGLES)
def test_insertion_at_top_speed_stays_in_the_artery(placement: str, angle_deg: float) -> None:
    """Horizontal, the stage starts retracted to HORIZONTAL_START and the field lifts the
    sagging tip onto the entry's axis while the stage holds, as a user does."""
    plant, part, _ = scene("planar", "artery", placement)
    wanted = steering(placement, TURN, angle=math.radians(angle_deg))
    run = insert(plant, part, STAGE_END - plant.stage.start, wanted, 2.0)
    _check_inside(run, plant)


@pytest.mark.parametrize(("placement", "angle_deg"), ANGLES)
def test_field_stepped_to_its_maximum_in_the_lumen(placement: str, angle_deg: float) -> None:
    plant, part, _ = scene("planar", "artery", placement)
    depth = STAGE_END - 10e-3 - plant.stage.start
    wanted = steering(placement, TURN, angle=math.radians(angle_deg))
    run = insert(plant, part, depth, wanted, 2.0, step_field_at=1.6)
    _check_inside(run, plant)
    assert pytest.approx(50e-3) == MAX_FIELD


def test_spherical_insertion_never_self_collides() -> None:
    plant, part, _ = scene("spherical", "artery", "vertical")
    run = insert(plant, part, 40e-3, steering("vertical", TURN), 1.5)
    _check_inside(run, plant)


@pytest.mark.parametrize("angle_deg", [-50.0, -45.0])
def test_spherical_jam_into_the_fork_stays_in_the_artery(angle_deg: float) -> None:
    """The two hardest cases of the spherical sweep (`ContactSettings`)."""
    plant, part, _ = scene("spherical", "artery", "horizontal")
    wanted = steering("horizontal", TURN, angle=math.radians(angle_deg))
    run = insert(plant, part, STAGE_END - plant.stage.start, wanted, 2.0)
    _check_inside(run, plant)


def test_hulls_agree_with_the_mesh_sdf_oracle() -> None:
    """A short insertion (1.5 s simulated, 40 mm): the SDF runs at ~0.3x real time."""
    tips = []
    for sdf in (False, True):
        plant, part, _ = scene("planar", "artery", "vertical", sdf=sdf)
        insert(plant, part, 40e-3, steering("vertical", TURN), 1.5)
        assert plant.worst_wall_depth <= LIMIT
        tips.append(plant.state().tip_position)
    assert np.linalg.norm(tips[0] - tips[1]) <= 2e-3


def test_heart_insertion_through_the_valve_stays_inside() -> None:
    plant, part, _ = scene("planar", "heart", "vertical")
    run = insert(plant, part, 45e-3, steering("vertical", TURN), 2.0)
    _check_inside(run, plant)
