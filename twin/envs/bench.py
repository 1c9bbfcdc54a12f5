"""`env_steps_per_s`: how many steps a second the dm_env task runs (planar, image
observations off), for `twin bench navigation`. Goal: ≥ 200 on this 2-core machine.

Only `env.step` (and the resets it does between episodes) is timed; the policy's own time is
reported beside it. "autopilot" drives the tube into the phantom, where the walls' contacts
cost MuJoCo most; "random" acts uniformly within the action's bounds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Literal

import dm_env
import numpy as np

from twin.envs.environment import load
from twin.envs.policy import AutopilotPolicy

Policy = Callable[[dm_env.TimeStep], np.ndarray]
WARM_UP = 5  # steps, each from reset, before the timed ones


def env_steps_per_s(
    phantom: str,
    target: str,
    steps: int,
    policy: Literal["autopilot", "random"] = "autopilot",
    seed: int = 0,
) -> dict[str, Any]:
    """Run `steps` env steps from reset (episodes restart as they end) and time them."""
    start = time.perf_counter()
    env = load(phantom, target, fidelity="planar", images=False, seed=seed)
    load_s = time.perf_counter() - start
    act = _policy(env, policy, seed)
    try:
        for _ in range(WARM_UP):  # first calls load compiled kernels: not the env's pace
            env.step(act(env.reset()))
        timestep = env.reset()
        stepping = deciding = 0.0
        episodes = 1
        for _ in range(steps):
            start = time.perf_counter()
            action = act(timestep)
            deciding += time.perf_counter() - start
            start = time.perf_counter()
            timestep = env.step(action)
            if timestep.last():
                timestep = env.step(action)  # the reset: the env's own cost
                episodes += 1
            stepping += time.perf_counter() - start
    finally:
        env.close()
    control_period = env.control_timestep()
    return {
        "phantom": phantom,
        "target": target,
        "policy": policy,
        "fidelity": "planar",
        "images": False,
        "steps": steps,
        "episodes": episodes,
        "control_hz": 1.0 / control_period,
        "env_steps_per_s": steps / stepping,
        "real_time_factor": steps * control_period / stepping,
        "policy_us_per_step": 1e6 * deciding / steps,
        "load_s": load_s,
    }


def _policy(env: Any, kind: str, seed: int) -> Policy:
    if kind == "autopilot":
        return AutopilotPolicy(env.physics)
    spec = env.action_spec()
    rng = np.random.default_rng(seed)
    return lambda _: rng.uniform(spec.minimum, spec.maximum)
