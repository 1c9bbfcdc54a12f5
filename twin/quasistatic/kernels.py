"""Compiled kernels of the equilibrium solve: the chain, its load and the Hessian, per iterate.

A solve evaluates the chain 4–8 times on 2N = 42 joints, where numpy's per-call overhead on
(42, 3) arrays cost more than the arithmetic: ~120 µs per configuration for forward
kinematics and the gradient, ~65 µs per Hessian, against a few µs compiled. The numpy
`kinematics.forward` stays the readable reference (its Hillis–Steele scan reassociates the
products, so the two agree to rounding); the tests compare the solver's gradient with it.

The products are accumulated in the same order as the numpy code they replace (link by link
from the base, distal sums from the tip), so the solver's iterates agree to rounding.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from twin.field.fitted import _kernels as field_kernels
from twin.field.fitted import _polynomial_field_kernel as _polynomial_kernel
from twin.quasistatic.kinematics import ALPHA, BETA, GAMMA

RANK = 6  # the Hessian's generators: (ω, W·ω) on the left, ((W − V)·ω, ω) on the right


def _frames_kernel(
    q: np.ndarray,
    dof_joint: np.ndarray,
    dof_slot: np.ndarray,
    base_rotation: np.ndarray,
    base_position: np.ndarray,
    reach: np.ndarray,
    link_com: np.ndarray,
    magnet_offset: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. 15–16 as `kinematics.forward`: rotation (2N + 1, 3, 3), link origins
    (2N + 1, 3; origin j + 1 is joint j), hinge axes (n, 3), COMs (2N + 1, 3), magnets (M, 3)."""
    n_joints = reach.shape[0]
    angles = np.zeros((n_joints, 3))  # the planar fidelity leaves the other two at 0
    for d in range(q.shape[0]):
        angles[dof_joint[d], dof_slot[d]] = q[d]
    rotation = np.empty((n_joints + 1, 3, 3))
    origin = np.empty((n_joints + 1, 3))
    axes = np.empty((n_joints, 3, 3))  # (joint, slot, xyz), as `_hinge_axes`
    rotation[0] = base_rotation
    origin[0] = base_position
    R = np.empty((3, 3))
    for j in range(n_joints):
        cb, cg, ca = np.cos(angles[j, 0]), np.cos(angles[j, 1]), np.cos(angles[j, 2])
        sb, sg, sa = np.sin(angles[j, 0]), np.sin(angles[j, 1]), np.sin(angles[j, 2])
        # Eq. 15, R = Ry(β)·Rz(γ)·Rx(α), as `kinematics.joint_rotations`.
        R[0, 0] = cb * cg
        R[0, 1] = sa * sb - ca * (cb * sg)
        R[0, 2] = ca * sb + sa * (cb * sg)
        R[1, 0] = sg
        R[1, 1] = ca * cg
        R[1, 2] = -sa * cg
        R[2, 0] = -sb * cg
        R[2, 1] = sa * cb + ca * (sb * sg)
        R[2, 2] = ca * cb - sa * (sb * sg)
        before = rotation[j]
        after = rotation[j + 1]
        for a in range(3):
            for b in range(3):
                after[a, b] = (
                    before[a, 0] * R[0, b] + before[a, 1] * R[1, b] + before[a, 2] * R[2, b]
                )
        for a in range(3):
            origin[j + 1, a] = origin[j, a] + before[a, 0] * reach[j]
            axes[j, BETA, a] = before[a, 1]
            axes[j, GAMMA, a] = before[a, 0] * sb + before[a, 2] * cb
            axes[j, ALPHA, a] = after[a, 0]
    axis = np.empty((q.shape[0], 3))
    for d in range(q.shape[0]):
        axis[d] = axes[dof_joint[d], dof_slot[d]]
    com = np.empty((n_joints + 1, 3))
    for j in range(n_joints + 1):
        for a in range(3):
            com[j, a] = origin[j, a] + rotation[j, a, 0] * link_com[j]
    magnet = np.empty((magnet_offset.shape[0], 3))
    for k in range(magnet_offset.shape[0]):
        for a in range(3):
            magnet[k, a] = origin[n_joints, a] + magnet_offset[k] * rotation[n_joints, a, 0]
    return rotation, origin, axis, com, magnet


