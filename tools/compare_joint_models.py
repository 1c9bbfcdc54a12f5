"""Measure the two ways to give each flexure pair three stiffnesses (issue: three hinges, or
one ball joint plus an anisotropic passive torque computed from its quaternion each step),
on the long tube horizontal under gravity and a 1 mN·m tip moment. The twin uses hinges;
this prints the figures behind that choice (README, "Design decisions")."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from twin.bench.model import TIP_MOMENT, loaded_model
from twin.design import load_design
from twin.model import names
from twin.model.chain import build_chain
from twin.model.mjcf import ModelOptions, build_spec


def ball_model() -> tuple[mujoco.MjModel, np.ndarray]:
    """The spherical tube with each flexure's three hinges replaced by one ball joint whose
    range is a cone (MuJoCo has no per-axis box limit for balls)."""
    chain = build_chain(load_design("long"))
    spec = build_spec(chain, "long", ModelOptions("spherical", "horizontal"))
    stiffness = []
    for j, flexure in enumerate(chain.flexures):
        body = spec.body(names.link(j + 1))
        for hinge in list(body.joints):
            spec.delete(hinge)
        body.add_joint(
            type=mujoco.mjtJoint.mjJNT_BALL, range=[0, flexure.limit], armature=1e-7, damping=1e-4
        )
        stiffness.append([flexure.k_alpha, flexure.k_beta, flexure.k_gamma])
    return spec.compile(), np.array(stiffness)


def passive_torque(model: mujoco.MjModel, data: mujoco.MjData, stiffness: np.ndarray) -> None:
    """τ = -K·φ with φ the ball's rotation vector: the small-angle anisotropic spring."""
    quats = data.qpos.reshape(-1, 4)
    angle = 2 * np.arccos(np.clip(quats[:, 0], -1, 1))
    axis = quats[:, 1:] / np.maximum(np.linalg.norm(quats[:, 1:], axis=1, keepdims=True), 1e-12)
    data.qfrc_applied[:] = (-stiffness * axis * angle[:, None]).ravel()


def steps_per_second(step, seconds: float = 1.0) -> float:
    start, n = time.perf_counter(), 0
    while time.perf_counter() - start < seconds:
        step()
        n += 1
    return n / (time.perf_counter() - start)


def ball_run(timestep: float) -> tuple[bool, float]:
    """Stable after 3 s? And µs per step. The passive torque enters explicitly, so the
    auxiliary stiffness on ~1e-7 kg·m² bounds the timestep (h < 2/ω ≈ 0.8 ms)."""
    balls, stiffness = ball_model()
    balls.opt.timestep = timestep
    data = mujoco.MjData(balls)
    data.xfrc_applied[balls.body(names.magnet(0)).id, 3:] = TIP_MOMENT

    def step() -> None:
        passive_torque(balls, data, stiffness)
        mujoco.mj_step(balls, data)

    for _ in range(round(3.0 / timestep)):
        step()
    stable = (
        bool(np.isfinite(data.qpos).all())
        and data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0
    )
    return stable, 1e6 / steps_per_second(step)


if __name__ == "__main__":
    mujoco.set_mju_user_warning(lambda _: None)  # instability is reported below instead
    hinges, hinge_data = loaded_model("long", "spherical")
    hinge_us = 1e6 / steps_per_second(lambda: mujoco.mj_step(hinges, hinge_data))
    step_ms = hinges.opt.timestep * 1e3
    print(f"three hinges, {step_ms:g} ms step: {hinge_us:.0f} µs/step, stable")
    for timestep in (5e-3, 1e-3, 5e-4):
        stable, us = ball_run(timestep)
        per_second = us / timestep * 1e-6
        print(
            f"ball joints, {timestep * 1e3:g} ms step: {us:.0f} µs/step, "
            f"{per_second:.2f} s per simulated s, {'stable' if stable else 'UNSTABLE'}"
        )
    print(f"three hinges: {hinge_us / hinges.opt.timestep * 1e-6:.3f} s per simulated s")
