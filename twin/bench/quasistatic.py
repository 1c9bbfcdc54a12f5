"""`twin bench quasistatic`: the equilibrium solve the estimator and controller run every step.

The long tube, spherical fidelity (126 DoF), 3 magnets, in uniform fields:
- cold: from the straight tube; warm: each solve starts from the previous one while the field
  direction walks a 5° cone around the nominal one, about 1° per call (a control step);
- baseline: `scipy.optimize.fsolve` (MINPACK hybrd, finite-difference Jacobian) on the same
  KKT conditions written as a root problem, q − clip(q − ∇U/k, ±limit) = 0 (Eq. 10 where a
  primary is off its stop, "sits on the stop" where it is on one), with the same analytic
  Eq. 10 residual inside; cold from the straight tube and warm from the previous solution.
Goals: warm ≤ 1 ms, cold ≤ 10 ms, ≥ 20× faster than the baseline.

`x_cold`, `x_warm`: how many times faster than the baseline the solve is, cold and warm.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import fsolve

from twin.bench.timing import emit, us_per_call
from twin.design import load_design
from twin.model.chain import Chain, build_chain
from twin.model.mjcf import Configuration
from twin.quasistatic import Field, QuasiStaticModel, uniform_field

CONE = np.radians(5.0)
WARM_STEPS = 30  # calls per lap of the cone: ≈ 1° between successive fields


@dataclass(frozen=True)
class Case:
    name: str
    configuration: Configuration
    field_T: float
    elevation_deg: float  # from the tube axis, towards the tube's +z
    azimuth_deg: float  # about the tube axis, from +z towards +y


CASES = (
    Case("horizontal, many on stops", "horizontal", 25e-3, 60.0, 45.0),
    Case("horizontal, fewest on stops", "horizontal", 25e-3, 15.0, 180.0),
    Case("vertical, none on stops", "vertical", 10e-3, 20.0, 30.0),
)


def run(as_json: bool) -> None:
    chain = build_chain(load_design("long"), magnet_count=3)
    rows = [_bench(chain, case) for case in CASES]
    emit("quasi-static equilibrium, long tube, spherical (126 DoF), 3 magnets", rows, as_json)


def _bench(chain: Chain, case: Case) -> dict[str, object]:
    model = QuasiStaticModel(chain, "spherical", case.configuration)
    nominal = model.kin.base_rotation @ _direction(case.elevation_deg, case.azimuth_deg)
    field = uniform_field(case.field_T * nominal)
    warm_fields = _cone(case.field_T, nominal)

    model.reset()
    cold = model.solve(field)
    if not cold.converged:
        raise RuntimeError(f"{case.name}: the cold solve did not converge")

    def cold_solve() -> None:
        model.reset()
        model.solve(field)

    cold_us = us_per_call(cold_solve)

    model.solve(warm_fields[-1])
    warm_iterations: list[int] = []
    cycle = itertools.cycle(warm_fields)
    warm_us = us_per_call(lambda: warm_iterations.append(model.solve(next(cycle)).iterations))

    residual = _kkt_root(model, field)
    baseline = fsolve(residual, np.zeros(model.n_dof), xtol=1e-12)
    baseline_us = us_per_call(lambda: fsolve(residual, np.zeros(model.n_dof), xtol=1e-12), 1.0)
    previous = model.solve(warm_fields[0], q0=cold.q).q
    near = _kkt_root(model, warm_fields[1])
    baseline_warm_us = us_per_call(lambda: fsolve(near, previous, xtol=1e-12), 1.0)
    return {
        "case": case.name,
        "B_mT": case.field_T * 1e3,
        "on_stops": f"{int(np.abs(cold.on_stop).sum())}/{len(cold.on_stop)}",
        "cold_us": cold_us,
        "cold_iter": cold.iterations,
        "warm_us": warm_us,
        "warm_iter": float(np.mean(warm_iterations)),
        "fsolve_cold_us": baseline_us,
        "fsolve_warm_us": baseline_warm_us,
        "x_cold": baseline_us / cold_us,
        "x_warm": baseline_warm_us / warm_us,
        "fsolve_dq_rad": float(np.abs(baseline - cold.q).max()),
    }


def _direction(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector in the tube's base frame, `elevation` away from its x axis."""
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    return np.array([np.cos(e), np.sin(e) * np.sin(a), np.sin(e) * np.cos(a)])


def _cone(magnitude: float, axis: np.ndarray) -> list[Field]:
    side = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    up = np.cross(axis, side)
    fields = []
    for phi in np.linspace(0, 2 * np.pi, WARM_STEPS, endpoint=False):
        d = axis + np.tan(CONE) * (np.cos(phi) * side + np.sin(phi) * up)
        fields.append(uniform_field(magnitude * d / np.linalg.norm(d)))
    return fields


def _kkt_root(model: QuasiStaticModel, field: Field) -> Callable[[np.ndarray], np.ndarray]:
    k = model.kin.stiffness
    limit = model.kin.limit
    return lambda q: q - np.clip(q - model.gradient(q, field) / k, -limit, limit)
