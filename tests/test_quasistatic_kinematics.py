"""Forward kinematics (Eqs. 15–16) and the spatial Jacobian (Eqs. 17–22) of the model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.design import load_design
from twin.errors import TwinError
from twin.model import names
from twin.model.chain import FIDELITIES, build_chain
from twin.model.mjcf import CONFIGURATIONS, ModelOptions, build_spec
from twin.quasistatic.kinematics import (
    adjoint,
    build_kinematics,
    forward,
    hinge_points,
    joint_rotations,
    prefix_products,
    segment_positions,
    spatial_jacobian,
    tip_position,
)

CHAIN = build_chain(load_design("long"), magnet_count=3)


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def test_eq15_is_ry_rz_rx() -> None:
    angles = np.random.default_rng(0).uniform(-0.5, 0.5, (7, 3))
    R = joint_rotations(np.cos(angles), np.sin(angles))
    for (beta, gamma, alpha), Rj in zip(angles, R, strict=True):
        np.testing.assert_allclose(Rj, _rot(1, beta) @ _rot(2, gamma) @ _rot(0, alpha), atol=1e-15)


def test_prefix_products_match_a_loop() -> None:
    angles = np.random.default_rng(1).uniform(-1, 1, (43, 3))
    R = joint_rotations(np.cos(angles), np.sin(angles))
    expected = [R[0]]
    for Rj in R[1:]:
        expected.append(expected[-1] @ Rj)
    np.testing.assert_allclose(prefix_products(R.copy()), expected, atol=1e-13)


@pytest.mark.parametrize("fidelity", FIDELITIES)
@pytest.mark.parametrize("configuration", CONFIGURATIONS)
def test_forward_kinematics_match_the_mujoco_model(fidelity, configuration) -> None:
    """Same chain, same mount, same qpos order: every frame agrees to rounding."""
    model = build_spec(CHAIN, "long", ModelOptions(fidelity, configuration)).compile()
    data = mujoco.MjData(model)
    kin = build_kinematics(CHAIN, fidelity, configuration)
    assert model.nq == kin.n_dof == (126 if fidelity == "spherical" else 42)
    q = np.random.default_rng(2).uniform(-0.05, 0.05, kin.n_dof)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    frames = forward(kin, q)
    links = [model.body(names.link(j)).id for j in range(kin.n_joints + 1)]
    magnets = [model.body(names.magnet(k)).id for k in range(CHAIN.magnet_count)]
    np.testing.assert_allclose(frames.rotation, data.xmat[links].reshape(-1, 3, 3), atol=1e-14)
    np.testing.assert_allclose(frames.joint, data.xpos[links[1:]], atol=1e-15)
    np.testing.assert_allclose(frames.com, data.xipos[links], atol=1e-15)
    np.testing.assert_allclose(frames.magnet, data.xpos[magnets], atol=1e-15)
    np.testing.assert_allclose(frames.axis, data.xaxis, atol=1e-14)
    np.testing.assert_allclose(hinge_points(kin, frames), data.xanchor, atol=1e-15)
    np.testing.assert_allclose(tip_position(kin, frames), data.site(names.TIP).xpos, atol=1e-15)


def test_segment_positions_are_every_second_joint_plus_half_a_pitch() -> None:
    kin = build_kinematics(CHAIN, "spherical", "horizontal")
    straight = segment_positions(kin, forward(kin, np.zeros(kin.n_dof)))
    arcs = straight[:, 0] - kin.base_position[0]
    np.testing.assert_allclose(arcs, CHAIN.length * np.arange(1, 22) / 21, atol=1e-15)
    frames = forward(kin, np.random.default_rng(3).uniform(-0.05, 0.05, kin.n_dof))
    np.testing.assert_allclose(segment_positions(kin, frames)[-1], tip_position(kin, frames))


def test_adjoint_maps_twists_like_a_rigid_motion() -> None:
    """Ad(T) ξ for a pure rotation twist about a point is (t' × ω', ω') in the new frame."""
    R = _rot(1, 0.3) @ _rot(2, -0.7)
    t = np.array([0.01, -0.02, 0.03])
    p = np.array([0.004, 0.0, -0.002])
    w = np.array([0.0, 1.0, 0.0])
    xi = np.concatenate([np.cross(p, w), w])  # Eq. 19: (p × ω, ω)
    moved = adjoint(R, t) @ xi
    np.testing.assert_allclose(moved, np.concatenate([np.cross(R @ p + t, R @ w), R @ w]))


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_spatial_jacobian_matches_finite_differences(fidelity) -> None:
    """ṗ = Σ (v_d + ω_d × p) q̇_d and Ṙ Rᵀ = [Σ ω_d q̇_d]× for the tip, against central FD."""
    kin = build_kinematics(CHAIN, fidelity, "horizontal")
    q = np.random.default_rng(4).uniform(-0.02, 0.02, kin.n_dof)
    J = spatial_jacobian(kin, q)
    assert J.shape == (6, kin.n_dof)
    frames = forward(kin, q)
    tip = tip_position(kin, frames)
    h = 1e-7
    for d in range(kin.n_dof):
        e = np.zeros(kin.n_dof)
        e[d] = h
        plus, minus = forward(kin, q + e), forward(kin, q - e)
        velocity = (tip_position(kin, plus) - tip_position(kin, minus)) / (2 * h)
        dR = (plus.tip_rotation - minus.tip_rotation) / (2 * h) @ frames.tip_rotation.T
        spin = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
        # Positions in m over a 70 mm lever: 1e-9 m/rad absolute is 1e-6 of a pitch per rad.
        np.testing.assert_allclose(J[:3, d] + np.cross(J[3:, d], tip), velocity, atol=1e-9)
        np.testing.assert_allclose(J[3:, d], spin, atol=1e-8)


def test_jacobian_columns_are_hinge_twists() -> None:
    """Eq. 22 through Ad equals (r_j × ω_d, ω_d) from the FK frames."""
    kin = build_kinematics(CHAIN, "spherical", "vertical")
    q = np.random.default_rng(5).uniform(-0.03, 0.03, kin.n_dof)
    frames = forward(kin, q)
    J = spatial_jacobian(kin, q)
    np.testing.assert_allclose(J[3:].T, frames.axis, atol=1e-14)
    np.testing.assert_allclose(
        J[:3].T, np.cross(hinge_points(kin, frames), frames.axis), atol=1e-15
    )


def test_unknown_fidelity_is_a_twin_error() -> None:
    with pytest.raises(TwinError, match="fidelity"):
        build_kinematics(CHAIN, "cosserat", "vertical")  # type: ignore[arg-type]
