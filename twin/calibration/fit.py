"""Fitting the twin's model to measured tips and shapes: scipy least squares on the
quasi-static model (the estimator's own, `twin.scenario.model.build_model`).

The parameters are those of a scenario's `[model]` section: the bending-stiffness scale (on
E, Eq. 6 being linear in it), the dipole-moment scale and the base tilt about world y (the
plant's `base_tilt`, through the one `tilted_mount`). The magnet offset and the fibre twist
are not fitted: the first would need the chain's magnet stack rebuilt per evaluation for a
sub-millimetre effect that the tilt and stiffness largely absorb, the second is the FBG
reconstruction's, which the tip and shape residuals here do not see.

Why the parameters separate: under a uniform field alone only μ/k shapes the tube (the
torque balance k·θ = μ × B), so the stiffness and moment scales are told apart by gravity,
whose load does not scale with μ. Fields of several magnitudes and directions, bending the
tube well away from its rest shape, give gravity a lever that changes with the shape; the
condition of the (normalised) normal matrix is reported so a poor field set shows up.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from twin.calibration.measurements import Measurements
from twin.design import Design
from twin.errors import TwinError
from twin.estimator.model import solver_field
from twin.field import FieldSource
from twin.model.chain import Fidelity
from twin.model.mjcf import Configuration
from twin.quasistatic import Field
from twin.scenario.model import ModelParameters, build_model, model_chain

KEYS = ("stiffness_scale", "moment_scale", "base_tilt_deg")
# Each row's three tip coordinates come from one bend and so are strongly correlated: two
# rows per fitted key keeps the problem overdetermined in the sense that matters.
MIN_ROWS_PER_KEY = 2
# Bounds in fit units (scales; the tilt in rad): the scenario's own bounds on the scales.
BOUNDS = {
    "stiffness_scale": (0.05, 10.0),
    "moment_scale": (0.05, 10.0),
    "base_tilt_deg": (-0.5, 0.5),
}
# Typical sizes in fit units (least squares' x_scale): a scale of order 1, a tilt of ~1°.
SIZES = {"stiffness_scale": 1.0, "moment_scale": 1.0, "base_tilt_deg": math.radians(1.0)}
# Relative finite-difference step: far above the solver's tolerance (1e-10 rad on the KKT
# residual, ~1e-11 m at the tip), far below the parameters' uncertainty.
DIFF_STEP = 1e-5
MAX_CONDITION = 1e10  # of the normalised normal matrix: beyond it a key is not identified


@dataclass(frozen=True)
class Setup:
    """The tube and field the model is built on: a scenario's, without its plant."""

    design: Design
    magnets: int
    fidelity: Fidelity
    configuration: Configuration
    field_map: FieldSource


@dataclass(frozen=True)
class Prediction:
    tips: np.ndarray  # (n, 3) m
    shapes: np.ndarray  # (n, k, 3) m, at the measured segments
    converged: np.ndarray  # (n,) bool

    def tip_errors(self, m: Measurements) -> np.ndarray:
        return np.linalg.norm(self.tips - m.tips, axis=1)

    def shape_errors(self, m: Measurements) -> np.ndarray:
        """(n,) mean distance over the measured segment ends (the paper's Δd); NaN if none."""
        if not len(m.segments):
            return np.full(m.rows, np.nan)
        return np.linalg.norm(self.shapes - m.shapes, axis=2).mean(axis=1)


@dataclass(frozen=True)
class Fit:
    keys: tuple[str, ...]
    start: ModelParameters
    parameters: ModelParameters
    sigma: dict[str, float]  # 1σ in the keys' units (scales; degrees)
    correlation: np.ndarray  # (p, p)
    condition: float  # of the column-normalised JᵀJ
    before: Prediction
    after: Prediction
    evaluations: int
    seconds: float
    status: str  # least squares' message


class Predictor:
    """The model's tips and shapes at given parameters, each row warm-started from its own
    last solution: between evaluations the parameters move a little, so do the shapes, and
    a warm solve takes 1–3 Newton iterations instead of 3–6."""

    def __init__(self, setup: Setup, m: Measurements) -> None:
        self.setup = setup
        self.segments = m.segments
        self.fields: list[Field] = [solver_field(setup.field_map, c) for c in m.currents]
        self.warm: list[np.ndarray | None] = [None] * m.rows
        self.evaluations = 0

    def __call__(self, parameters: ModelParameters) -> Prediction:
        s = self.setup
        chain = model_chain(s.design, s.magnets, parameters)
        model = build_model(chain, s.fidelity, s.configuration, parameters)
        tips, shapes, converged = [], [], []
        for row, field in enumerate(self.fields):
            result = model.solve(field, q0=self.warm[row])
            self.warm[row] = result.q
            tips.append(result.tip_position)
            shapes.append(result.segment_positions[self.segments])
            converged.append(result.converged)
        self.evaluations += 1
        n = len(self.fields)
        return Prediction(
            np.array(tips), np.array(shapes).reshape(n, len(self.segments), 3), np.array(converged)
        )


