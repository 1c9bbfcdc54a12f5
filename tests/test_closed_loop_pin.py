"""The shipped closed-loop scenarios give the numbers pinned before the loop was sped up
(`tools/pin_closed_loop_metrics.py`): positions within 1e-6 mm (1e-9 m), angles within
1e-6 degrees, the fibre's calibration within 1e-6."""

from __future__ import annotations

import importlib.util
import json

from twin.paths import REPO

TOLERANCE = 1e-6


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
    now = tool.pin_all(pinned["duration_s"])
    diff = tool.gaps(pinned, now)
    moved = {k: v for k, v in diff.items() if not v <= TOLERANCE}
    assert not moved, moved
