"""`twin bench sweep`: one 16-run sweep (stiffness × integral gain of an 8 s closed-loop line)
run serially in this process, on the local pool with 2 workers and on a local Ray with 2 CPUs.

    wall_s              the backend's start, the 16 runs (each writing its folder and then
                        the table) and the backend's shutdown; the checks before a sweep and
                        its summary are the same on every backend and left out
    runs_per_min        runs / wall_s
    speedup_vs_serial   serial wall_s / this wall_s (goal: the pool ≥ 1.7× on 2 cores)
    overhead_per_run_s  (wall_s − the pool's wall_s) / runs: for Ray, its cost per run beyond
                        the pool's, its start included (goal ≤ 0.5 s); null for serial
    load_1min           the machine's load average as the backend started: other work on
                        the cores slows the parallel backends most

The pool's and Ray's workers start cold (imports, numba's cached kernels: about 2 s, once per
worker); the serial runs share this process, warmed by the checks, so the baseline is the
strictest one (a loop of `twin run` would start a process per run).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any

from twin.bench.timing import emit
from twin.errors import TwinError
from twin.sweep.backends import Backend, Serial, open_backend
from twin.sweep.run import run_plan
from twin.sweep.spec import load_plan

WORKERS = 2
SWEEP = """
scenario = "closed_line_rig_6Hz.toml"
[grid]
mismatch.stiffness_scale = [0.9, 1.0, 1.15, 1.3]
control.ki_Nm_per_rad_s2 = [1e-4, 2e-4, 3e-4, 4e-4]
duration_s = [8]
control.settle_s = [2]
sensors.vision = ["ideal"]        # the rendered rig's cameras would dominate the run
sensors.calibrate_fbg = [false]   # the fibre's calibration is 30 s simulated per run
"""


def run(as_json: bool) -> None:
    with tempfile.TemporaryDirectory(prefix="twin-bench-sweep-") as folder:
        path = Path(folder) / "bench.toml"
        path.write_text(SWEEP)
        plan = load_plan(path)
        backends: dict[str, contextlib.AbstractContextManager[Backend]] = {
            "serial": contextlib.nullcontext(Serial()),
            "pool": open_backend("local", WORKERS, None),
            "ray": open_backend("ray", WORKERS, None),
        }
        walls: dict[str, float] = {}
        loads: dict[str, float] = {}
        for name, backend in backends.items():
            loads[name] = os.getloadavg()[0]
            outcome = run_plan(plan, Path(folder) / name, backend, progress=False)
            failed = [row["run"] for row in outcome.rows if row["status"] != "ok"]
            if failed:
                raise TwinError(
                    f"bench sweep: runs failed on {name}: {', '.join(map(str, failed))}"
                )
            walls[name] = outcome.running_s
    runs = len(plan.runs)
    rows: list[dict[str, Any]] = [
        {
            "backend": name,
            "runs": runs,
            "wall_s": wall,
            "runs_per_min": 60 * runs / wall,
            "speedup_vs_serial": walls["serial"] / wall,
            # beyond the pool's: for the pool itself 0, for the serial baseline no overhead
            "overhead_per_run_s": None if name == "serial" else (wall - walls["pool"]) / runs,
            "load_1min": loads[name],
        }
        for name, wall in walls.items()
    ]
    emit(f"sweep ({runs} closed-loop runs of 8 s, {WORKERS} workers)", rows, as_json)
