"""`twin bench model`: cost of one physics step of every generated model.

Measured with the tube horizontal under gravity and a 25 mT field across it, so that most
primary flexures sit on their stops and the limit rows are active — the expensive case. The
plant step (field and gradient at the magnets, wrench, mj_step1/2) is timed against a bare
mj_step loop on the same model and state.
"""

from __future__ import annotations

from functools import partial

import mujoco
import numpy as np

from twin.bench.timing import emit, us_per_call
from twin.design import load_design
from twin.field import currents_for_field, load_calibration, load_coils
from twin.model import names
from twin.model.assets import SHIPPED_DESIGNS
from twin.model.chain import FIDELITIES, Fidelity, build_chain
from twin.model.mjcf import ModelOptions, build_spec
from twin.plant import Plant

FIELD = np.array([0.0, 0.0, 25e-3])  # T: across the horizontal tube, lifting it
TIP_MOMENT = np.array([0.0, 1e-3, 0.0])  # N·m, for tools that load a bare model


def loaded_plant(design: str, fidelity: Fidelity) -> Plant:
    field = load_calibration()
    chain = build_chain(load_design(design))
    limits = load_coils().current_limits
    plant = Plant(
        build_spec(chain, design, ModelOptions(fidelity, "horizontal")).compile(),
        chain,
        field,
        limits,
    )
    tip = plant.state().magnet_positions[0]
    plant.set_currents(currents_for_field(field, FIELD, tip, limits).currents)
    for _ in range(round(3.0 / plant.timestep)):  # settle onto the stops
        plant.step()
    return plant


def loaded_model(design: str, fidelity: Fidelity) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A bare model on its stops under gravity and a constant tip moment."""
    chain = build_chain(load_design(design))
    spec = build_spec(chain, design, ModelOptions(fidelity, "horizontal"))
    plant = Plant(spec.compile(), chain, load_calibration(), load_coils().current_limits)
    plant.data.xfrc_applied[plant.model.body(names.magnet(0)).id, 3:] = TIP_MOMENT
    mujoco.mj_step(plant.model, plant.data, round(3.0 / plant.timestep))
    return plant.model, plant.data


def run(as_json: bool) -> None:
    rows = []
    for design in SHIPPED_DESIGNS:
        for fidelity in FIDELITIES:
            plant = loaded_plant(design, fidelity)
            model, data = plant.model, plant.data
            plant_us = us_per_call(plant.step)
            active = int(
                np.count_nonzero(data.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
            )
            bare_us = us_per_call(partial(mujoco.mj_step, model, data))
            rows.append(
                {
                    "model": f"{design}_{fidelity}",
                    "dof": model.nv,
                    "limits_active": active,
                    "timestep_ms": model.opt.timestep * 1e3,
                    "integrator": "discrete",
                    "plant_step_us": plant_us,
                    "plant_real_time_factor": model.opt.timestep / (plant_us * 1e-6),
                    "mj_step_us": bare_us,
                    "mj_step_real_time_factor": model.opt.timestep / (bare_us * 1e-6),
                }
            )
    emit("physics step per model (horizontal, 25 mT, on the stops)", rows, as_json)
