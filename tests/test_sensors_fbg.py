"""The FBG fibre and its reconstruction on analytic input (paper IV-B-1, DOMAIN §4)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np
import pytest

from twin.design.tube import load_design
from twin.errors import TwinError
from twin.model import names
from twin.model.chain import build_chain
from twin.model.mjcf import ModelOptions, build_spec, mount_position, mount_rotation
from twin.sensors import Calibration, FbgConfig, FbgSensor, Fibre, ShapeReconstruction
from twin.sensors.centreline import gauge_curvatures
from twin.sensors.fbg import FbgMeasurement, bragg_wavelengths, core_strains
from twin.sensors.reconstruction import station_curvatures

DESIGN = load_design("long")
CHAIN = build_chain(DESIGN)
FIBRE = Fibre.from_design(DESIGN)
BASE_ROTATION = mount_rotation("vertical")
BASE_POSITION = mount_position(CHAIN, "vertical")


@dataclass(frozen=True)
class Frames:
    time: float
    link_positions: np.ndarray
    link_rotations: np.ndarray


def arc_position(curvature: np.ndarray, arc: float) -> np.ndarray:
    """A circular arc from the base frame, bending towards `curvature` in the local (y, z)."""
    k = np.linalg.norm(curvature)
    normal = curvature / k
    local = np.array([np.sin(k * arc) / k, *(normal * (1 - np.cos(k * arc)) / k)])
    return BASE_POSITION + BASE_ROTATION @ local


def test_sensitivities_are_the_fibres():
    """≈ 1.2 pm per µε and ≈ 10 pm/K at 1550 nm (DOMAIN §4)."""
    one = replace(FIBRE, bragg_wavelengths=(1550e-9,) * 4)
    rest = bragg_wavelengths(one, np.zeros((4, 4)), 0.0)
    per_microstrain = bragg_wavelengths(one, np.full((4, 4), 1e-6), 0.0) - rest
    per_kelvin = bragg_wavelengths(one, np.zeros((4, 4)), 1.0) - rest
    assert per_microstrain == pytest.approx(1.209e-12, rel=1e-3)
    assert per_kelvin == pytest.approx(10e-12, rel=1e-9)


def test_curvature_round_trip_rejects_common_mode():
    """Pre-tension, temperature and a fibre roll do not disturb the recovered curvature."""
    curvatures = np.array([[3.0, -1.0], [0.0, 6.0], [-4.0, 2.0], [8.0, 8.0]])
    twist = np.array([0.3, 0.4, 0.5, 0.6])
    strains = core_strains(FIBRE, curvatures, twist, axial_strain=2e-4)
    wavelengths = bragg_wavelengths(FIBRE, strains, temperature_change=7.0)
    assert station_curvatures(FIBRE, wavelengths, twist) == pytest.approx(curvatures, abs=1e-9)


def test_core_on_the_inside_of_the_bend_is_shortened():
    strains = core_strains(FIBRE, np.array([[5.0, 0.0]] * 4), np.zeros(4), 0.0)
    assert strains[0, 0] == 0.0  # the centre core
    assert strains[0, 1] == pytest.approx(-DESIGN.fibre_core_radius * 5.0)  # core at 0°: +y


def test_constant_curvature_arc_is_reconstructed_exactly():
    """Equal curvature at every station gives a circular arc; the Bishop integration is exact
    for it, with temperature drift, pre-tension and a known fibre roll on top."""
    curvature = np.array([4.0, -3.0])  # 1/m: 5 /m, 20° over the 70 mm tube
    config = FbgConfig(noise=0.0, twist_offset=0.7, temperature_drift=0.2, axial_strain=1e-4)
    sensor = FbgSensor(CHAIN, FIBRE, config)
    wavelengths = sensor.wavelengths(np.tile(curvature, (4, 1)), time=10.0)
    reconstruction = ShapeReconstruction(
        FIBRE, CHAIN.length, BASE_POSITION, BASE_ROTATION, Calibration(twist_offset=0.7)
    )
    shape = reconstruction.shape(FbgMeasurement(10.0, wavelengths))
    expected = np.array([arc_position(curvature, s) for s in shape.arcs])
    assert np.abs(shape.positions - expected).max() < 1e-9
    assert np.linalg.norm(shape.tip_position - arc_position(curvature, CHAIN.length)) < 1e-6
    turned = np.linalg.norm(curvature) * CHAIN.length
    assert shape.tip_rotation[:, 0] @ BASE_ROTATION[:, 0] == pytest.approx(np.cos(turned))


def test_gauge_curvature_of_the_chain_is_joint_angle_over_a_segment():
    """Every y-primary joint at β and z-primary joint at γ: κ = (γ, −β) / 2p everywhere."""
    model = build_spec(CHAIN, "long", ModelOptions("spherical", "vertical")).compile()
    data = mujoco.MjData(model)
    beta, gamma = 0.01, -0.02
    for j, flexure in enumerate(CHAIN.flexures):
        name, angle = ("beta", beta) if flexure.primary == "y" else ("gamma", gamma)
        data.qpos[model.jnt_qposadr[model.joint(f"f{j:02d}_{name}").id]] = angle
    mujoco.mj_kinematics(model, data)
    links = [model.body(names.link(j)).id for j in range(len(CHAIN.links))]
    frames = Frames(0.0, data.xpos[links], data.xmat[links].reshape(-1, 3, 3))
    stations = np.asarray(CHAIN.fibre_stations)
    curvatures = gauge_curvatures(frames, CHAIN.link_starts, stations, 2 * CHAIN.pitch)
    expected = np.array([gamma, -beta]) / (2 * CHAIN.pitch)
    assert curvatures == pytest.approx(np.tile(expected, (4, 1)), rel=1e-4)


def test_noise_is_seeded_and_about_one_picometre():
    sensor = FbgSensor(CHAIN, FIBRE, FbgConfig(seed=3))
    again = FbgSensor(CHAIN, FIBRE, FbgConfig(seed=3))
    flat = np.zeros((4, 2))
    samples = np.array([sensor.wavelengths(flat, 0.0) for _ in range(500)])
    assert np.array_equal(samples[0], again.wavelengths(flat, 0.0))
    assert np.std(samples - samples.mean(axis=0)) == pytest.approx(1e-12, rel=0.05)


def test_stations_must_leave_room_for_the_gauge():
    near_base = replace(FIBRE, stations=(0.5e-3, 26e-3, 43e-3, 61e-3))
    with pytest.raises(TwinError, match="station_arc_mm"):
        FbgSensor(CHAIN, near_base)


def _bishop_in_numpy(steps, curvatures, base_position, base_rotation):
    """The Bishop-frame integration as numpy wrote it before it was compiled: the reference."""
    omega = np.zeros((*curvatures.shape[:2], 3))
    omega[..., 1] = -curvatures[..., 1]
    omega[..., 2] = curvatures[..., 0]
    theta = steps[None, :, None] * omega
    t = np.linalg.norm(theta, axis=-1)[..., None, None]
    a = np.sinc(t / np.pi)
    b = 0.5 * np.sinc(t / (2 * np.pi)) ** 2
    c = np.divide(1 - a, t**2, out=np.full_like(t, 1 / 6), where=t > 0)
    hat = np.zeros((*theta.shape[:-1], 3, 3))
    hat[..., 0, 1], hat[..., 0, 2], hat[..., 1, 2] = -theta[..., 2], theta[..., 1], -theta[..., 0]
    hat = hat - np.swapaxes(hat, -1, -2)
    squared = hat @ hat
    turns = np.eye(3) + a * hat + b * squared
    advances = (np.eye(3) + b * hat + c * squared)[..., :, 0]
    batch, count = curvatures.shape[:2]
    rotations = np.empty((batch, count + 1, 3, 3))
    positions = np.empty((batch, count + 1, 3))
    rotations[:, 0], positions[:, 0] = base_rotation, base_position
    for m in range(count):
        positions[:, m + 1] = positions[:, m] + steps[m] * np.einsum(
            "bij,bj->bi", rotations[:, m], advances[:, m]
        )
        rotations[:, m + 1] = rotations[:, m] @ turns[:, m]
    return positions, rotations


def test_compiled_bishop_integration_matches_the_numpy_one() -> None:
    from twin.sensors.reconstruction import integrate_bishop

    rng = np.random.default_rng(5)
    steps = np.full(200, 0.5e-3)
    curvatures = rng.normal(0.0, 20.0, (3, 200, 2))
    curvatures[0, :50] = 0.0  # straight: t = 0 exactly
    base = mount_rotation("horizontal45")
    expected = _bishop_in_numpy(steps, curvatures, np.array([0.01, -0.02, 0.03]), base)
    got = integrate_bishop(steps, curvatures, np.array([0.01, -0.02, 0.03]), base)
    np.testing.assert_allclose(got[0], expected[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(got[1], expected[1], rtol=0, atol=1e-14)


def test_rotation_vectors_match_scipy() -> None:
    from scipy.spatial.transform import Rotation

    from twin.sensors.centreline import rotation_vectors

    rng = np.random.default_rng(8)
    directions = rng.normal(size=(300, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    vectors = directions * 10.0 ** rng.uniform(-9, np.log10(1.5), (300, 1))  # up to 86°
    vectors[0] = 0.0
    matrices = Rotation.from_rotvec(vectors).as_matrix()
    np.testing.assert_allclose(rotation_vectors(matrices), vectors, rtol=1e-12, atol=1e-15)
    wide = Rotation.from_rotvec([[0.0, 3.0, 0.0], [2.0, -1.0, 0.5]]).as_matrix()  # > 90°
    np.testing.assert_allclose(
        rotation_vectors(wide), Rotation.from_matrix(wide).as_rotvec(), atol=1e-15
    )
