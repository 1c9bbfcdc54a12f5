"""Quasi-static equilibrium of the tube under gravity and a magnetic field, with motion limits.

Eq. 9–10 (τ = Jᵀ W, with gravity on every link and the magnetic wrench on the tip magnets)
are the stationarity conditions of the total potential energy

    U(q) = ½ Σ k_d q_d² − Σ_b m_b g·p_b − Σ_k μ_k·B(p_k),

and with the flexures' built-in stops the well-posed problem is min U subject to
|q_primary| ≤ θ_i^max, whose KKT conditions are Eq. 10 plus the stop reactions.

Algorithm: projected Newton (Bertsekas 1982) on the box, with the analytic Hessian. Why:
the primary stiffness (2.4e-3 N·m/rad) is of the order of the geometric stiffness of gravity
and field, and 280× below the auxiliary one, so the problem is badly scaled and strongly
nonlinear. Measured on the three `twin bench quasistatic` cases (126 DoF, cold start,
with the earlier numpy gradient at ~120 µs per evaluation): L-BFGS-B with the analytic
gradient needed 47–151 evaluations (16–47 ms), and still 13–67 (5–24 ms) with the
coordinates scaled by √k; fsolve on the KKT residual with a finite-difference Jacobian ~140
evaluations (~20 ms). Newton converges in 3–6 iterations from the straight tube and 1–3
warm, each one O(n) gradient and one O(n) factorisation of the Hessian (~10 µs; a dense
≤126×126 Cholesky took ~50 µs): on a serial chain the Hessian is diagonal plus rank 6
above the diagonal (semi-separable), and so is its LDLᵀ factor, which one compiled sweep
along the chain computes (`_factorise`). The dense Hessian is built only where that sweep
meets a non-positive pivot. The active set changes freely through the projection, so one
iteration can put dozens of joints on their stops. Where the load makes the tube unstable
(the Hessian is indefinite) the step also follows the most negative curvature, so the
solver does not stall on a saddle.

The Hessian is exact for any field whose gradient is constant over the magnets (uniform,
linear); for a general coil field the term with the field's second derivative, which the
`field` callable does not provide, is left out. That only affects the rate of convergence:
the gradient — and so the KKT test that decides convergence — is exact.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from scipy.linalg import eigh
from scipy.linalg.lapack import dpotrf, dpotrs

from twin.errors import TwinError
from twin.model.chain import Chain, Fidelity
from twin.model.mjcf import Configuration
from twin.quasistatic.fields import PolynomialField
from twin.quasistatic.kernels import NO_DESCENT, RANK, kernels
from twin.quasistatic.kinematics import (
    Frames,
    Kinematics,
    build_kinematics,
)

# field(points (n, 3)) -> (B (n, 3) in T, dBdp (n, 3, 3) in T/m with dBdp[k, i, j] = ∂B_i/∂p_j)
Field = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s², world -z, as in the MuJoCo model
TOLERANCE = 1e-10  # rad: largest projected-gradient step g/k allowed at a solution
MAX_ITERATIONS = 100  # a cold start takes 3–6, a warm one 1–3
ARMIJO = 1e-4  # sufficient-decrease fraction of the line search
MIN_STEP = 1e-6  # the line search gives up below this fraction of the Newton step
ENERGY_ROUNDING = 1e-13  # relative slack for rounding in U when comparing energies


@dataclass(frozen=True)
class Equilibrium:
    """One solve: the shape and whether it is a KKT point of the limited energy."""

    q: np.ndarray  # (n,) generalised coordinates, MuJoCo qpos order
    joint_positions: np.ndarray  # (2N, 3) joint points r_j, m
    segment_positions: np.ndarray  # (N, 3) segment end points (Δd averages over these)
    tip_position: np.ndarray  # (3,) tube tip, arc L
    tip_rotation: np.ndarray  # (3, 3) orientation of the last link (x along the tube)
    magnet_positions: np.ndarray  # (M, 3)
    on_stop: np.ndarray  # (2N,) int: +1 / -1 primary on its upper / lower stop, 0 free
    converged: bool
    iterations: int
    kkt_residual: float  # rad, max |q - clip(q - g/k)| over the coordinates
    energy: float  # J


class _State(NamedTuple):
    """Everything known at one configuration after one FK and one field evaluation (a tuple:
    one is built per trial point, where a frozen dataclass costs ~1 µs more)."""

    q: np.ndarray
    frames: Frames
    moment: np.ndarray  # (3,) dipole μ of each magnet (all ride on the last link), A·m²
    B: np.ndarray  # (M, 3)
    dBdp: np.ndarray  # (M, 3, 3)
    energy: float
    gradient: np.ndarray  # (n,) ∂U/∂q
    lever: np.ndarray  # (2N, 3, 3) A_j = Σ_distal (p_b − r_j)⊗F_b
    torque: np.ndarray  # (3,) T = Σ_k μ_k × B_k


class QuasiStaticModel:
    """The paper's quasi-static model (III-A, App. A) of one tube, mounted as in the twin.

    `solve` is warm-started from the previous solution (the straight tube at first) because
    the estimator and controller call it every control step with a slowly changing field;
    from the second solve on, from the linear extrapolation of the last two solutions (in the
    100 Hz closed loop it cut the solves that need a third Newton iteration from 45% to 20%;
    the projection onto the stops keeps the start feasible, and the convergence test is the
    same, so the result moves only within the tolerance).
    """

    def __init__(
        self,
        chain: Chain,
        fidelity: Fidelity = "spherical",
        configuration: Configuration = "vertical",
        *,
        moment_scale: float = 1.0,
        base_tilt: float = 0.0,
        gravity: np.ndarray = GRAVITY,
        tolerance: float = TOLERANCE,
        max_iterations: int = MAX_ITERATIONS,
    ) -> None:
        self.kin: Kinematics = build_kinematics(chain, fidelity, configuration, base_tilt)
        self._mounted = self.kin  # the base at the stage's zero
        self.base_offset = 0.0  # m along the base axis (`move_base`)
        self.moment_scale = moment_scale
        self.gravity = np.asarray(gravity, dtype=float)
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        kin = self.kin
        self._link_weight = kin.link_mass[1:, None] * self.gravity  # link 0 never moves
        self._magnet_weight = kin.magnet_mass * self.gravity
        self._moment = moment_scale * kin.dipole_moment
        self._bound = kin.limit  # inf where a coordinate has no stop
        self._stop_scale = float(kin.limit[kin.primary].min())
        self._all = np.arange(kin.n_dof)
        self._primary = np.flatnonzero(kin.primary)
        self._primary_limit = kin.limit[self._primary]
        self._warm = np.zeros(kin.n_dof)
        self._solved = False  # whether `_warm` is a solution (not the straight tube, not q0)
        self._previous: np.ndarray | None = None  # the solution before `_warm`, if any
        # (free indices, then p, d, right of the LDLᵀ of their Hessian) from the last step.
        self._factor: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def n_dof(self) -> int:
        return self.kin.n_dof

    def reset(self) -> None:
        """Forget the warm start: the next solve starts from the straight tube."""
        self._warm = np.zeros(self.n_dof)
        self._solved = False
        self._previous = None
        self._factor = None

    def move_base(self, offset: float) -> None:
        """Put the base `offset` (m) along its own axis from where it is mounted: the
        insertion stage moves it so (the shape translates, the field at the magnets
        changes). The warm start stays valid: the joint angles do not depend on it."""
        if offset != self.base_offset:
            mounted = self._mounted
            position = mounted.base_position + offset * mounted.base_rotation[:, 0]
            self.kin = replace(mounted, base_position=position)
            self.base_offset = offset

    # --- energy and its derivatives -------------------------------------------------------

    def energy(self, q: np.ndarray, field: Field) -> float:
        """U(q): elastic, gravitational and magnetic potential energy, J."""
        return self._state(np.asarray(q, dtype=float), field).energy

    def gradient(self, q: np.ndarray, field: Field) -> np.ndarray:
        """∂U/∂q = τ − Jᵀ W (Eq. 10 residual): elastic torque less the load's joint torque."""
        return self._state(np.asarray(q, dtype=float), field).gradient

    def hessian(self, q: np.ndarray, field: Field) -> np.ndarray:
        """∂²U/∂q² (exact where ∂B/∂p is constant over the magnets)."""
        upper = np.triu(self._hessian(self._state(np.asarray(q, dtype=float), field), self._all))
        return upper + np.triu(upper, 1).T

    def _state(self, q: np.ndarray, field: Field) -> _State:
        """FK, the field at the magnets, then U, ∂U/∂q and the distal loads in one sweep.

        The sweep is the O(n) backward accumulation of the distal load at every joint: each
        joint carries the net force S_F and moment of everything beyond it; a hinge of axis
        ω through r_j feels ω·[(S_M − r_j × S_F)], S_M the moment about the origin. The
        magnet force is f = ∇(μ·B) = (∂B/∂p)ᵀμ (= (μ·∇)B when curl-free), the exact
        derivative of the energy, and the magnet torque is μ × B.
        """
        kin = self.kin
        compiled = kernels()
        if type(field) is PolynomialField:  # the whole iterate in one compiled call
            return _evaluated(q, compiled.evaluate(q, *kin.frame_arrays, *self._loads(field)))
        rotation, origin, axis, com, magnet = compiled.frames(q, *kin.frame_arrays)
        frames = Frames(rotation, origin[1:], axis, com, magnet, rotation[-1, :, 0])
        B, dBdp = _evaluate_field(field, magnet)
        moment = self._moment * frames.magnet_axis
        energy, gradient, lever, torque = compiled.load(
            q,
            kin.stiffness,
            kin.dof_joint,
            axis,
            frames.joint,
            com,
            magnet,
            self._link_weight,
            self._magnet_weight,
            moment,
            B,
            dBdp,
        )
        return _State(q, frames, moment, B, dBdp, energy, gradient, lever, torque)

    def _hessian(self, s: _State, free: np.ndarray) -> np.ndarray:
        """The upper triangle of ∂²U/∂q² on the coordinates `free`, from rank-3 blocks.

        A rotation q_a turns everything distal of it about (ω_a, r_a). For a ≤ d (a proximal
        or earlier in the same joint), with d at joint j:
          H_ad = k_d δ_ad + ω_a·(W_d − V_d) + W_a·ω_d,
          V_d = (A_j − tr A_j + D − tr D − [T]×)·ω_d,  A_j = Σ_distal (p_b − r_j)⊗F_b,
          D = Σ_k B_k⊗μ_k,  T = Σ_k μ_k × B_k,
          W_d = Σ_k [μ_k]× G_k [p_k − r_j]×·ω_d,  G_k = ∂B/∂p at magnet k.
        V comes from the lever arms and μ turning in a fixed load, W from the field seen by
        the moved magnets (exact when G is constant; ∂G/∂p is not available).
        Only that triangle is filled: the eigensolver reads no other.
        """
        left, right = self._factorise(s, free)[:2]
        return kernels().hessian(self.kin.stiffness[free], left, right)

    def _factorise(
        self, s: _State, free: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """The Hessian's generators on `free` and its O(m) LDLᵀ (`kernels._factor_kernel`).

        H_ad = k_d δ_ad + left_a·right_d for a ≤ d: H is semi-separable (diagonal plus rank
        6 above it), so it factors and solves in O(m) instead of a dense Cholesky's O(m³).
        """
        frames = s.frames
        return kernels().factor(
            free,
            self.kin.stiffness,
            self.kin.dof_joint,
            frames.axis,
            frames.joint,
            frames.magnet,
            s.moment,
            s.B,
            s.dBdp,
            s.lever,
            s.torque,
        )

    # --- the solver ------------------------------------------------------------------------

    def solve(self, field: Field, q0: np.ndarray | None = None) -> Equilibrium:
        """Minimise U on the box of primary stops, from q0 or else the previous solution."""
        kin = self.kin
        if q0 is None:
            start = self._warm
            if self._previous is not None:  # the field moves smoothly: so does the shape
                start = 2 * self._warm - self._previous
        else:
            start = np.asarray(q0, dtype=float)
        if start.shape != (kin.n_dof,):
            raise TwinError(f"q0 has shape {start.shape}; this model has {kin.n_dof} coordinates")
        if q0 is not None:
            self._factor = None  # the stored Hessian belongs to the previous solution
        start = np.clip(start, -self._bound, self._bound)
        descending, iterations = True, 0
        if type(field) is PolynomialField:
            state, iterations, descending = self._compiled_newton(start, field)
        else:
            state = self._state(start, field)
        while True:
            residual = self._kkt_residual(state.q, state.gradient)
            converged = residual <= self.tolerance
            if converged or iterations == self.max_iterations or not descending:
                break
            step = self._newton_step(state, residual, iterations)
            accepted = self._line_search(state, step, field)
            if accepted is None:  # no descent left along the step: report, do not hide
                break
            state = accepted
            iterations += 1
        # Even an unconverged iterate is feasible and lower in energy than the start.
        self._previous = self._warm if q0 is None and self._solved else None
        self._warm = state.q
        self._solved = True
        return self._result(state, converged, iterations, residual)

    def _loads(self, field: PolynomialField) -> tuple:
        """The compiled evaluation's arguments after the frame arrays."""
        kin = self.kin
        return (
            kin.stiffness,
            self._link_weight,
            self._magnet_weight,
            self._moment,
            field.links,
            field.table,
        )

    def _compiled_newton(
        self, start: np.ndarray, field: PolynomialField
    ) -> tuple[_State, int, bool]:
        """The Newton iteration in one compiled call (`kernels._newton_kernel`, the same steps
        as `_newton_step` and `_line_search`): in the 100 Hz closed loop a warm solve took
        263 µs step by step from Python, 142 µs so. It hands back where the Hessian is
        indefinite, for the escape step: (the state, the iterations taken, whether a
        descent is left)."""
        compiled = kernels()
        stored = self._factor if self._factor is not None else _NO_FACTOR
        q, values, iterations, ending, factor, has_factor = compiled.newton(
            start,
            self.kin.frame_arrays,
            self._loads(field),
            self._bound,
            self.tolerance,
            self.max_iterations,
            1e-3 * self._stop_scale,
            ARMIJO,
            MIN_STEP,
            ENERGY_ROUNDING,
            stored,
            self._factor is not None,
        )
        self._factor = factor if has_factor else None
        return _evaluated(q, values), iterations, ending != NO_DESCENT

    def _kkt_residual(self, q: np.ndarray, grad: np.ndarray) -> float:
        """max |q − P(q − g/k)|: zero exactly at a KKT point of the box problem (rad)."""
        return kernels().kkt(q, grad, self.kin.stiffness, self._bound)

    def _newton_step(self, state: _State, residual: float, iteration: int) -> np.ndarray:
        """Newton step on the free coordinates; those at a stop and pushed into it stay there.

        "At a stop" is within min(residual, 1e-3·limit) of it (Bertsekas' ε-active set), so
        a coordinate creeping towards its stop is fixed before it zigzags.

        The first step of a warm start reuses the LDLᵀ factor of the previous solve's
        last step when the same coordinates are free: between control steps the field, and
        so the Hessian, changes little, and a stale positive definite Hessian still gives a
        descent step. That saves one Hessian and one factorisation per warm solve, and the
        next, fresh, Newton step restores the quadratic convergence.
        """
        grad = state.gradient
        # The fixed ones take the elastic-scaled gradient step −g/k, which the projection
        # turns into "go onto the stop" (Bertsekas' diagonal block for the ε-active set).
        compiled = kernels()
        free, step = compiled.active(
            state.q,
            grad,
            self.kin.stiffness,
            self._bound,
            min(residual, 1e-3 * self._stop_scale),
        )
        stored = self._factor
        if iteration == 0 and stored is not None and np.array_equal(stored[0], free):
            step[free] = -compiled.solve(*stored[1:], grad[free])
            return step
        left, right, p, d, definite = self._factorise(state, free)
        if definite:
            self._factor = (free, p, d, right)
            step[free] = -compiled.solve(p, d, right, grad[free])
        else:
            self._factor = None
            H = compiled.hessian(self.kin.stiffness[free], left, right)
            step[free] = _escape_step(H, grad[free], self._stop_scale)
        return step

    def _line_search(self, state: _State, step: np.ndarray, field: Field) -> _State | None:
        """Armijo backtracking along the projected arc P(q + t·step)."""
        t = 1.0
        while t >= MIN_STEP:
            q = np.clip(state.q + t * step, -self._bound, self._bound)
            trial = self._state(q, field)
            # The energy's own rounding would reject the last, tiny Newton steps.
            slack = ENERGY_ROUNDING * abs(state.energy)
            if trial.energy <= state.energy + ARMIJO * np.dot(state.gradient, q - state.q) + slack:
                return trial
            t *= 0.5
        return None

    def _result(
        self, state: _State, converged: bool, iterations: int, residual: float
    ) -> Equilibrium:
        kin, frames = self.kin, state.frames
        # `kinematics.segment_positions` and `tip_position`, and the stops, in one call
        on_stop, segments, tip = kernels().result(
            state.q,
            self._primary,
            self._primary_limit,
            frames.rotation,
            frames.joint,
            kin.pitch,
            kin.tip_offset,
        )
        return Equilibrium(
            q=state.q.copy(),
            joint_positions=frames.joint,
            segment_positions=segments,
            tip_position=tip,
            tip_rotation=frames.tip_rotation,
            magnet_positions=frames.magnet,
            on_stop=on_stop,
            converged=converged,
            iterations=iterations,
            kkt_residual=residual,
            energy=state.energy,
        )


# The stored-factor argument of the compiled iteration when there is none.
_NO_FACTOR = (np.empty(0, dtype=np.int64), np.empty((0, RANK)), np.empty(0), np.empty((0, RANK)))


def _evaluated(q: np.ndarray, values: tuple) -> _State:
    """The state at `q` from `kernels._evaluate_kernel`'s values (raised if not finite)."""
    rotation, origin, axis, com, magnet, moment, B, dBdp, energy, gradient, lever, torque, ok = (
        values
    )
    if not ok:
        raise _not_finite(magnet)
    frames = Frames(rotation, origin[1:], axis, com, magnet, rotation[-1, :, 0])
    return _State(q, frames, moment, B, dBdp, energy, gradient, lever, torque)


def _escape_step(H: np.ndarray, grad: np.ndarray, scale: float) -> np.ndarray:
    """A descent step where H is indefinite: the tube is in an unstable pose.

    On the way to a stable shape the tube passes unstable ones (a magnet pushed against the
    field, a buckling side-ways); there the load's negative stiffness beats the flexures'.
    The step is Newton's on H shifted to be positive definite plus a move of one stop angle
    (`scale`) along the most negative curvature direction, downhill — without it the
    iteration stalls on a saddle, where by symmetry the gradient has no sideways part.
    """
    lowest, vector = eigh(H, lower=False, subset_by_index=[0, 0], check_finite=False)
    shift = 2 * abs(lowest[0]) + 1e-9 * np.abs(np.diag(H)).max()
    # Only H's upper triangle is assembled (the lower may hold anything, NaN included):
    # shift the diagonal alone, so no arithmetic touches the unused half.
    diagonal_shifted = H.copy()
    diagonal_shifted.flat[:: len(H) + 1] += shift
    shifted, _ = dpotrf(diagonal_shifted, lower=False, clean=False)
    v = vector[:, 0] * scale / np.abs(vector[:, 0]).max()
    return -dpotrs(shifted, grad, lower=False)[0] - np.copysign(1.0, v @ grad) * v


def _evaluate_field(field: Field, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    B, dBdp = field(points)
    B = np.asarray(B, dtype=float)
    dBdp = np.asarray(dBdp, dtype=float)
    n = len(points)
    if B.shape != (n, 3) or dBdp.shape != (n, 3, 3):
        raise TwinError(
            f"field returned B {B.shape} and dBdp {dBdp.shape} for {n} points; "
            f"expected ({n}, 3) and ({n}, 3, 3)"
        )
    if not kernels().finite(B, dBdp):
        raise _not_finite(points)
    return B, dBdp


def _not_finite(points: np.ndarray) -> TwinError:
    return TwinError(f"field returned a non-finite value at the magnets {points.tolist()}")
