"""The equilibrium solve: energy derivatives, Eq. 9–10, KKT conditions, warm start, errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from twin.design import load_design
from twin.errors import TwinError
from twin.model.chain import FIDELITIES, build_chain
from twin.quasistatic import QuasiStaticModel, linear_field, uniform_field
from twin.quasistatic.kinematics import forward, spatial_jacobian

CHAIN = build_chain(load_design("long"), magnet_count=3)
GRADIENT = np.array([[0.1, 0.05, -0.02], [0.05, -0.3, 0.04], [-0.02, 0.04, 0.2]])  # T/m
FIELDS = {
    "uniform": uniform_field(np.array([0.01, 0.02, -0.015])),
    "gradient": linear_field(np.array([0.01, 0.02, -0.015]), GRADIENT),
}


def _unit(d: int, n: int, h: float) -> np.ndarray:
    e = np.zeros(n)
    e[d] = h
    return e


@pytest.mark.parametrize("fidelity", FIDELITIES)
@pytest.mark.parametrize("field", FIELDS)
def test_gradient_is_the_derivative_of_the_energy(fidelity, field) -> None:
    model = QuasiStaticModel(CHAIN, fidelity, "horizontal")
    q = np.random.default_rng(0).uniform(-0.02, 0.02, model.n_dof)
    f = FIELDS[field]
    h = 1e-6
    fd = [
        (
            model.energy(q + _unit(d, model.n_dof, h), f)
            - model.energy(q - _unit(d, model.n_dof, h), f)
        )
        / (2 * h)
        for d in range(model.n_dof)
    ]
    g = model.gradient(q, f)
    np.testing.assert_allclose(g, fd, atol=1e-9 * np.abs(g).max())


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_hessian_is_exact_for_a_constant_gradient_field(fidelity) -> None:
    model = QuasiStaticModel(CHAIN, fidelity, "horizontal")
    q = np.random.default_rng(1).uniform(-0.02, 0.02, model.n_dof)
    f = FIELDS["gradient"]
    h = 1e-6
    fd = np.array(
        [
            (
                model.gradient(q + _unit(d, model.n_dof, h), f)
                - model.gradient(q - _unit(d, model.n_dof, h), f)
            )
            / (2 * h)
            for d in range(model.n_dof)
        ]
    )
    H = model.hessian(q, f)
    np.testing.assert_allclose(H, H.T)
    np.testing.assert_allclose(H, fd, atol=1e-8 * np.abs(H).max())


@pytest.mark.parametrize("field", FIELDS)
def test_gradient_is_the_eq10_residual_tau_minus_jt_w(field) -> None:
    """τ − Σ_b J_bᵀ W_b with Eq. 8 wrenches W = (F, M + r × F) in the spatial frame, J_b the
    spatial Jacobian (Eqs. 17–22) of the coordinates proximal to body b."""
    model = QuasiStaticModel(CHAIN, "spherical", "vertical")
    kin = model.kin
    q = np.random.default_rng(2).uniform(-0.02, 0.02, kin.n_dof)
    frames = forward(kin, q)
    J = spatial_jacobian(kin, q)
    B, dBdp = FIELDS[field](frames.magnet)
    mu = CHAIN.dipole_moment * frames.magnet_axis
    wrenches = []  # (first link it acts on beyond joint j, F, M)
    for link in range(1, kin.n_joints + 1):
        wrenches.append((link, kin.link_mass[link] * model.gravity, np.zeros(3), frames.com[link]))
    for k in range(CHAIN.magnet_count):
        force = kin.magnet_mass * model.gravity + dBdp[k].T @ mu
        wrenches.append((kin.n_joints, force, np.cross(mu, B[k]), frames.magnet[k]))
    load = np.zeros(kin.n_dof)
    for link, F, M, r in wrenches:
        W = np.concatenate([F, M + np.cross(r, F)])  # Eq. 8
        proximal = kin.dof_joint < link  # joints 0 … link-1 carry body `link`
        load[proximal] += J[:, proximal].T @ W  # Eq. 9
    tau = kin.stiffness * q  # Eq. 7
    np.testing.assert_allclose(model.gradient(q, FIELDS[field]), tau - load, atol=1e-15)


def test_weightless_planar_tube_in_a_perpendicular_field_matches_the_scalar_solution() -> None:
    """No gravity, B ⊥ tube in the y-joints' bending plane: every y-primary joint bends the same
    θ with kθ = μB·cos(21θ) (the moment at the tip), the z-primaries stay straight."""
    model = QuasiStaticModel(CHAIN, "planar", "horizontal", gravity=np.zeros(3))
    k = CHAIN.flexures[0].k_beta
    n_y = len(CHAIN.flexures) // 2
    mu_B = CHAIN.magnet_count * CHAIN.dipole_moment * 1e-3
    theta = brentq(lambda t: k * t - mu_B * np.cos(n_y * t), 0.0, 0.1)
    # +y-primary rotation about +y turns the tube's x towards -z: the field points down.
    result = model.solve(uniform_field(np.array([0.0, 0.0, -1e-3])))
    assert result.converged
    assert theta < CHAIN.flexures[0].limit
    np.testing.assert_allclose(result.q[0::2], theta, rtol=1e-9)
    np.testing.assert_allclose(result.q[1::2], 0.0, atol=1e-12)
    # Ten times the field drives the whole y series onto its upper stop.
    pinned = model.solve(uniform_field(np.array([0.0, 0.0, -1e-2])))
    assert pinned.converged
    np.testing.assert_array_equal(pinned.on_stop[0::2], 1)
    np.testing.assert_array_equal(pinned.on_stop[1::2], 0)


@pytest.mark.parametrize("fidelity", FIDELITIES)
@pytest.mark.parametrize("configuration", ["vertical", "horizontal"])
def test_solution_satisfies_the_kkt_conditions(fidelity, configuration) -> None:
    model = QuasiStaticModel(CHAIN, fidelity, configuration)
    f = linear_field(model.kin.base_rotation @ np.array([0.02, 0.015, 0.01]), GRADIENT)
    result = model.solve(f)
    assert result.converged and result.kkt_residual <= model.tolerance
    g = model.gradient(result.q, f)
    kin = model.kin
    assert np.all(np.abs(result.q) <= kin.limit)
    at_stop = np.abs(result.q) >= kin.limit * (1 - 1e-12)
    assert at_stop.any()  # the case tests the stop reactions
    # Off the stops Eq. 10 holds; on them the load pushes into the stop (reaction ≥ 0).
    assert np.all(np.abs(g[~at_stop] / kin.stiffness[~at_stop]) <= 1e-9)
    assert np.all(g[at_stop] * np.sign(result.q[at_stop]) <= 0)
    np.testing.assert_array_equal(np.flatnonzero(result.on_stop), kin.dof_joint[at_stop])


def test_warm_start_reuses_the_previous_solution() -> None:
    model = QuasiStaticModel(CHAIN, "spherical", "horizontal")
    f = uniform_field(np.array([0.02, 0.01, 0.015]))
    cold = model.solve(f)
    again = model.solve(f)
    assert again.converged and again.iterations == 0
    nearby = model.solve(uniform_field(np.array([0.02, 0.0105, 0.015])))
    assert nearby.converged and nearby.iterations < cold.iterations
    model.reset()
    assert model.solve(f).iterations == cold.iterations


@pytest.mark.parametrize("configuration", ["vertical", "horizontal"])
def test_warm_and_cold_solves_reach_the_same_shape(configuration) -> None:
    """Along a slowly turning field, warm solves (which reuse the previous factorisation for
    their first step) land where a cold solve from the straight tube does."""
    warm = QuasiStaticModel(CHAIN, "spherical", configuration)
    cold = QuasiStaticModel(CHAIN, "spherical", configuration)
    rotation = warm.kin.base_rotation
    warm_iterations = cold_iterations = 0
    for angle in np.radians(np.arange(20.0, 60.0, 2.0)):
        f = uniform_field(rotation @ (0.02 * np.array([np.cos(angle), 0.3, np.sin(angle)])))
        cold.reset()
        expected, result = cold.solve(f), warm.solve(f)
        assert result.converged
        np.testing.assert_allclose(result.q, expected.q, atol=1e-9)
        warm_iterations += result.iterations
        cold_iterations += expected.iterations
    assert warm_iterations < cold_iterations


def test_a_solve_out_of_iterations_says_so() -> None:
    model = QuasiStaticModel(CHAIN, "spherical", "horizontal", max_iterations=1)
    result = model.solve(uniform_field(np.array([0.0, 0.0, 0.025])))
    assert not result.converged
    assert result.iterations == 1 and result.kkt_residual > model.tolerance


def test_unloaded_tube_stays_straight_and_hanging_tube_too() -> None:
    free = QuasiStaticModel(CHAIN, "spherical", "horizontal", gravity=np.zeros(3))
    assert np.all(free.solve(uniform_field(np.zeros(3))).q == 0)
    hanging = QuasiStaticModel(CHAIN, "spherical", "vertical").solve(uniform_field(np.zeros(3)))
    np.testing.assert_allclose(hanging.q, 0.0, atol=1e-12)
    np.testing.assert_allclose(hanging.tip_position, 0.0, atol=1e-12)  # the workspace centre


def test_moment_scale_scales_the_magnetic_load() -> None:
    """Twice the field at half the moment is the same load, uniform field."""
    q = np.random.default_rng(3).uniform(-0.02, 0.02, 126)
    half = QuasiStaticModel(CHAIN, moment_scale=0.5)
    full = QuasiStaticModel(CHAIN)
    B = np.array([0.01, -0.02, 0.005])
    np.testing.assert_allclose(
        half.gradient(q, uniform_field(2 * B)), full.gradient(q, uniform_field(B)), rtol=1e-12
    )


def test_bad_inputs_are_twin_errors() -> None:
    model = QuasiStaticModel(CHAIN, "planar")
    with pytest.raises(TwinError, match="q0"):
        model.solve(uniform_field(np.zeros(3)), q0=np.zeros(126))
    with pytest.raises(TwinError, match="field returned"):
        model.solve(lambda p: (np.zeros(3), np.zeros((3, 3))))
    with pytest.raises(TwinError, match="non-finite"):
        model.solve(uniform_field(np.array([np.nan, 0.0, 0.0])))
    with pytest.raises(TwinError, match="symmetric and traceless"):
        linear_field(np.zeros(3), np.eye(3))


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_a_field_reversed_against_the_dipoles_still_reaches_a_kkt_point(fidelity) -> None:
    """The straight tube in a field pointing back along it is an energy maximum: the Hessian
    is indefinite there, so the solver must leave it along negative curvature (the dense
    fallback behind the structured Newton solve) and still end at a limited minimum."""
    model = QuasiStaticModel(CHAIN, fidelity, "vertical")
    reversed_field = model.kin.base_rotation @ np.array([-0.02, 1e-4, 2e-4])
    result = model.solve(uniform_field(reversed_field))
    assert result.converged and result.kkt_residual <= model.tolerance
    tip_axis = result.tip_rotation[:, 0]
    assert tip_axis @ (model.kin.base_rotation[:, 0]) < np.cos(np.radians(20))  # it bent away
    assert np.abs(result.on_stop).sum() > 0
