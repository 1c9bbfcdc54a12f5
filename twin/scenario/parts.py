"""What every scenario is built from: the design, the nominal chain the model and controller
believe, and the plant — the truth, with the scenario's mismatch."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from twin.design import Design, load_design
from twin.field import BiotSavartField, CoilSystem, FieldSource, load_calibration, load_coils
from twin.model.chain import Chain, build_chain
from twin.model.mjcf import ModelOptions
from twin.plant import Plant
from twin.quasistatic import QuasiStaticModel, uniform_field
from twin.scenario.schema import Mismatch, Scenario


@dataclass(frozen=True)
class Parts:
    """What every kind of scenario is built from."""

    design: Design
    nominal: Chain  # what the model and controller believe
    plant: Plant  # the truth, with the scenario's mismatch
    field_map: FieldSource  # the fitted map the controller and model use
    coils: CoilSystem

    @property
    def limits(self) -> np.ndarray:
        """A per channel."""
        return self.coils.current_limits


def build_parts(scenario: Scenario) -> Parts:
    design = load_design(scenario.manipulator)
    coils = load_coils()
    field_map = load_calibration()
    m = scenario.mismatch
    chain = build_chain(mismatched(design, m), magnet_count=scenario.magnets)
    rest = QuasiStaticModel(
        chain, scenario.fidelity, scenario.configuration, moment_scale=m.moment_scale
    ).solve(uniform_field(np.zeros(3)))
    plant = Plant(
        chain,
        design.name,
        ModelOptions(
            scenario.fidelity, scenario.configuration, base_tilt=math.radians(m.base_tilt_deg)
        ),
        field_map if m.plant_field == "fitted" else BiotSavartField(coils),
        moment_scale=m.moment_scale,
        initial_qpos=rest.q,
    )
    nominal = build_chain(design, magnet_count=scenario.magnets)
    return Parts(design, nominal, plant, field_map, coils)


def mismatched(design: Design, m: Mismatch) -> Design:
    """The plant's design: stiffness through E (Eq. 6 is linear in it), mass through density."""
    return replace(
        design,
        E=design.E * m.stiffness_scale,
        density=design.density * m.mass_scale,
        magnets=replace(design.magnets, mass=design.magnets.mass * m.mass_scale),
    )
