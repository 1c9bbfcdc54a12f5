"""The MuJoCo model of the tube, built with MjSpec from the shared `Chain`.

Each flexure pair is three hinges at one point (β about y, γ about z, α about x, in the order
of Eq. 15), each with its own Eq. 6 stiffness: a MuJoCo ball joint has one scalar stiffness and
a cone-shaped limit, while the flexure needs three stiffnesses and a box limit on its primary
angle only. The `planar` fidelity keeps the primary hinge alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from twin.model import names
from twin.model.chain import Chain, Fidelity, Flexure, first_bending_frequency
from twin.model.scene import ScenePart, compose

Configuration = Literal["vertical", "horizontal", "horizontal45"]
CONFIGURATIONS: tuple[Configuration, ...] = ("vertical", "horizontal", "horizontal45")

# Physics settings, measured by `twin bench model` and held by tests/test_model_*.py.
# The `discrete` integrator is implicit in joint stiffness, so the stiff auxiliary and torsion
# hinges (0.68 and 0.25 N·m/rad on ~1e-10 kg·m² links) do not bound the timestep. Soft limit
# rows sag by about (1 - d)·a0/k, with a0 the unconstrained acceleration, which is huge on
# these tiny inertias: armature raises the joint inertia (statics unchanged) and a near-rigid
# limit row (refsafe off, timeconst 1e-4 s, impedance 0.9999) holds the stops to ~0.2 %.
TIMESTEP = 5e-3
# Stiffness-proportional damping D = αK with α = 2ζ/ω1 gives the first bending mode the
# damping ratio ζ and every faster mode the same relaxation time, so the tube settles to its
# quasi-static shape in a few 1/ω1 whatever the design.
DAMPING_RATIO = 1.0
ARMATURE = 1e-7
LIMIT_SOLREF = (1e-4, 1.0)
LIMIT_SOLIMP = (0.99, 0.9999, 1e-4, 0.5, 2.0)

TUBE_RGBA = (0.75, 0.77, 0.80, 1.0)
MAGNET_RGBA = (0.75, 0.1, 0.1, 1.0)
COLLIDER_RGBA = (0.3, 0.6, 0.9, 0.3)
# Tube geoms collide with the environment (phantoms) but never with each other.
TUBE_CONTYPE, TUBE_CONAFFINITY = 1, 2
# Geoms that collide and are not drawn (the tube's colliders, a phantom's hulls): MuJoCo's
# renderers show groups 0-2 by default, and the viewer shows this one only when asked.
COLLIDER_GROUP = 3
# Each link is drawn as its own capsule, but one collider capsule spans this many links along
# the first one's axis. A flexure bends at most θ_max (1.36° in the shipped designs), so a
# collider strays at most L·θ_max ≈ 0.04 mm from the tube it stands for
# (tests/test_model_colliders.py), and the narrow phase sees half as many tube geoms near a
# wall: `twin bench phantom`'s planar horizontal insertion 15 -> 22x real time.
COLLIDER_LINKS = 2


@dataclass(frozen=True)
class ModelOptions:
    fidelity: Fidelity = "spherical"
    configuration: Configuration = "vertical"
    stage: bool = False  # a linear insertion stage along the tube axis at the base
    timestep: float = TIMESTEP
    base_tilt: float = 0.0  # rad about world y: a mounting error of the plant (mismatch)


def mount_quat(configuration: Configuration) -> np.ndarray:
    """Orientation of the tube base in the PaCMag (world) frame; gravity is -z.

    vertical: the tube hangs down (tube x -> world -z); horizontal: the tube lies along world
    x with the y-primary flexures bending in the vertical plane; horizontal45: rotated 45°
    about the tube axis so both flexure series meet gravity equally (paper V).
    """
    quat = np.zeros(4)
    if configuration == "vertical":
        mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 1.0, 0.0]), math.pi / 2)
    elif configuration == "horizontal":
        quat[0] = 1.0
    else:
        mujoco.mju_axisAngle2Quat(quat, np.array([1.0, 0.0, 0.0]), math.pi / 4)
    return quat


def mount_rotation(configuration: Configuration) -> np.ndarray:
    """The base frame's axes as columns in the world: x along the tube, y and z across it."""
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, mount_quat(configuration))
    return rotation.reshape(3, 3)


def mount_position(chain: Chain, configuration: Configuration) -> np.ndarray:
    """The base sits so that the straight tube's tip is at the workspace centre."""
    return base_position(chain.length, configuration)


def base_position(length: float, configuration: Configuration) -> np.ndarray:
    axis = np.zeros(3)
    mujoco.mju_rotVecQuat(axis, np.array([1.0, 0.0, 0.0]), mount_quat(configuration))
    return -length * axis


