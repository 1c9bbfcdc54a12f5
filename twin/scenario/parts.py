"""What every scenario is built from, in one pass: the design, the nominal chain the model and
controller believe, and the plant — the truth, with the scenario's mismatch — stepping a scene
composed of the tube, its mount and stage, and the phantoms."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from twin.design import Design, load_design
from twin.design.mechanics import mechanics
from twin.errors import TwinError
from twin.field import BiotSavartField, CoilSystem, FieldSource, load_calibration, load_coils
from twin.loop import Walls, period_steps
from twin.model.chain import Chain, build_chain
from twin.model.contact import ContactSettings, WallContact
from twin.model.mjcf import ModelOptions, tube_parts
from twin.model.scene import ScenePart, compose
from twin.phantoms import names as phantom_names
from twin.phantoms.checks import hull_equations, inside_any
from twin.phantoms.part import PhantomPart
from twin.plant import Plant, StageDrive
from twin.plant.plant import rest_pose
from twin.quasistatic import QuasiStaticModel, uniform_field
from twin.scenario.model import ModelParameters, build_model, model_chain, mount_frame
from twin.scenario.schema import Scenario
from twin.sensors import RenderedStereo
from twin.sensors.camera import TipCamera


@dataclass(frozen=True)
class Parts:
    """What every kind of scenario is built from."""

    design: Design
    nominal: Chain  # what the model and controller believe (the design, [model]'s stiffness)
    plant: Plant  # the truth, with the scenario's mismatch
    field_map: FieldSource  # the fitted map the controller and model use
    coils: CoilSystem
    walls: Walls  # the phantoms' collider representation and the contact limits
    cameras: tuple[TipCamera | RenderedStereo, ...]  # rendering sensors, already in the scene
    phantoms: tuple[PhantomPart, ...]  # as placed in the scene, in the scenario's order
    model_parameters: ModelParameters  # the scenario's [model]: what the twin believes
    stop_safety: float  # the plant's flexures' factor of safety on their stops (Eq. 4)

    def quasi_static(self, scenario: Scenario) -> QuasiStaticModel:
        """A fresh quasi-static model as the twin believes the rig: the nominal chain with
        the [model] section's moment and base tilt."""
        return build_model(
            self.nominal, scenario.fidelity, scenario.configuration, self.model_parameters
        )

    def mount(self, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
        """The tube's base as the twin believes the rig ([model]'s base tilt)."""
        return mount_frame(
            scenario.configuration, self.nominal.length, self.model_parameters.base_tilt
        )

    @property
    def limits(self) -> np.ndarray:
        """A per channel."""
        return self.coils.current_limits


def build_parts(scenario: Scenario) -> Parts:
    design = load_design(scenario.manipulator)
    coils = load_coils()
    field_map = load_calibration()
    m = scenario.mismatch
    plant_design = m.plant_design(design)
    chain = build_chain(plant_design, scenario.magnets, m.magnet_offset_mm * 1e-3)
    rest = QuasiStaticModel(
        chain,
        scenario.fidelity,
        scenario.configuration,
        moment_scale=m.moment_scale,
        base_tilt=math.radians(m.base_tilt_deg),  # the plant's own mount, tilted as built
    ).solve(uniform_field(np.zeros(3)))
    options = ModelOptions(
        scenario.fidelity,
        scenario.configuration,
        stage=scenario.stage is not None,
        base_tilt=math.radians(m.base_tilt_deg),
    )
    phantoms = [section.part() for section in scenario.phantom]
    cameras: tuple[TipCamera | RenderedStereo, ...] = (
        () if scenario.tip_camera is None else (scenario.tip_camera.sensor(),)
    )
    for camera in cameras:
        period_steps(camera.rate_hz, options.timestep, "tip_camera.rate_hz")
    cameras += scenario.sensors.rendered_vision(chain, scenario)
    parts: list[ScenePart] = [*tube_parts(chain, options), *phantoms, *cameras]
    if phantoms:
        parts += [ContactSettings(), WallContact()]
    model = compose(f"{design.name}_{scenario.fidelity}", parts).compile()
    stage = scenario.stage.drive() if scenario.stage is not None else StageDrive()
    for section, part in zip(scenario.phantom, phantoms, strict=True):
        check_in_workspace(section.label, part.world(np.concatenate(part.phantom.hulls)), coils)
    labelled = list(zip((section.label for section in scenario.phantom), phantoms, strict=True))
    for (label, part), (other_label, other) in itertools.combinations(labelled, 2):
        check_apart(label, part, other_label, other)
    bodies = {
        phantom_names.body(part.phantom.name): section.label
        for section, part in zip(scenario.phantom, phantoms, strict=True)
    }
    check_clear_at_rest(model, rest.q, stage.start, bodies)
    plant = Plant(
        model,
        chain,
        field_map if m.plant_field == "fitted" else BiotSavartField(coils),
        coils.current_limits,
        moment_scale=m.moment_scale,
        rest_shape=rest.q,
        stage=stage,
    )
    model_parameters = scenario.model.parameters()
    nominal = model_chain(design, scenario.magnets, model_parameters)
    walls = Walls(
        "; ".join(
            f"{section.label}: {part.phantom.metadata['collider']['representation']}"
            for section, part in zip(scenario.phantom, phantoms, strict=True)
        ),
        depth_limit=scenario.contact.penetration_limit_mm * 1e-3,
        force_limit=scenario.contact.force_limit_N,
    )
    return Parts(
        design,
        nominal,
        plant,
        field_map,
        coils,
        walls,
        cameras,
        tuple(phantoms),
        model_parameters,
        mechanics(plant_design).factor_of_safety,
    )


def check_in_workspace(label: str, points: np.ndarray, coils: CoilSystem) -> None:
    outside = ~coils.contains(points)
    if outside.any():
        far = 1e3 * points[np.argmax(outside)]
        raise TwinError(
            f"phantom '{label}' reaches ({far[0]:.1f}, {far[1]:.1f}, {far[2]:.1f}) mm, outside "
            f"the {coils.name} workspace — move it (phantom.position_mm or its placement)"
        )


# m a wall may reach into another phantom's before they count as one inside the other
OVERLAP_TOLERANCE = 0.1e-3


def check_apart(label: str, part: PhantomPart, other_label: str, other: PhantomPart) -> None:
    """Refuse two phantoms whose walls overlap: each would run as if the other were not there
    (a hull vertex of either inside a hull of the other, by more than OVERLAP_TOLERANCE)."""
    for a, b in ((part, other), (other, part)):
        points = a.world(np.concatenate(a.phantom.hulls))
        walls = hull_equations([b.world(hull) for hull in b.phantom.hulls])
        inside = inside_any(walls, points, OVERLAP_TOLERANCE)
        if inside.any():
            x, y, z = 1e3 * points[np.argmax(inside)]
            raise TwinError(
                f"phantoms '{label}' and '{other_label}' overlap at ({x:.1f}, {y:.1f}, "
                f"{z:.1f}) mm — place them apart (phantom.position_mm)"
            )


def check_clear_at_rest(
    model: mujoco.MjModel, rest_shape: np.ndarray, stage_start: float, bodies: dict[str, str]
) -> None:
    """Refuse a scene whose phantom (by body name -> label) the tube at rest already pierces."""
    data = mujoco.MjData(model)
    data.qpos[:] = rest_pose(model, rest_shape, stage_start)
    mujoco.mj_forward(model, data)
    for contact in data.contact[: data.ncon]:
        if contact.dist < 0:
            touched = {model.body(model.geom_bodyid[g]).name for g in contact.geom}
            label = next(bodies[b] for b in touched if b in bodies)
            raise TwinError(
                f"phantom '{label}' cuts into the tube at rest ({-1e3 * contact.dist:.2f} mm) "
                "— move it away or retract the stage (stage.start_mm)"
            )
