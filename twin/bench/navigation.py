"""`twin bench navigation`: how fast navigation rehearsal runs headless, and the dm_env task.

Rows per shipped scenario (`heart_targets`, `artery_horizontal`), fidelity and tip camera
(on: the scenario's own, 200×200 at 20 Hz; off): `real_time_factor` of the whole loop — the
plant among the phantom's walls, FBG, stage sensing, fusion, the autopilot and (on) the
camera's render — over the first `WINDOW_S` simulated seconds (the lift onto the entry and
the insertion through the lumen), best of `ROUNDS`. Goal: ≥ 3× real time, planar, camera
on. The `env` row is the dm_env task's steps per second (planar, image observations off;
goal ≥ 200), measured by `twin.envs.bench` where that package is present.
"""

from __future__ import annotations

import importlib.util
import time
import tomllib
from typing import Any

from twin.bench.timing import emit
from twin.paths import SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.schema import Scenario

SCENARIOS_BENCHED = ("heart_targets", "artery_horizontal")
WINDOW_S = 12.0
ROUNDS = 2


def scenario(name: str, fidelity: str, camera: bool) -> Scenario:
    data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
    data["fidelity"] = fidelity
    data["duration_s"] = WINDOW_S
    if camera:
        data["tip_camera"] = {**data.get("tip_camera", {}), "video": False}
    else:
        data.pop("tip_camera", None)
    return Scenario.model_validate(data)


def real_time_factor(s: Scenario) -> float:
    best = 0.0
    for _ in range(ROUNDS):
        loop = build_loop(s)
        start = time.perf_counter()
        loop.run(WINDOW_S)
        best = max(best, WINDOW_S / (time.perf_counter() - start))
    return best


def run(as_json: bool) -> None:
    rows: list[dict[str, Any]] = []
    for name in SCENARIOS_BENCHED:
        for fidelity in ("planar", "spherical"):
            for camera in (True, False):
                rtf = real_time_factor(scenario(name, fidelity, camera))
                rows.append(
                    {
                        "scenario": name,
                        "fidelity": fidelity,
                        "camera": "on" if camera else "off",
                        "real_time_factor": round(rtf, 2),
                    }
                )
    if importlib.util.find_spec("twin.envs.bench") is not None:
        from twin.envs.bench import env_steps_per_s

        rows.append({"scenario": "env", **env_steps_per_s("heart", "A", 300)})
    emit("navigation", rows, as_json)