def tilted_mount(
    configuration: Configuration, length: float, base_tilt: float
) -> tuple[np.ndarray, np.ndarray]:
    """The base's orientation (quat) and position with a mounting error of `base_tilt` rad
    about world y, pivoting about the workspace centre (the straight tube's tip stays there).
    The one definition of the tilt: the plant's mount and the quasi-static model's base
    (`twin.quasistatic.build_kinematics`, which a calibration fits it on) both use it."""
    tilt = np.zeros(4)
    mujoco.mju_axisAngle2Quat(tilt, np.array([0.0, 1.0, 0.0]), base_tilt)
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, tilt, mount_quat(configuration))
    position = np.zeros(3)
    mujoco.mju_rotVecQuat(position, base_position(length, configuration), tilt)
    return quat, position


STAGE_STROKE = 0.1  # m of travel, ±50 mm about the tube's nominal base
STAGE_GAIN = 200.0  # N/m: the slide's position servo ...
STAGE_DAMPING = 5.0  # N·s/m ... overdamped on the ~7 g it carries: a ~25 ms lag
STAGE_MASS = 5e-3  # kg, the carriage


def build_spec(chain: Chain, name: str, options: ModelOptions = ModelOptions()) -> mujoco.MjSpec:
    """The tube on its mount (and stage, if asked): the scene every run starts from."""
    return compose(f"{name}_{options.fidelity}", tube_parts(chain, options))


def tube_parts(chain: Chain, options: ModelOptions) -> list[ScenePart]:
    parts: list[ScenePart] = [
        Physics(options.timestep),
        Mount(options.configuration, options.base_tilt, chain.length),
    ]
    if options.stage:
        parts.append(Stage())
    parts.append(Tube(chain, options.fidelity))
    return parts


@dataclass(frozen=True)
class Physics:
    """Compiler and solver settings: SI units, radians, the measured integrator.

    The rest trims what this scene does not need (steps identical to round-off; `twin bench
    loop` with ideal vision went 7.77 → 8.05× real time at 100 Hz, 10.62 → 12.41× at 6.5 Hz):
    the tube is one serial chain, so its mass matrix is dense and the dense Jacobian is the
    cheaper one (MuJoCo's `auto` picks sparse above 60 DoF); it is one island, so island
    discovery finds nothing; and without phantoms nothing collides, so collision detection is
    off until a part brings walls (`PhantomPart` turns it back on). The PGS solver would
    be another 15 % off the free tube's step, but with flexures on their stops the tube never
    settles below 1e-8 rad/s, it integrates the stage servo's damping explicitly, and it lets
    the tube sink 0.39 mm into the artery where Newton holds it to 0.005 mm: Newton stays."""

    timestep: float = TIMESTEP

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        spec.compiler.degree = False
        spec.compiler.autolimits = True
        spec.option.timestep = self.timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_DISCRETE
        spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
        spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
        spec.option.disableflags |= (
            mujoco.mjtDisableBit.mjDSBL_REFSAFE
            | mujoco.mjtDisableBit.mjDSBL_ISLAND
            | mujoco.mjtDisableBit.mjDSBL_CONTACT
        )


@dataclass(frozen=True)
class Mount:
    """The base holder, placed so that the straight tube's tip is at the workspace centre,
    turned by the configuration and tilted by the plant's mounting error (rad about y)."""

    configuration: Configuration
    base_tilt: float
    tube_length: float

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        quat, position = tilted_mount(self.configuration, self.tube_length, self.base_tilt)
        mount = spec.worldbody.add_body(name=names.MOUNT, pos=position, quat=quat)
        mount.add_geom(
            name=names.HOLDER,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[2e-3, 4e-3, 4e-3],
            pos=[-2e-3, 0, 0],
            rgba=[0.3, 0.3, 0.35, 1],
            contype=0,
            conaffinity=0,
        )


@dataclass(frozen=True)
class Stage:
    """A linear slide on the mount along the tube axis, position-servoed (the paper's linear
    stage, Fig. 9): the tube is built on it. Its speed limit is the plant's, not the model's."""

    stroke: float = STAGE_STROKE

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        half = self.stroke / 2
        stage = spec.body(names.MOUNT).add_body(name=names.STAGE)
        _add_inertial(stage, STAGE_MASS, 0.0, (1e-7, 1e-7, 1e-7))
        stage.add_joint(
            name=names.STAGE,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[1, 0, 0],
            range=[-half, half],
            damping=STAGE_DAMPING,
        )
        spec.add_actuator(
            name=names.STAGE,
            target=names.STAGE,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gainprm=[STAGE_GAIN] + [0.0] * 9,
            biasprm=[0.0, -STAGE_GAIN, -STAGE_DAMPING] + [0.0] * 7,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            ctrlrange=[-half, half],
        )


