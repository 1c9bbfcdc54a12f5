"""Fitting the twin's model to measured tips and shapes: scipy least squares on the
quasi-static model (the estimator's own, `twin.scenario.model.build_model`).

The parameters are those of a scenario's `[model]` section: by default the bending-stiffness
scale (on E, Eq. 6 being linear in it), the dipole-moment scale and the base tilt about world
y (the plant's `base_tilt`, through the one `tilted_mount`); optionally the magnet stack's
offset along the tube and the fibre's twist in its channel. The offset moves the magnets'
weight along the tube, so it acts through gravity alone (a tip moment m·g·δ that no field
scales). The twist is the FBG reconstruction's: fitting it compares the fibre's shapes,
reconstructed from the wavelengths measured in each pose, with the measured tip and shape
points (the paper's registration of the FBG to vision, IV-B-1) — residuals added only then.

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
from twin.model.chain import Chain, Fidelity
from twin.model.mjcf import Configuration
from twin.quasistatic import Field
from twin.scenario.model import ModelParameters, build_model, fibre_reconstruction, model_chain
from twin.sensors import Fibre


@dataclass(frozen=True)
class Key:
    """A fitted `[model]` key: the `ModelParameters` field it sets (SI), its unit in the
    key's name per SI unit, bounds (SI: the scenario's own on the scales) and typical size
    (least squares' x_scale)."""

    field: str
    unit: float
    bounds: tuple[float, float]
    size: float


KEYS = {
    "stiffness_scale": Key("stiffness_scale", 1.0, (0.05, 10.0), 1.0),
    "moment_scale": Key("moment_scale", 1.0, (0.05, 10.0), 1.0),
    "base_tilt_deg": Key("base_tilt", math.degrees(1.0), (-0.5, 0.5), math.radians(1.0)),
    "magnet_offset_mm": Key("magnet_offset", 1e3, (-5e-3, 5e-3), 1e-3),
    "fibre_twist_deg": Key("fibre_twist", math.degrees(1.0), (-math.pi, math.pi), 0.1),
}
# Each row's three tip coordinates come from one bend and so are strongly correlated: two
# rows per fitted key keeps the problem overdetermined in the sense that matters.
MIN_ROWS_PER_KEY = 2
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
    # (n, k + 1, 3) m, the fibre's reconstruction at the measured segments, then the tip:
    # only where the fibre's twist is fitted
    fibre: np.ndarray | None = None

    def tip_errors(self, m: Measurements) -> np.ndarray:
        return np.linalg.norm(self.tips - m.tips, axis=1)

    def fibre_tip_errors(self, m: Measurements) -> np.ndarray | None:
        return None if self.fibre is None else np.linalg.norm(self.fibre[:, -1] - m.tips, axis=1)

    def residual(self, m: Measurements) -> np.ndarray:
        """What the fit minimises: every predicted point minus the measured one (m)."""
        parts = [self.tips - m.tips, self.shapes - m.shapes]
        if self.fibre is not None:
            parts.append(self.fibre - np.concatenate([m.shapes, m.tips[:, None]], axis=1))
        return np.concatenate([part.ravel() for part in parts])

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
    problems: list[str]  # why the fit is not to be trusted (`fit_problems`); empty when it is

    def fibre_tip_errors(self, m: Measurements) -> tuple[np.ndarray, np.ndarray] | None:
        """The fibre's tip errors (n,) before and after, where the twist is fitted."""
        before, after = self.before.fibre_tip_errors(m), self.after.fibre_tip_errors(m)
        return None if before is None or after is None else (before, after)


class Predictor:
    """The model's tips and shapes at given parameters, each row warm-started from its own
    last solution: between evaluations the parameters move a little, so do the shapes, and
    a warm solve takes 1–3 Newton iterations instead of 3–6. With `fibre`, also the fibre's
    shapes reconstructed from the measured wavelengths."""

    def __init__(self, setup: Setup, m: Measurements, fibre: bool = False) -> None:
        self.setup = setup
        self.segments = m.segments
        self.fields: list[Field] = [solver_field(setup.field_map, c) for c in m.currents]
        self.warm: list[np.ndarray | None] = [None] * m.rows
        self.wavelengths = m.wavelengths if fibre else None
        self.fibre = Fibre.from_design(setup.design)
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
            np.array(tips),
            np.array(shapes).reshape(n, len(self.segments), 3),
            np.array(converged),
            None if self.wavelengths is None else self._fibre(chain, parameters, self.wavelengths),
        )

    def _fibre(
        self, chain: Chain, parameters: ModelParameters, wavelengths: np.ndarray
    ) -> np.ndarray:
        """The reconstruction from the base where the model has it, rolled by the twist."""
        r = fibre_reconstruction(self.fibre, chain.length, self.setup.configuration, parameters)
        arcs = np.append(chain.segment_arcs()[self.segments], chain.length)
        return r.positions_at(wavelengths, arcs, r.calibration)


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
    fibre = "fibre_twist_deg" in keys
    if fibre and m.wavelengths is None:
        raise TwinError(
            f"{m.source} has no fibre reading, which fitting fibre_twist_deg needs — add the "
            "gratings' wavelengths of each pose (fbg<k>_core<c>_nm), or leave it out of --fit"
        )
    began = time.perf_counter()
    predictor = Predictor(setup, m, fibre)

    def parameters(x: np.ndarray) -> ModelParameters:
        values = zip(keys, x.tolist(), strict=True)
        return replace(start, **{KEYS[key].field: value for key, value in values})

    def residual(x: np.ndarray) -> np.ndarray:
        return predictor(parameters(x)).residual(m)

    before = predictor(start)
    x0 = np.array([getattr(start, KEYS[key].field) for key in keys])
    low, high = (np.array([KEYS[key].bounds[i] for key in keys]) for i in (0, 1))
    outside = [key for key, x, a, b in zip(keys, x0, low, high, strict=True) if not a < x < b]
    if outside:
        key = outside[0]
        a, b = (bound * KEYS[key].unit for bound in KEYS[key].bounds)
        raise TwinError(
            f"the scenario's [model] {key} = {key_value(start, key):g} is outside the "
            f"calibration's bounds ({a:g}, {b:g}) — start from the design's values"
        )
    solution = least_squares(
        residual,
        x0,
        jac="2-point",
        diff_step=DIFF_STEP,
        bounds=(low, high),
        x_scale=np.array([KEYS[key].size for key in keys]),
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
    correlation = covariance / np.outer(sd, sd)
    return Fit(
        keys=keys,
        start=start,
        parameters=fitted,
        sigma={key: float(s * KEYS[key].unit) for key, s in zip(keys, sd, strict=True)},
        correlation=correlation,
        condition=condition,
        before=before,
        after=after,
        evaluations=predictor.evaluations,
        seconds=time.perf_counter() - began,
        status=str(solution.message),
        problems=fit_problems(keys, fitted, after.tip_errors(m), correlation),
    )


# A fitted model that still misses the measured tips by more than the tube's diameter does
# not explain them: the paper counts errors over 3 mm as the model's failure (IV-D).
MAX_TIP_RMS = 3e-3
MAX_CORRELATION = 0.99


def fit_problems(
    keys: tuple[str, ...],
    fitted: ModelParameters,
    tip_errors: np.ndarray,
    correlation: np.ndarray,
) -> list[str]:
    """Why a fit that ran is not to be trusted, one phrase each; empty when it is."""
    found = []
    for key in keys:
        value, (low, high) = getattr(fitted, KEYS[key].field), KEYS[key].bounds
        if min(value - low, high - value) <= 1e-6 * (high - low):
            bound = (low if value - low < high - value else high) * KEYS[key].unit
            found.append(
                f"{key} stopped at its bound {bound:g}: the measurements (their units, the "
                "coils' polarity) or the scenario's configuration are likely not the rig's"
            )
    rms = float(np.sqrt((tip_errors**2).mean()))
    if rms > MAX_TIP_RMS:
        found.append(
            f"the fitted model still misses the tips by {1e3 * rms:.1f} mm RMS (over "
            f"{1e3 * MAX_TIP_RMS:g} mm, the tube's diameter): it does not explain these "
            "measurements"
        )
    for i, j in zip(*np.triu_indices(len(keys), 1), strict=True):
        if abs(correlation[i, j]) > MAX_CORRELATION:
            found.append(
                f"{keys[i]} and {keys[j]} are correlated {correlation[i, j]:+.3f}: "
                "the measurements barely tell them apart — vary the field more, or fit one"
            )
    return found


def key_value(p: ModelParameters, key: str) -> float:
    """A parameter in its key's unit (scales; degrees; mm)."""
    return float(getattr(p, KEYS[key].field)) * KEYS[key].unit