def _load_kernel(
    q: np.ndarray,
    stiffness: np.ndarray,
    dof_joint: np.ndarray,
    axis: np.ndarray,
    joint: np.ndarray,
    com: np.ndarray,
    magnet: np.ndarray,
    link_weight: np.ndarray,
    magnet_weight: np.ndarray,
    moment: np.ndarray,
    B: np.ndarray,
    dBdp: np.ndarray,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """U, ∂U/∂q (n,), and for the Hessian A_j = Σ_distal (p_b − r_j)⊗F_b (2N, 3, 3) and
    the magnet torque T = Σ μ × B_k (3,).

    One backward sweep from the tip carries the net force, moment about the origin and
    Σ p⊗F of everything beyond each joint (see `QuasiStaticModel._gradient`).
    """
    n_joints = link_weight.shape[0]
    n_magnets = magnet.shape[0]
    B_sum = np.zeros(3)
    for k in range(n_magnets):
        for a in range(3):
            B_sum[a] += B[k, a]
    energy = 0.0
    for d in range(q.shape[0]):
        energy += 0.5 * stiffness[d] * q[d] * q[d]
    for i in range(n_joints):
        for a in range(3):
            energy -= link_weight[i, a] * com[i + 1, a]
    for k in range(n_magnets):
        for a in range(3):
            energy -= magnet_weight[a] * magnet[k, a]
    for a in range(3):
        energy -= moment[a] * B_sum[a]
    torque = np.empty(3)
    torque[0] = moment[1] * B_sum[2] - moment[2] * B_sum[1]
    torque[1] = moment[2] * B_sum[0] - moment[0] * B_sum[2]
    torque[2] = moment[0] * B_sum[1] - moment[1] * B_sum[0]
    # The magnets ride on the last link: their force (∂B/∂p)ᵀμ + weight, moment and p⊗F.
    tip_force = np.zeros(3)
    tip_moment = torque.copy()
    tip_pf = np.zeros((3, 3))
    f = np.empty(3)
    for k in range(n_magnets):
        for b in range(3):
            f[b] = magnet_weight[b]
            for a in range(3):
                f[b] += moment[a] * dBdp[k, a, b]
        p = magnet[k]
        tip_force += f
        tip_moment[0] += p[1] * f[2] - p[2] * f[1]
        tip_moment[1] += p[2] * f[0] - p[0] * f[2]
        tip_moment[2] += p[0] * f[1] - p[1] * f[0]
        for a in range(3):
            for b in range(3):
                tip_pf[a, b] += p[a] * f[b]
    A = np.empty((n_joints, 3, 3))
    about_joint = np.empty((n_joints, 3))
    force = np.zeros(3)
    moment_sum = np.zeros(3)
    pf = np.zeros((3, 3))
    for j in range(n_joints - 1, -1, -1):
        w = link_weight[j]
        p = com[j + 1]
        force += w
        moment_sum[0] += p[1] * w[2] - p[2] * w[1]
        moment_sum[1] += p[2] * w[0] - p[0] * w[2]
        moment_sum[2] += p[0] * w[1] - p[1] * w[0]
        for a in range(3):
            for b in range(3):
                pf[a, b] += p[a] * w[b]
        if j == n_joints - 1:
            force += tip_force
            moment_sum += tip_moment
            pf += tip_pf
        r = joint[j]
        about_joint[j, 0] = moment_sum[0] - (r[1] * force[2] - r[2] * force[1])
        about_joint[j, 1] = moment_sum[1] - (r[2] * force[0] - r[0] * force[2])
        about_joint[j, 2] = moment_sum[2] - (r[0] * force[1] - r[1] * force[0])
        for a in range(3):
            for b in range(3):
                A[j, a, b] = pf[a, b] - r[a] * force[b]
    gradient = np.empty(q.shape[0])
    for d in range(q.shape[0]):
        j = dof_joint[d]
        load = axis[d, 0] * about_joint[j, 0] + axis[d, 1] * about_joint[j, 1]
        gradient[d] = stiffness[d] * q[d] - (load + axis[d, 2] * about_joint[j, 2])
    return energy, gradient, A, torque


def _factor_kernel(
    free: np.ndarray,
    stiffness: np.ndarray,
    dof_joint: np.ndarray,
    axis: np.ndarray,
    joint: np.ndarray,
    magnet: np.ndarray,
    moment: np.ndarray,
    B: np.ndarray,
    dBdp: np.ndarray,
    A: np.ndarray,
    torque: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """∂²U/∂q² on the coordinates `free` (m,) and its LDLᵀ factor, in O(m r²), r = 6.

    The generators left, right (m, 6) give H_ac = k_a δ_ac + left_a·right_c for a ≤ c (in
    `free`'s order), by `QuasiStaticModel._hessian`'s formula H_ad = k_d δ_ad +
    ω_a·(W − V)_d + W_a·ω_d, with the per-joint maps V_j, W_j applied once per coordinate.
    So H is semi-separable and so is its factor: with u = left, v = right rows,
    L_ci = v_c·p_i for c > i, P = Σ_{k<i} d_k p_k p_kᵀ, d_i = H_ii − v_i·P v_i and
    p_i = (u_i − P v_i)/d_i. Returns (left, right, p (m, 6), d (m,), whether every pivot
    is positive, i.e. H is positive definite); left and right are complete either way.
    """
    n_joints = A.shape[0]
    D = np.zeros((3, 3))  # Σ_k B_k ⊗ μ
    for k in range(B.shape[0]):
        for a in range(3):
            for b in range(3):
                D[a, b] += B[k, a] * moment[b]
    trace_D = D[0, 0] + D[1, 1] + D[2, 2]
    # [μ]× G_k summed, and summed after [p_k]×: W_j = Σ [μ]× G_k [p_k − r_j]×.
    mu_G = np.empty((3, 3))
    mu_G_sum = np.zeros((3, 3))
    mu_G_p = np.zeros((3, 3))
    for k in range(B.shape[0]):
        for b in range(3):
            mu_G[0, b] = moment[1] * dBdp[k, 2, b] - moment[2] * dBdp[k, 1, b]
            mu_G[1, b] = moment[2] * dBdp[k, 0, b] - moment[0] * dBdp[k, 2, b]
            mu_G[2, b] = moment[0] * dBdp[k, 1, b] - moment[1] * dBdp[k, 0, b]
        position = magnet[k]
        for a in range(3):
            mu_G_sum[a] += mu_G[a]
            # row a of mu_G·[p]×: [p]× has columns (0, p2, −p1), (−p2, 0, p0), (p1, −p0, 0)
            mu_G_p[a, 0] += mu_G[a, 1] * position[2] - mu_G[a, 2] * position[1]
            mu_G_p[a, 1] += mu_G[a, 2] * position[0] - mu_G[a, 0] * position[2]
            mu_G_p[a, 2] += mu_G[a, 0] * position[1] - mu_G[a, 1] * position[0]
    W_map = np.empty((n_joints, 3, 3))
    WV_map = np.empty((n_joints, 3, 3))  # W_j − V_j
    for j in range(n_joints):
        r = joint[j]
        trace = A[j, 0, 0] + A[j, 1, 1] + A[j, 2, 2] + trace_D
        for a in range(3):
            W_map[j, a, 0] = mu_G_p[a, 0] - (mu_G_sum[a, 1] * r[2] - mu_G_sum[a, 2] * r[1])
            W_map[j, a, 1] = mu_G_p[a, 1] - (mu_G_sum[a, 2] * r[0] - mu_G_sum[a, 0] * r[2])
            W_map[j, a, 2] = mu_G_p[a, 2] - (mu_G_sum[a, 0] * r[1] - mu_G_sum[a, 1] * r[0])
            for b in range(3):
                WV_map[j, a, b] = W_map[j, a, b] - (A[j, a, b] + D[a, b])
            WV_map[j, a, a] += trace
        # V_j has −[T]×; W − V has +[T]×.
        WV_map[j, 0, 1] -= torque[2]
        WV_map[j, 0, 2] += torque[1]
        WV_map[j, 1, 0] += torque[2]
        WV_map[j, 1, 2] -= torque[0]
        WV_map[j, 2, 0] -= torque[1]
        WV_map[j, 2, 1] += torque[0]
    m = free.shape[0]
    left = np.empty((m, RANK))  # (ω_a, W_a)
    right = np.empty((m, RANK))  # ((W − V)_d, ω_d)
    for i in range(m):
        j = dof_joint[free[i]]
        w = axis[free[i]]
        for a in range(3):
            left[i, a] = w[a]
            right[i, 3 + a] = w[a]
            left[i, 3 + a] = W_map[j, a, 0] * w[0] + W_map[j, a, 1] * w[1] + W_map[j, a, 2] * w[2]
            right[i, a] = WV_map[j, a, 0] * w[0] + WV_map[j, a, 1] * w[1] + WV_map[j, a, 2] * w[2]
    P = np.zeros((RANK, RANK))
    p = np.empty((m, RANK))
    d = np.empty(m)
    e = np.empty(RANK)
    for i in range(m):
        v = right[i]
        pivot = stiffness[free[i]]
        for a in range(RANK):
            s = left[i, a]
            for b in range(RANK):
                s -= P[a, b] * v[b]
            e[a] = s
            pivot += v[a] * s  # H_ii − v·P v = k_i + v·(u − P v)
        if not pivot > 0.0:
            return left, right, p, d, False
        d[i] = pivot
        inverse = 1.0 / pivot
        for a in range(RANK):
            scaled = e[a] * inverse
            p[i, a] = scaled
            for b in range(RANK):
                P[a, b] += scaled * e[b]
    return left, right, p, d, True


def _hessian_kernel(diagonal: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """The upper triangle of H = diag(k) + triu(left·rightᵀ), as an (m, m) array."""
    m = diagonal.shape[0]
    H = np.empty((m, m))
    for i in range(m):
        l0, l1, l2, l3, l4, l5 = left[i]
        for c in range(i, m):
            H[i, c] = (
                l0 * right[c, 0]
                + l1 * right[c, 1]
                + l2 * right[c, 2]
                + l3 * right[c, 3]
                + l4 * right[c, 4]
                + l5 * right[c, 5]
            )
        H[i, i] += diagonal[i]
    return H


def _solve_kernel(p: np.ndarray, d: np.ndarray, right: np.ndarray, g: np.ndarray) -> np.ndarray:
    """x = H⁻¹ g from `_factor_kernel`'s L D Lᵀ: forward sweep, scale, backward sweep."""
    m = d.shape[0]
    x = np.empty(m)
    acc = np.zeros(RANK)  # Σ_{k<i} p_k y_k
    for i in range(m):
        y = g[i]
        for a in range(RANK):
            y -= right[i, a] * acc[a]
        for a in range(RANK):
            acc[a] += p[i, a] * y
        x[i] = y / d[i]
    acc[:] = 0.0  # Σ_{c>i} v_c x_c
    for i in range(m - 1, -1, -1):
        z = x[i]
        for a in range(RANK):
            z -= p[i, a] * acc[a]
        x[i] = z
        for a in range(RANK):
            acc[a] += right[i, a] * z
    return x


def _active_kernel(
    q: np.ndarray,
    gradient: np.ndarray,
    stiffness: np.ndarray,
    bound: np.ndarray,
    threshold: float,
) -> tuple[np.ndarray, np.ndarray]:
    """`_newton_step`'s ε-active set: the indices of the free coordinates — all but those
    within `threshold` of a stop and pushed into it — and the step −g/k (n,)."""
    n = q.shape[0]
    free = np.empty(n, dtype=np.int64)
    step = np.empty(n)
    m = 0
    for d in range(n):
        step[d] = -gradient[d] / stiffness[d]
        near = bound[d] - abs(q[d]) <= threshold
        if not (near and gradient[d] * np.sign(q[d]) < 0):
            free[m] = d
            m += 1
    return free[:m].copy(), step


def _kkt_kernel(
    q: np.ndarray, gradient: np.ndarray, stiffness: np.ndarray, bound: np.ndarray
) -> float:
    """max |q − clip(q − g/k, −bound, bound)|, with numpy's arithmetic, without its overhead."""
    worst = 0.0
    for d in range(q.shape[0]):
        projected = min(max(q[d] - gradient[d] / stiffness[d], -bound[d]), bound[d])
        worst = max(worst, abs(q[d] - projected))
    return worst


def _finite_kernel(B: np.ndarray, dBdp: np.ndarray) -> bool:
    """Whether the field's values are all finite, in one call instead of numpy's four."""
    return np.isfinite(B).all() and np.isfinite(dBdp).all()


def _evaluate_kernel(
    q: np.ndarray,
    dof_joint: np.ndarray,
    dof_slot: np.ndarray,
    base_rotation: np.ndarray,
    base_position: np.ndarray,
    reach: np.ndarray,
    link_com: np.ndarray,
    magnet_offset: np.ndarray,
    stiffness: np.ndarray,
    link_weight: np.ndarray,
    magnet_weight: np.ndarray,
    dipole: float,
    links: np.ndarray,
    table: np.ndarray,
) -> tuple[
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    float,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    bool,
]:
    """One configuration of the solve in one call: `_frames_kernel`, the polynomial field
    at the magnets (`_polynomial_kernel`) and `_load_kernel`, as `QuasiStaticModel._state`
    calls them one by one for a Python field. Returns the frames' five arrays, the moment
    μ (3,), B, dBdp, then the load's four values and whether B and dBdp are finite."""
    rotation, origin, axis, com, magnet = _frames_kernel(
        q, dof_joint, dof_slot, base_rotation, base_position, reach, link_com, magnet_offset
    )
    B, dBdp = _polynomial_kernel(magnet, links, table)
    finite = _finite_kernel(B, dBdp)
    moment = dipole * rotation[-1, :, 0]
    energy, gradient, lever, torque = _load_kernel(
        q,
        stiffness,
        dof_joint,
        axis,
        origin[1:],
        com,
        magnet,
        link_weight,
        magnet_weight,
        moment,
        B,
        dBdp,
    )
    return (
        rotation,
        origin,
        axis,
        com,
        magnet,
        moment,
        B,
        dBdp,
        energy,
        gradient,
        lever,
        torque,
        finite,
    )


# How `_newton_kernel` ended: at a solution or the iteration limit; where the line search
# found no descent; at an indefinite Hessian (the escape step is Python's, on LAPACK); at a
# configuration where the field is not finite.
SOLVED, NO_DESCENT, INDEFINITE, NOT_FINITE = 0, 1, 2, 3


def _newton_kernel(
    q: np.ndarray,
    arrays: tuple[Any, ...],
    loads: tuple[Any, ...],
    bound: np.ndarray,
    tolerance: float,
    max_iterations: int,
    stop_threshold: float,
    armijo: float,
    min_step: float,
    rounding: float,
    factor: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    has_factor: bool,
) -> tuple[np.ndarray, tuple[Any, ...], int, int, tuple[np.ndarray, ...], bool]:
    """`QuasiStaticModel.solve`'s projected Newton iteration from the feasible `q`, for the
    polynomial field (`arrays`, `loads`: `_evaluate_kernel`'s arguments after q), in one
    call: each iterate's `_evaluate_kernel`, KKT residual, ε-active set, LDLᵀ step (the
    stored `factor` of the last solve on the first step, where it has the same free set)
    and Armijo line search, as the Python methods do them one by one.

    Returns the last iterate q and its `_evaluate_kernel` values, the iterations taken, how
    it ended (SOLVED, NO_DESCENT, INDEFINITE, NOT_FINITE) and the LDLᵀ factor (free, p, d,
    right) stored for the next solve, with whether there is one."""
    n = q.shape[0]
    dof_joint, stiffness = arrays[0], loads[0]
    state = _evaluate_kernel(q, *arrays, *loads)
    if not state[12]:
        return q, state, 0, NOT_FINITE, factor, has_factor
    iterations = 0
    while True:
        gradient = state[9]
        residual = _kkt_kernel(q, gradient, stiffness, bound)
        if residual <= tolerance or iterations == max_iterations:
            return q, state, iterations, SOLVED, factor, has_factor
        free, step = _active_kernel(q, gradient, stiffness, bound, min(residual, stop_threshold))
        m = free.shape[0]
        reuse = iterations == 0 and has_factor and factor[0].shape[0] == m
        if reuse:
            for i in range(m):
                if factor[0][i] != free[i]:
                    reuse = False
                    break
        if not reuse:
            # the state's origin, axis, magnet, moment, B, dBdp, lever and torque
            _, right, p, d, definite = _factor_kernel(
                free,
                stiffness,
                dof_joint,
                state[2],
                state[1][1:],
                state[4],
                state[5],
                state[6],
                state[7],
                state[10],
                state[11],
            )
            if not definite:
                return q, state, iterations, INDEFINITE, factor, False
            factor, has_factor = (free, p, d, right), True
        reduced = np.empty(m)
        for i in range(m):
            reduced[i] = gradient[free[i]]
        newton = _solve_kernel(factor[1], factor[2], factor[3], reduced)
        for i in range(m):
            step[free[i]] = -newton[i]
        # Armijo backtracking along the projected arc P(q + t·step)
        energy, t, accepted = state[8], 1.0, False
        trial_q = np.empty(n)
        while t >= min_step:
            decrease = 0.0
            for k in range(n):
                value = q[k] + t * step[k]
                trial_q[k] = min(max(value, -bound[k]), bound[k])
                decrease += gradient[k] * (trial_q[k] - q[k])
            trial = _evaluate_kernel(trial_q, *arrays, *loads)
            if not trial[12]:
                return trial_q, trial, iterations, NOT_FINITE, factor, has_factor
            if trial[8] <= energy + armijo * decrease + rounding * abs(energy):
                accepted = True
                break
            t *= 0.5
        if not accepted:
            return q, state, iterations, NO_DESCENT, factor, has_factor
        q, state = trial_q.copy(), trial
        iterations += 1


def _result_kernel(
    q: np.ndarray,
    primary: np.ndarray,
    limit: np.ndarray,
    rotation: np.ndarray,
    joint: np.ndarray,
    pitch: float,
    tip_offset: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A solution's report, as `kinematics.segment_positions` and `tip_position` compute it:
    on_stop (2N,) int, the segment ends (N, 3) and the tip (3,)."""
    on_stop = np.zeros(primary.shape[0], dtype=np.int64)
    for i in range(primary.shape[0]):
        angle = q[primary[i]]
        if abs(angle) >= limit[i] * (1 - 1e-9):
            on_stop[i] = 1 if angle > 0 else (-1 if angle < 0 else 0)
    n_joints = joint.shape[0]
    half = 0.5 * pitch
    segments = np.empty((n_joints // 2, 3))
    for i in range(n_joints // 2):
        second = 2 * i + 1
        for a in range(3):
            segments[i, a] = joint[second, a] + half * rotation[second + 1, a, 0]
    tip = np.empty(3)
    for a in range(3):
        tip[a] = joint[n_joints - 1, a] + tip_offset * rotation[n_joints, a, 0]
    return on_stop, segments, tip


class _Kernels(NamedTuple):
    frames: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    load: Callable[..., tuple[float, np.ndarray, np.ndarray, np.ndarray]]
    factor: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]]
    hessian: Callable[..., np.ndarray]
    solve: Callable[..., np.ndarray]
    active: Callable[..., tuple[np.ndarray, np.ndarray]]
    kkt: Callable[..., float]
    finite: Callable[..., bool]
    weight: Callable[..., np.ndarray]
    polynomial: Callable[..., tuple[np.ndarray, np.ndarray]]
    evaluate: Callable[..., tuple[Any, ...]]
    newton: Callable[..., tuple[Any, ...]]
    result: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]


@functools.cache
def kernels() -> _Kernels:
    """Compiled on first use, not at import, as `twin.field.fitted._kernels` (importing numba
    alone takes ~0.2 s). `cache=True` keeps the machine code in __pycache__: the first
    process after an edit compiles (~5.5 s), later ones load it (~0.3 s)."""
    import numba

    jit = numba.njit(cache=True)
    # `_evaluate_kernel` calls these by their global names, so they are compiled in place
    # first; they stay callable from Python.
    module = globals()
    for name in ("_frames_kernel", "_load_kernel", "_finite_kernel"):
        module[name] = jit(module[name])
    # The fitted map's own kernels, so the model's field is the map's to the bit.
    field = field_kernels()
    module["_polynomial_kernel"] = field.polynomial_field
    # ... and `_newton_kernel` calls these, `_evaluate_kernel` among them.
    for name in (
        "_evaluate_kernel",
        "_factor_kernel",
        "_solve_kernel",
        "_active_kernel",
        "_kkt_kernel",
    ):
        module[name] = jit(module[name])
    return _Kernels(
        module["_frames_kernel"],
        module["_load_kernel"],
        module["_factor_kernel"],
        jit(_hessian_kernel),
        module["_solve_kernel"],
        module["_active_kernel"],
        module["_kkt_kernel"],
        module["_finite_kernel"],
        field.weighted_table,
        field.polynomial_field,
        module["_evaluate_kernel"],
        jit(_newton_kernel),
        jit(_result_kernel),
    )
