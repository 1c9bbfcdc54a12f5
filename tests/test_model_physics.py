"""The generated MuJoCo tube bends like the real one: Eq. 6 statics, stops, drape, deflection."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twin.design import load_design, mechanics
from twin.model import names
from twin.model.chain import build_chain
from twin.model.mjcf import ModelOptions, build_spec


def compiled(design: str, fidelity: str, configuration: str, magnets: int | None = None):
    chain = build_chain(load_design(design), magnet_count=magnets)
    model = build_spec(chain, design, ModelOptions(fidelity, configuration)).compile()
    return model, mujoco.MjData(model)


def settle(model, data, moment: np.ndarray, seconds: float) -> None:
    """Hold a world-frame moment on the first magnet until the tube has settled."""
    body = model.body(names.magnet(0)).id
    for _ in range(round(seconds / model.opt.timestep)):
        data.xfrc_applied[body, 3:] = moment
        mujoco.mj_step(model, data)
    assert np.abs(data.qvel).max() < 1e-8, "did not settle"


def angle(model, data, name: str) -> float:
    return float(data.qpos[model.jnt_qposadr[model.joint(name).id]])


def primary_ratio(model, data, limit: float) -> float:
    """Largest |primary angle| as a fraction of θ_i^max."""
    limited = np.flatnonzero(model.jnt_limited)
    return float(np.max(np.abs(data.qpos[model.jnt_qposadr[limited]])) / limit)


@pytest.mark.parametrize("design", ["long", "short", "combined"])
@pytest.mark.parametrize("axis", ["y", "z"])
def test_pure_tip_moment_gives_moment_over_stiffness(design: str, axis: str) -> None:
    mech = mechanics(load_design(design))
    model, data = compiled(design, "spherical", "horizontal")
    model.opt.gravity[:] = 0
    moment = 0.7 * mech.K_primary * mech.theta_i_max  # below the stops
    settle(model, data, moment * np.array([0.0, axis == "y", axis == "z"]), 8.0)
    hinge = "beta" if axis == "y" else "gamma"
    for j in range(2 * load_design(design).N):
        primary_here = (j % 2 == 0) == (axis == "y")
        stiffness = mech.K_primary if primary_here else mech.K_auxiliary
        assert angle(model, data, f"f{j:02d}_{hinge}") == pytest.approx(
            moment / stiffness, rel=1e-4
        )
        other = "gamma" if axis == "y" else "beta"
        assert abs(angle(model, data, f"f{j:02d}_{other}")) < 1e-12  # stays planar
        assert abs(angle(model, data, f"f{j:02d}_alpha")) < 1e-12
    off_plane = 2 if axis == "y" else 1
    assert abs(data.site(names.TIP).xpos[3 - off_plane]) < 1e-12


@pytest.mark.parametrize(("design", "paper_deg"), [("long", 40), ("short", 17), ("combined", 57)])
@pytest.mark.parametrize("fidelity", ["spherical", "planar"])
def test_strong_moment_at_45_degrees_reaches_paper_deflection(design, paper_deg, fidelity) -> None:
    mech = mechanics(load_design(design))
    model, data = compiled(design, fidelity, "horizontal")
    model.opt.gravity[:] = 0
    strong = 2 * mech.K_primary * mech.theta_i_max  # √2× the stop moment on each series
    settle(model, data, strong * np.array([0.0, 1.0, 1.0]) / math.sqrt(2), 8.0)
    tip_axis = data.xmat[model.body(names.magnet(0)).id].reshape(3, 3)[:, 0]
    deflection = math.degrees(math.acos(tip_axis[0]))
    assert abs(deflection - paper_deg) < 1.0
    assert primary_ratio(model, data, mech.theta_i_max) == pytest.approx(1.0, abs=0.02)


def test_horizontal_tube_drapes_onto_its_stops() -> None:
    mech = mechanics(load_design("long"))
    model, data = compiled("long", "spherical", "horizontal")
    settle(model, data, np.zeros(3), 6.0)
    drop = -data.site(names.TIP).xpos[2]
    assert 0.017 < drop < 0.0185  # DOMAIN.md §1: ≈ 17-18 mm
    assert primary_ratio(model, data, mech.theta_i_max) < 1.02
    # the proximal y-primary flexures carry ~10x their limit moment: all on their stops
    assert angle(model, data, "f00_beta") == pytest.approx(mech.theta_i_max, rel=0.02)


@pytest.mark.parametrize("configuration", ["vertical", "horizontal", "horizontal45"])
@pytest.mark.parametrize("fidelity", ["spherical", "planar"])
def test_stops_hold_under_the_worst_scenario_load(configuration: str, fidelity: str) -> None:
    """Gravity plus 3 magnets × 0.012 A·m² × 40 mT = 1.44e-3 N·m at 90° to the tube."""
    mech = mechanics(load_design("long"))
    worst = 0.0
    for direction in ([0, 1, 0], [0, 0, 1], [0, 1, 1], [1, 1, 0]):
        model, data = compiled("long", fidelity, configuration, magnets=3)
        settle(model, data, 1.44e-3 * np.array(direction) / np.linalg.norm(direction), 4.0)
        worst = max(worst, primary_ratio(model, data, mech.theta_i_max))
    assert 0.99 < worst < 1.02


def test_insertion_stage_moves_the_whole_tube_along_its_axis(mujoco_warnings) -> None:
    chain = build_chain(load_design("long"))
    model = build_spec(chain, "long", ModelOptions("planar", "horizontal", stage=True)).compile()
    data = mujoco.MjData(model)
    model.opt.gravity[:] = 0
    data.ctrl[model.actuator(names.STAGE).id] = 0.02  # push the tube 20 mm in
    mujoco.mj_step(model, data, round(3.0 / model.opt.timestep))
    assert data.site(names.TIP).xpos[0] == pytest.approx(0.02, abs=1e-4)  # straight tip at x = 0
    assert abs(data.site(names.TIP).xpos[2]) < 1e-9 and not mujoco_warnings


def test_tip_camera_looks_along_the_tube_with_the_design_field_of_view() -> None:
    design = load_design("long")
    model, data = compiled("long", "planar", "horizontal")
    mujoco.mj_forward(model, data)
    assert model.cam_fovy[0] == pytest.approx(math.degrees(design.camera_fov))
    view = -data.cam_xmat[0].reshape(3, 3)[:, 2]  # MuJoCo cameras look along their -z
    np.testing.assert_allclose(view, data.xmat[model.body(names.magnet(0)).id].reshape(3, 3)[:, 0])
