"""The shipped closed-loop scenarios give the numbers pinned before the loop was sped up
(`tools/pin_closed_loop_metrics.py`): run on the pinned fibre registration, positions within
1e-6 mm (1e-9 m) and angles within 1e-6 degrees. The registration itself is compared more
loosely: its twist rate is fixed by the data only to ~1e-4 rad/m (the fit's cost is flat to
round-off there; see the tool), so any change in floating-point order moves it that much."""

from __future__ import annotations

import importlib.util
import json

from twin.paths import REPO

TOLERANCE = 1e-6
REGISTRATION_TOLERANCE = 1e-3  # rad, rad/m, gain


def _pin_tool():
    spec = importlib.util.spec_from_file_location(
        "pin_closed_loop_metrics", REPO / "tools" / "pin_closed_loop_metrics.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_closed_loop_results_are_unchanged() -> None:
    tool = _pin_tool()
    pinned = json.loads(tool.PIN.read_text())
    now = tool.pin_all(pinned["duration_s"], tool.pinned_registrations(pinned))
    diff = tool.gaps(pinned, now)

    def limit(key: str) -> float:
        return REGISTRATION_TOLERANCE if "/fibre_calibration/" in key else TOLERANCE

    moved = {k: v for k, v in diff.items() if not v <= limit(k)}
    assert not moved, moved
