"""The inverse field map (Eq. 11) and the wrench on tip magnets against independent physics."""

import magpylib
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from twin.errors import TwinError
from twin.field import (
    check_moments,
    currents_for_field,
    magnet_wrench,
)
from twin.field.biot_savart import pair_filaments


def _points_and_fields(n: int, seed: int, magnitude: float):
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.04, 0.04, (n, 3)) * [1, 1, 0.75]
    directions = rng.standard_normal((n, 3))
    return points, magnitude * directions / np.linalg.norm(directions, axis=1, keepdims=True)


@pytest.mark.parametrize("model", ["fitted", "truth"])
def test_inverse_round_trip_inside_the_limits(model, coils, request) -> None:
    field = request.getfixturevalue(model)
    for p, wanted in zip(*_points_and_fields(20, 1, 0.02), strict=True):
        result = currents_for_field(field, wanted, p, coils.current_limits)
        assert not result.saturated and result.scale == 1.0
        made = field.unit_field(p[None])[0] @ result.currents
        assert np.linalg.norm(made - wanted) <= 1e-9 * np.linalg.norm(wanted)


def test_a_field_beyond_the_limits_gives_the_strongest_feasible_field_along_it(
    fitted, coils
) -> None:
    limits = coils.current_limits
    for p, wanted in zip(*_points_and_fields(10, 2, 0.15), strict=True):
        result = currents_for_field(fitted, wanted, p, limits)
        assert result.saturated and 0 < result.scale < 1
        assert np.abs(result.currents).max() <= limits.max() * (1 + 1e-12)
        assert np.max(np.abs(result.currents) / limits) == pytest.approx(1.0, abs=1e-12)
        made = fitted.unit_field(p[None])[0] @ result.currents
        np.testing.assert_allclose(made, result.scale * wanted, rtol=1e-9, atol=1e-13)


@pytest.mark.parametrize(
    ("wanted", "point"),
    [([np.nan, 0.0, 0.01], [0.0, 0.0, 0.0]), ([0.01, 0.0, 0.0], [0.0, np.inf, 0.0])],
)
def test_non_finite_requests_are_errors(fitted, coils, wanted, point) -> None:
    with pytest.raises(TwinError, match="must be 3 finite numbers") as error:
        currents_for_field(fitted, np.array(wanted), np.array(point), coils.current_limits)
    assert "\n" not in str(error.value)


def test_wrench_matches_magpylib_force_and_torque_on_a_dipole(coils, truth) -> None:
    """magpylib's getFT: its own rotated Circle objects and its own differencing."""
    currents = np.array([14.0, -9.0, 17.0])
    loops = []
    onto = [Rotation.from_rotvec([0, np.pi / 2, 0]), Rotation.from_rotvec([-np.pi / 2, 0, 0])]
    onto.append(Rotation.identity())
    for pair, current in zip(coils.pairs, currents, strict=True):
        f = pair_filaments(pair, coils.loops_axial, coils.loops_radial)
        for offset, radius, turns in zip(f.offsets, f.radii, f.turns, strict=True):
            centre = np.zeros(3)
            centre[pair.axis] = offset
            loops.append(
                magpylib.current.Circle(
                    position=centre,
                    orientation=onto[pair.axis],
                    diameter=2 * radius,
                    current=turns * current,
                )
            )
    positions = np.array([[0.04, -0.03, 0.02], [-0.055, 0.02, -0.03]])
    moments = check_moments(np.array([[0.012, 0.0, 0.0], [0.005, -0.007, 0.0085]]))
    forces, torques = magnet_wrench(*truth.field_and_gradient(positions, currents), moments)
    for k in range(2):
        dipole = magpylib.misc.Dipole(position=positions[k], moment=moments[k])
        f, t = magpylib.getFT(loops, dipole, eps=1e-6)
        f, t = np.sum(f, axis=0), np.sum(t, axis=0)  # one row per source
        assert np.linalg.norm(forces[k] - f) <= 1e-4 * np.linalg.norm(f)
        assert np.linalg.norm(torques[k] - t) <= 1e-4 * np.linalg.norm(t)


def test_force_is_the_gradient_of_the_dipole_energy(coils, truth, fitted) -> None:
    """F = ∇(μ·B) by differencing the scalar energy: the transpose of what F = (μ·∇)B does."""
    currents = np.array([-20.0, 12.0, 6.0])
    p = np.array([[0.05, 0.03, -0.02]])
    mu = np.array([[0.003, -0.011, 0.004]])
    for field in (truth, fitted):
        forces, _ = magnet_wrench(*field.field_and_gradient(p, currents), mu)
        h = 1e-5
        energy_slope = [
            (
                mu[0] @ field.field_and_gradient(p + h * e, currents)[0][0]
                - mu[0] @ field.field_and_gradient(p - h * e, currents)[0][0]
            )
            / (2 * h)
            for e in np.eye(3)
        ]
        np.testing.assert_allclose(
            forces[0], energy_slope, rtol=1e-4, atol=1e-4 * abs(forces).max()
        )


def test_body_wrench_is_minus_the_slope_of_the_energy_under_rigid_rotation(coils, truth) -> None:
    """Two magnets on one body: total torque about a point = -dU/dθ of turning the body
    about that point, U = -Σ μ·B. It fails if the force arms or the τ = μ × B term are wrong."""
    currents = np.array([18.0, -7.0, 11.0])
    centre = np.array([0.01, -0.02, 0.005])
    arms = np.array([[0.0, 0.004, 0.03], [0.0, -0.004, 0.026]])
    moments = check_moments(np.array([[0.0, 0.0, 0.012], [0.0, 0.006, 0.010]]))

    def energy(rotation: Rotation) -> float:
        b, _ = truth.field_and_gradient(centre + rotation.apply(arms), currents)
        return -float(np.sum(rotation.apply(moments) * b))

    b, g = truth.field_and_gradient(centre + arms, currents)
    forces, torques = magnet_wrench(b, g, moments)
    total_torque = (torques + np.cross(arms, forces)).sum(axis=0)  # about the centre
    h = 1e-5
    for axis in np.eye(3):
        slope = (
            energy(Rotation.from_rotvec(h * axis)) - energy(Rotation.from_rotvec(-h * axis))
        ) / (2 * h)
        assert abs(total_torque @ axis + slope) <= 1e-5 * np.linalg.norm(total_torque)


@pytest.mark.parametrize(
    "moments", [[[0.012, 0, 0], [0, 0, 0]], [[np.nan, 0, 0.01]], [[0.01, 0.0]], np.zeros((0, 3))]
)
def test_zero_or_malformed_moments_are_rejected_at_set_up(moments) -> None:
    with pytest.raises(TwinError) as error:
        check_moments(np.array(moments, dtype=float))
    assert "\n" not in str(error.value)
