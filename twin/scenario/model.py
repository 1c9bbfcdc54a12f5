"""The twin's own model of the rig: the quasi-static model the estimator, planner and
controller believe, built from the design and the scenario's `[model]` parameters.

One construction for the scenarios (`build_parts`) and for `twin calibrate`, which fits the
same parameters: what a calibration reports is what a calibrated scenario then runs with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.design import Design
from twin.model.chain import Chain, Fidelity, build_chain
from twin.model.mjcf import Configuration, tilted_mount
from twin.quasistatic import QuasiStaticModel
from twin.quasistatic.kinematics import quat_to_matrix
from twin.sensors import Calibration, Fibre, ShapeReconstruction


@dataclass(frozen=True)
class ModelParameters:
    """The model relative to the design as drawn, in SI (the defaults: the design itself)."""

    stiffness_scale: float = 1.0  # on E, so on every Eq. 6 stiffness
    moment_scale: float = 1.0  # on the magnets' dipole moment
    base_tilt: float = 0.0  # rad about world y, as `ModelOptions.base_tilt` tilts the plant
    magnet_offset: float = 0.0  # m, the magnets' shift along the tube axis (+ beyond the tip)
    fibre_twist: float = 0.0  # rad, the fibre's roll in its channel, as the reconstruction takes it


def model_chain(design: Design, magnets: int, parameters: ModelParameters) -> Chain:
    return build_chain(
        design.with_stiffness_scale(parameters.stiffness_scale), magnets, parameters.magnet_offset
    )


def build_model(
    chain: Chain,
    fidelity: Fidelity,
    configuration: Configuration,
    parameters: ModelParameters,
) -> QuasiStaticModel:
    """A fresh quasi-static model of `chain` (from `model_chain`) with the moment and tilt."""
    return QuasiStaticModel(
        chain,
        fidelity,
        configuration,
        moment_scale=parameters.moment_scale,
        base_tilt=parameters.base_tilt,
    )


def mount_frame(
    configuration: Configuration, length: float, base_tilt: float
) -> tuple[np.ndarray, np.ndarray]:
    """The tube's base as the model has it: its position (m) and axes (columns) in the
    world, tilted as the quasi-static model's base is (`build_kinematics`), so the fibre's
    reconstruction, the fusion, the planner and the controllers share the model's frame."""
    quat, position = tilted_mount(configuration, length, base_tilt)
    return position, quat_to_matrix(quat)


def fibre_reconstruction(
    fibre: Fibre, length: float, configuration: Configuration, parameters: ModelParameters
) -> ShapeReconstruction:
    """The fibre's shape as the twin's model believes it: from the base `mount_frame` puts
    where the believed tilt has it, the cores rolled by the believed twist."""
    position, rotation = mount_frame(configuration, length, parameters.base_tilt)
    twist = Calibration(twist_offset=parameters.fibre_twist)
    return ShapeReconstruction(fibre, length, position, rotation, twist)
