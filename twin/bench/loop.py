"""`twin bench loop`: the closed loop's real-time factor at 6.5 Hz and 100 Hz control, and
the cost of one fusion update (model solve + FBG reconstruction + Kalman) and one control
update (PI + field + inverse map), measured on a settled closed-loop run."""

from __future__ import annotations

import time

from twin.bench.timing import emit, us_per_call
from twin.paths import SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.schema import load_scenario

SIMULATED = 10.0  # s of each closed-loop scenario


def run(as_json: bool) -> None:
    rows = []
    for name in ("closed_line_rig_6Hz", "closed_line_rig_100Hz"):
        scenario = load_scenario(SCENARIOS / f"{name}.toml")
        loop = build_loop(scenario)
        start = time.perf_counter()
        loop.run(SIMULATED)
        wall = time.perf_counter() - start
        last = loop.samples[-1]
        state, measurements = loop.plant.state(), last.measurements
        fusion_us = us_per_call(
            lambda lp=loop, m=measurements, s=state: lp.estimator.update(s.time, m, s.currents)
        )
        control_us = us_per_call(
            lambda lp=loop, e=last.estimate, t=state.time: lp.controller.update(t, e)
        )
        rows.append(
            {
                "scenario": name,
                "control_hz": scenario.rates.control_hz,
                "fidelity": scenario.fidelity,
                "real_time_factor": SIMULATED / wall,
                "fusion_update_us": fusion_us,
                "control_update_us": control_us,
            }
        )
    emit("closed loop (spherical long tube, rig-like)", rows, as_json)