@dataclass(frozen=True)
class Tube:
    """The notched tube as links and flexure hinges, its tip magnets and tip camera, built on
    the stage if the scene has one, else on the mount."""

    chain: Chain
    fidelity: Fidelity

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        chain = self.chain
        parent = spec.body(names.STAGE) or spec.body(names.MOUNT)
        alpha = 2 * DAMPING_RATIO / first_bending_frequency(chain, ARMATURE)
        starts = chain.link_starts
        for j, link in enumerate(chain.links):
            body = parent.add_body(
                name=names.link(j), pos=[starts[j] - starts[j - 1], 0, 0] if j else [0, 0, 0]
            )
            _add_inertial(body, link.mass, link.com, link.inertia)
            body.add_geom(
                name=names.link(j),
                contype=0,
                conaffinity=0,
                group=1,
                **_capsule(chain.radius, 2 * link.com, TUBE_RGBA),
            )
            if j % COLLIDER_LINKS == 0:
                span = sum(2 * other.com for other in chain.links[j : j + COLLIDER_LINKS])
                body.add_geom(
                    name=names.collider(j),
                    contype=TUBE_CONTYPE,
                    conaffinity=TUBE_CONAFFINITY,
                    group=COLLIDER_GROUP,
                    **_capsule(chain.radius, span, COLLIDER_RGBA),
                )
            if j:
                _add_flexure_joints(body, chain.flexures[j - 1], j - 1, self.fidelity, alpha)
            parent = body

        _add_centreline_sites(spec, chain)
        tip = parent
        for k, centre in enumerate(chain.magnet_centres()):
            magnet = tip.add_body(name=names.magnet(k), pos=[centre - starts[-1], 0, 0])
            _add_inertial(magnet, chain.magnet.mass, 0.0, chain.magnet.inertia)
            magnet.add_site(name=names.magnet(k), size=[2e-4, 0, 0])
            magnet.add_geom(
                name=names.magnet(k),
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[2e-3, chain.magnet_thickness / 2 * 0.98, 0],
                quat=[math.sqrt(0.5), 0, math.sqrt(0.5), 0],
                rgba=MAGNET_RGBA,
                contype=TUBE_CONTYPE,
                conaffinity=TUBE_CONAFFINITY,
                group=1,
            )
        end = chain.magnet_centres()[-1] + chain.magnet_thickness / 2 - starts[-1]
        # MuJoCo cameras look along their -z with +y up: x_cam = -y, y_cam = z gives -z_cam = +x.
        tip.add_camera(
            name=names.TIP_CAMERA,
            pos=[end, 0, 0],
            xyaxes=[0, -1, 0, 0, 0, 1],
            fovy=math.degrees(chain.camera_fov),  # MuJoCo takes fovy in degrees, always
        )


def _capsule(radius: float, length: float, rgba: tuple[float, ...]) -> dict:
    """A capsule geom's shape along the body's x from its origin over `length`."""
    return {
        "type": mujoco.mjtGeom.mjGEOM_CAPSULE,
        "size": [radius, length / 2, 0],
        "pos": [length / 2, 0, 0],
        "quat": [math.sqrt(0.5), 0, math.sqrt(0.5), 0],
        "rgba": rgba,
    }


def _add_centreline_sites(spec: mujoco.MjSpec, chain: Chain) -> None:
    """Sites on the tube axis: segment ends (shape metrics), FBG stations (the fibre channel
    is the tube's bore, so its centreline is the tube's) and the tip."""
    named = [(names.segment(k), arc) for k, arc in enumerate(chain.segment_arcs())]
    named += [(names.fbg_station(k), arc) for k, arc in enumerate(chain.fibre_stations)]
    named.append((names.TIP, chain.length))
    for name, arc in named:
        link, offset = chain.locate(min(arc, np.nextafter(chain.length, 0)))
        spec.body(names.link(link)).add_site(name=name, pos=[offset, 0, 0], size=[2e-4, 0, 0])


def _add_inertial(body: mujoco.MjsBody, mass: float, com: float, inertia) -> None:
    body.explicitinertial = True
    body.mass = mass
    body.ipos = [com, 0, 0]
    body.inertia = list(inertia)


def _add_flexure_joints(
    body: mujoco.MjsBody, flexure: Flexure, j: int, fidelity: Fidelity, alpha: float
) -> None:
    hinges = (
        ("beta", (0, 1, 0), flexure.k_beta, "y"),
        ("gamma", (0, 0, 1), flexure.k_gamma, "z"),
        ("alpha", (1, 0, 0), flexure.k_alpha, "x"),
    )
    for name, axis, stiffness, axis_name in hinges:
        primary = axis_name == flexure.primary
        if fidelity == "planar" and not primary:
            continue
        joint = body.add_joint(
            name=names.flexure_joint(j, name),
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=list(axis),
            stiffness=[stiffness, 0, 0],  # MuJoCo 4: polynomial terms in the angle
            damping=alpha * stiffness,
            armature=ARMATURE,
        )
        if primary:
            joint.range = [-flexure.limit, flexure.limit]
            joint.solref_limit = list(LIMIT_SOLREF)
            joint.solimp_limit = list(LIMIT_SOLIMP)
