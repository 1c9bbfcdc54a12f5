"""Pin the shipped closed-loop scenarios' headline numbers, so that a speed-up can show it
changed no result: `tests/test_closed_loop_pin.py` re-runs them and compares.

Each scenario is built as the CLI builds it (the fibre calibrated on open-loop shapes, the
plant on the Biot–Savart truth) and run for `DURATION` s, shorter than the shipped duration
to keep the test quick. Positions are in mm, angles in degrees.

The fibre's registration to vision (a least-squares fit of twist offset, twist rate and
curvature gain) is pinned, but the loop can be run on the pinned registration instead of
its own: the twist rate is so weakly determined that the fit's cost is flat to round-off
over ~1e-4 rad/m of it — a 1e-16 relative change in the wavelengths moves it by 4e-5 rad/m,
and the loop's tips by ~1e-8 m. Run on the pinned registration, the loop itself is compared.

    python tools/pin_closed_loop_metrics.py          # rewrite tests/data/closed_loop_pin.json
    python tools/pin_closed_loop_metrics.py --check  # compare with it, print the worst gap
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from twin.paths import REPO, SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.metrics import closed_loop_metrics
from twin.scenario.schema import load_scenario
from twin.sensors import Calibration

DURATION = 3.0  # s simulated per scenario
PIN = REPO / "tests" / "data" / "closed_loop_pin.json"
MM = 1e3


def headline(
    path: Path, duration: float = DURATION, registration: list[float] | None = None
) -> dict[str, Any]:
    """The numbers pinned for one scenario; with `registration`, the loop runs on that fibre
    registration instead of its own (which is still reported)."""
    scenario = load_scenario(path)
    loop = build_loop(scenario)
    calibration = loop.estimator.reconstruction.calibration
    if registration is not None:
        loop.estimator.reconstruction = replace(
            loop.estimator.reconstruction, calibration=Calibration(*registration)
        )
    loop.run(duration)
    last = loop.samples[-1]
    sources = last.estimate.sources

    def mm(v: np.ndarray) -> list[float]:
        return [float(x) * MM for x in v]

    return {
        "samples": len(loop.samples),
        "fibre_calibration": [
            calibration.twist_offset,
            calibration.twist_rate,
            calibration.curvature_gain,
        ],
        "final_tip_mm": {
            "truth": mm(last.truth.tip_position),
            "fused": mm(last.estimate.tip_position),
            "model": mm(sources["model"].tip_position),
            "fbg": mm(sources["fbg"].tip_position),
        },
        "final_currents_A": [float(x) for x in last.command.currents],
        "metrics": closed_loop_metrics(loop.samples, scenario),
    }


def pin_all(
    duration: float = DURATION, registrations: dict[str, list[float]] | None = None
) -> dict[str, Any]:
    """Every closed-loop scenario's numbers; `registrations` by scenario name, as `headline`."""
    paths = sorted(SCENARIOS.glob("closed_*.toml"))
    r = registrations or {}
    return {
        "duration_s": duration,
        "scenarios": {p.stem: headline(p, duration, r.get(p.stem)) for p in paths},
    }


def pinned_registrations(pinned: dict[str, Any]) -> dict[str, list[float]]:
    return {k: v["fibre_calibration"] for k, v in pinned["scenarios"].items()}


def flatten(value: Any, prefix: str = "") -> dict[str, float]:
    """Every number in a nested dict/list, keyed by its path."""
    if isinstance(value, list):
        value = dict(enumerate(value))
    if not isinstance(value, dict):
        return {prefix: float(value)}
    out: dict[str, float] = {}
    for key, item in value.items():
        out |= flatten(item, f"{prefix}/{key}")
    return out


def gaps(pinned: dict[str, Any], now: dict[str, Any]) -> dict[str, float]:
    """|now − pinned| per number (NaN where both are NaN counts as 0)."""
    a, b = flatten(pinned), flatten(now)
    assert a.keys() == b.keys(), sorted(a.keys() ^ b.keys())
    return {k: 0.0 if np.isnan(a[k]) and np.isnan(b[k]) else abs(a[k] - b[k]) for k in a}


def main() -> None:
    if "--check" in sys.argv:
        pinned = json.loads(PIN.read_text())
        diff = gaps(pinned, pin_all(pinned["duration_s"], pinned_registrations(pinned)))
        for key in sorted(diff, key=diff.get, reverse=True)[:12]:
            print(f"{diff[key]:.3g}  {key}")
        return
    now = pin_all()
    PIN.parent.mkdir(parents=True, exist_ok=True)
    PIN.write_text(json.dumps(now, indent=1) + "\n")
    print(f"wrote {PIN}")


if __name__ == "__main__":
    main()