def check_keys(keys: tuple[str, ...], rows: int, source: str) -> None:
    if not keys:
        raise TwinError(f"--fit names no key — use some of {', '.join(KEYS)}")
    for key in keys:
        if key not in KEYS:
            raise TwinError(f"--fit: unknown key '{key}' — use some of {', '.join(KEYS)}")
    if len(set(keys)) != len(keys):
        raise TwinError("--fit names a key twice — name each once")
    needed = MIN_ROWS_PER_KEY * len(keys)
    if rows < needed:
        raise TwinError(
            f"{source} has {rows} rows, too few to fit {len(keys)} keys ({', '.join(keys)}): "
            f"measure at least {needed} held fields ({MIN_ROWS_PER_KEY} per key), or fit fewer"
        )


def calibrate(setup: Setup, m: Measurements, start: ModelParameters, keys: tuple[str, ...]) -> Fit:
    """Least-squares fit of `keys` from `start` (the keys not fitted stay at `start`)."""
    check_keys(keys, m.rows, str(m.source))
    began = time.perf_counter()
    predictor = Predictor(setup, m)

    def parameters(x: np.ndarray) -> ModelParameters:
        values = dict(zip(keys, x.tolist(), strict=True))
        if "base_tilt_deg" in values:
            values["base_tilt"] = values.pop("base_tilt_deg")
        return replace(start, **values)

    def residual(x: np.ndarray) -> np.ndarray:
        p = predictor(parameters(x))
        return np.concatenate([(p.tips - m.tips).ravel(), (p.shapes - m.shapes).ravel()])

    before = predictor(start)
    x0 = np.array([_value(start, key) for key in keys])
    low, high = (np.array([BOUNDS[key][i] for key in keys]) for i in (0, 1))
    if np.any(x0 <= low) or np.any(x0 >= high):
        raise TwinError(
            f"the scenario's [model] start {dict(zip(keys, x0.tolist(), strict=True))} is "
            "outside the calibration's bounds — start from the design's values"
        )
    solution = least_squares(
        residual,
        x0,
        jac="2-point",
        diff_step=DIFF_STEP,
        bounds=(low, high),
        x_scale=np.array([SIZES[key] for key in keys]),
        method="trf",
    )
    J = solution.jac
    dof = J.shape[0] - J.shape[1]
    normal = J.T @ J
    norms = np.sqrt(np.diag(normal))
    if not np.all(norms > 0):
        flat = keys[int(np.argmin(norms))]
        raise TwinError(
            f"the measurements do not depend on {flat} — measure under fields that bend the "
            "tube, or leave it out of --fit"
        )
    normalised = normal / np.outer(norms, norms)
    condition = float(np.linalg.cond(normalised))
    if not condition < MAX_CONDITION:
        raise TwinError(
            f"the measurements cannot tell {', '.join(keys)} apart (condition {condition:.2g}) "
            "— vary the field's magnitude and direction, or fit fewer keys"
        )
    variance = 2 * solution.cost / dof
    covariance = variance * np.linalg.inv(normal)
    sd = np.sqrt(np.diag(covariance))
    fitted = parameters(solution.x)
    after = predictor(fitted)
    units = [math.degrees(1.0) if key == "base_tilt_deg" else 1.0 for key in keys]
    return Fit(
        keys=keys,
        start=start,
        parameters=fitted,
        sigma={key: float(s * u) for key, s, u in zip(keys, sd, units, strict=True)},
        correlation=covariance / np.outer(sd, sd),
        condition=condition,
        before=before,
        after=after,
        evaluations=predictor.evaluations,
        seconds=time.perf_counter() - began,
        status=str(solution.message),
    )


def _value(p: ModelParameters, key: str) -> float:
    return p.base_tilt if key == "base_tilt_deg" else float(getattr(p, key))


def key_value(p: ModelParameters, key: str) -> float:
    """A parameter in its key's unit (scales; degrees)."""
    return math.degrees(p.base_tilt) if key == "base_tilt_deg" else float(getattr(p, key))
