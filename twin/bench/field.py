"""`twin bench field`: the fitted field model against the Biot–Savart truth it replaces.

Times B + ∂B/∂p at one point (what the plant asks each physics step, per magnet batch), at
10⁵ points in one batch, and one inverse (Eq. 11) at one point, for both models.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from twin.bench.timing import emit, us_per_call
from twin.field import (
    BiotSavartField,
    FieldSource,
    currents_for_field,
    load_calibration,
    load_coils,
)

BATCH = 100_000


def run(as_json: bool) -> None:
    coils = load_coils()
    fitted = load_calibration()
    truth = BiotSavartField(coils)
    rng = np.random.default_rng(0)
    point = np.array([[0.012, -0.007, 0.004]])  # near the centre, where the tip works
    batch = point + 0.02 * rng.standard_normal((BATCH, 3))
    currents = np.array([12.0, -6.0, 3.0])
    wanted = np.array([0.010, 0.004, -0.006])  # 12 mT, inside the limits
    limits = coils.current_limits
    cases: list[tuple[str, int, Callable[[FieldSource], object]]] = [
        ("B + dB/dp, 1 point", 1, lambda m: m.field_and_gradient(point, currents)),
        (f"B + dB/dp, {BATCH:g} points", BATCH, lambda m: m.field_and_gradient(batch, currents)),
        ("inverse, 1 point", 1, lambda m: currents_for_field(m, wanted, point[0], limits)),
    ]
    rows = []
    for name, points, call in cases:
        fast = us_per_call(partial(call, fitted))
        if points > 1:  # the truth takes seconds here: time it once, after one warm-up call
            slow = us_per_call(partial(call, truth), min_seconds=0.0, repeats=1)
        else:
            slow = us_per_call(partial(call, truth))
        rows.append(
            {
                "case": name,
                "fitted_us": fast,
                "truth_us": slow,
                "fitted_us_per_point": fast / points,
                "speedup": slow / fast,
            }
        )
    emit(f"field model (degree {fitted.degree}) vs Biot-Savart truth, µs per call", rows, as_json)
