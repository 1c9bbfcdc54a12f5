"""A phantom in a MuJoCo scene: it compiles cleanly, and a sphere pushed along the lumen stays
in it (the hulls hold it, and they ignore everything but the tube's collision bits)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh

from twin.model.mjcf import TUBE_CONAFFINITY, TUBE_CONTYPE
from twin.phantoms import names
from twin.phantoms.library import load_phantom
from twin.phantoms.part import placed

mm = 1e-3
SPHERE = 1.5 * mm  # the tube's radius
SERVO_GAIN = 5.0  # N/m: 5 mN for 1 mm, about a tube pressed on a wall


def scene(name: str, configuration: str, radius: float = SPHERE):
    """The phantom placed as recorded, and a probe sphere on three slides driven by stiff-ish
    position servos (a mocap body would not collide: it and the phantom are both static)."""
    phantom = load_phantom(name)
    part = placed(phantom, configuration)
    spec = mujoco.MjSpec()
    spec.option.timestep = 1e-3
    spec.option.gravity = [0, 0, 0]
    probe = spec.worldbody.add_body(name="probe")
    for axis, vector in zip("xyz", np.eye(3), strict=True):
        probe.add_joint(
            name=f"probe_{axis}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=vector, damping=0.1
        )
        spec.add_actuator(
            name=f"probe_{axis}",
            target=f"probe_{axis}",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gainprm=[SERVO_GAIN] + [0.0] * 9,
            biasprm=[0.0, -SERVO_GAIN, 0.0] + [0.0] * 7,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
        )
    probe.add_geom(
        name="probe",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[radius, 0, 0],
        mass=1e-3,
        contype=TUBE_CONTYPE,
        conaffinity=TUBE_CONAFFINITY,
        solref=[2e-3, 1.0],  # 2 timesteps; solmix makes the probe's value the contact's
        solmix=1e3,
    )
    part.edit_spec(spec)
    return spec, part, phantom


@pytest.mark.parametrize("name", ["artery", "heart"])
def test_scene_compiles_without_warnings(name: str, mujoco_warnings: list[str]) -> None:
    spec, part, phantom = scene(name, "vertical")
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert not mujoco_warnings
    hulls = [model.geom(names.hull_geom(name, k)) for k in range(len(phantom.hulls))]
    assert all(g.contype[0] & TUBE_CONAFFINITY and not g.conaffinity[0] for g in hulls)
    visual = model.geom(names.visual_geom(name))
    assert visual.contype[0] == 0 and visual.conaffinity[0] == 0
    for target, point in phantom.targets.items():
        site = data.site(names.target_site(name, target)).xpos
        assert np.allclose(site, part.world(point[None])[0], atol=1e-9)


def _push(name: str, configuration: str, branch: str, offset: float):
    """Lead the sphere along `branch` (after the parent) with its servo target `offset` beyond
    the lumen wall on one side; return the deepest contact penetration (m), the probe's
    positions in the phantom frame and the path's end there."""
    spec, part, phantom = scene(name, configuration)
    model = spec.compile()
    data = mujoco.MjData(model)
    keep = (phantom.branch == 0) | (phantom.branch == phantom.branch_names.index(branch))
    path, radius = part.world(phantom.centreline[keep]), phantom.radius[keep]
    side = part.rotation[:, 2]  # across the branches' plane: the undulating wall
    data.qpos[:] = path[0]
    worst, visited = 0.0, []
    ahead = np.array([radius[i : i + 10].min() for i in range(len(radius))])  # next 5 mm
    # pressed `offset` into the wall, but never more than 0.25 mm into a narrowing ahead (the
    # valve), which it would ram head-on instead of sliding along
    lateral = np.minimum(radius + offset, ahead + 0.25 * mm) - SPHERE
    for point, r in zip(path[::4], lateral[::4], strict=True):
        data.ctrl[:] = point + side * r
        for _ in range(20):
            mujoco.mj_step(model, data)
            if data.ncon:
                worst = max(worst, -float(data.contact.dist[: data.ncon].min()))
        visited.append((data.qpos[:3] - part.position) @ part.rotation)
    last = (data.ctrl - part.position) @ part.rotation
    return worst, np.array(visited), last


@pytest.mark.parametrize(
    ("name", "configuration", "branch"),
    [
        ("artery", "vertical", "internal"),
        ("artery", "horizontal", "external"),
        ("heart", "vertical", "aorta_to_apex"),
    ],
)
def test_sphere_pushed_into_the_wall_stays_in_the_lumen(name, configuration, branch) -> None:
    """Led 1 mm into the wall along the whole branch: the hulls hold it within 0.5 mm, it
    never leaves the lumen (through a gap between hulls) and it gets to the branch's end."""
    penetration, visited, last_target = _push(name, configuration, branch, 1 * mm)
    assert 0 < penetration <= 0.5 * mm
    wall = trimesh.load(load_phantom(name).visual_mesh)
    wall.apply_scale(1e-3)
    assert not wall.contains(visited).any()
    _, distance, _ = trimesh.proximity.closest_point(wall, visited)
    assert distance.min() >= SPHERE - 0.5 * mm
    assert np.linalg.norm(visited[-1] - last_target) < 1.5 * mm  # held 1 mm short of it
