"""`twin bench model`: cost of one physics step of every generated model.

Measured with the tube horizontal under gravity and a 1 mN·m tip moment, so that most
primary flexures sit on their stops and the limit rows are active — the expensive case.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin.bench.timing import emit, us_per_call
from twin.design import load_design
from twin.model.assets import SHIPPED_DESIGNS
from twin.model.chain import FIDELITIES, build_chain
from twin.model.mjcf import ModelOptions, build_spec

TIP_MOMENT = np.array([0.0, 1e-3, 0.0])


def loaded_model(design: str, fidelity: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    chain = build_chain(load_design(design))
    model = build_spec(chain, design, ModelOptions(fidelity, "horizontal")).compile()
    data = mujoco.MjData(model)
    data.xfrc_applied[model.body("magnet0").id, 3:] = TIP_MOMENT
    mujoco.mj_step(model, data, round(3.0 / model.opt.timestep))  # settle onto the stops
    return model, data


def run(as_json: bool) -> None:
    rows = []
    for design in SHIPPED_DESIGNS:
        for fidelity in FIDELITIES:
            model, data = loaded_model(design, fidelity)
            step_us = us_per_call(lambda m=model, d=data: mujoco.mj_step(m, d))
            active = int(
                np.count_nonzero(data.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
            )
            rows.append(
                {
                    "model": f"{design}_{fidelity}",
                    "dof": model.nv,
                    "limits_active": active,
                    "timestep_ms": model.opt.timestep * 1e3,
                    "integrator": "discrete",
                    "mj_step_us": step_us,
                    "real_time_factor": model.opt.timestep / (step_us * 1e-6),
                }
            )
    emit("physics step per model (bare mj_step, horizontal, on the stops)", rows, as_json)
