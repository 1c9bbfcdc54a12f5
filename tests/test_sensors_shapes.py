"""FBG reconstruction, stereo vision and calibration on real MuJoCo shapes of the long tube,
hanging vertically under gravity with a variety of tip moments (paper IV-A, IV-B-1)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np
import pytest

from twin.design.tube import load_design
from twin.model import names
from twin.model.chain import build_chain
from twin.model.mjcf import ModelOptions, build_spec
from twin.sensors import (
    FbgConfig,
    FbgSensor,
    Fibre,
    ShapeReconstruction,
    StereoVision,
    VisionConfig,
    calibrate,
)

DESIGN = load_design("long")
CHAIN = build_chain(DESIGN)
FIBRE = Fibre.from_design(DESIGN)
# Up to 3.5 times the moment that puts a flexure on its stop (5.8e-5 N·m, DOMAIN §1), in six
# directions across the hanging tube: from gentle bends to the tube on its stops.
MOMENTS = [
    magnitude * np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    for magnitude in (3e-5, 6e-5, 1e-4, 2e-4)
    for azimuth in np.linspace(0, 2 * np.pi, 6, endpoint=False)
]
SETTLE = 2.0  # s, many times 1/ω1 with the model's critical damping


@dataclass(frozen=True)
class Frames:
    """The part of `PlantState` the sensors read, straight from MuJoCo."""

    time: float
    link_positions: np.ndarray
    link_rotations: np.ndarray
    tip_position: np.ndarray


@pytest.fixture(scope="module")
def shapes() -> list[Frames]:
    model = build_spec(CHAIN, "long", ModelOptions("spherical", "vertical")).compile()
    data = mujoco.MjData(model)
    links = [model.body(names.link(j)).id for j in range(len(CHAIN.links))]
    tip = model.site(names.TIP).id
    settled = []
    for moment in MOMENTS:
        mujoco.mj_resetData(model, data)
        data.xfrc_applied[links[-1], 3:] = moment
        while data.time < SETTLE:
            mujoco.mj_step(model, data)
        assert np.abs(data.qvel).max() < 1e-4
        assert not any(w.number for w in data.warning)
        settled.append(
            Frames(
                float(data.time),
                data.xpos[links].copy(),
                data.xmat[links].reshape(-1, 3, 3).copy(),
                data.site_xpos[tip].copy(),
            )
        )
    return settled


def reconstruction_for(shape: Frames) -> ShapeReconstruction:
    """The base frame is a fixed calibration input: the first link's pose."""
    return ShapeReconstruction(
        FIBRE, CHAIN.length, shape.link_positions[0], shape.link_rotations[0]
    )


def tip_errors(reconstruction: ShapeReconstruction, sensor: FbgSensor, shapes) -> np.ndarray:
    return np.array(
        [
            np.linalg.norm(reconstruction.shape(sensor.measure(s)).tip_position - s.tip_position)
            for s in shapes
        ]
    )


def test_shapes_span_gentle_bends_to_the_stops(shapes):
    deflections = [np.linalg.norm(s.tip_position) for s in shapes]  # straight tip at origin
    assert min(deflections) < 5e-3 and max(deflections) > 15e-3


def test_fbg_tip_error_with_one_picometre_noise_is_under_a_millimetre(shapes):
    """Between four stations the curvature is interpolated: that, not the 1 pm noise
    (≈ 0.02 /m of curvature), is what the tip error is made of (DOMAIN §4)."""
    reconstruction = reconstruction_for(shapes[0])
    noisy = tip_errors(reconstruction, FbgSensor(CHAIN, FIBRE, FbgConfig(noise=1e-12)), shapes)
    clean = tip_errors(reconstruction, FbgSensor(CHAIN, FIBRE, FbgConfig(noise=0.0)), shapes)
    assert noisy.mean() < 1e-3
    assert noisy.mean() - clean.mean() < 0.1 * clean.mean() + 2e-5


def test_temperature_drift_does_not_move_the_shape(shapes):
    reconstruction = reconstruction_for(shapes[0])
    warm = FbgSensor(CHAIN, FIBRE, FbgConfig(noise=0.0, temperature_drift=0.5))
    cold = FbgSensor(CHAIN, FIBRE, FbgConfig(noise=0.0))
    assert tip_errors(reconstruction, warm, shapes) == pytest.approx(
        tip_errors(reconstruction, cold, shapes), abs=1e-9
    )


def test_vision_fit_without_noise_is_exact_to_a_tenth_of_a_millimetre(shapes):
    vision = StereoVision(CHAIN, VisionConfig(noise=0.0))
    errors = [np.linalg.norm(vision.measure(s).tip_position - s.tip_position) for s in shapes]
    assert max(errors) < 1e-4


def test_vision_fit_with_half_a_millimetre_noise(shapes):
    """A fourth-order fit through 50 points: the tip, an end point, is the least certain."""
    vision = StereoVision(CHAIN, VisionConfig(noise=0.5e-3))
    errors = [np.linalg.norm(vision.measure(s).tip_position - s.tip_position) for s in shapes]
    assert np.mean(errors) < 0.7e-3


def test_calibration_recovers_injected_twist_and_gain(shapes):
    """Register a rolled, twisted fibre that follows only 80 % of the tube's curvature to
    noisy vision, from the open-loop shapes (paper IV-B-1)."""
    installed = FbgConfig(twist_offset=0.6, twist_rate=3.0, curvature_transfer=0.8)
    sensor = FbgSensor(CHAIN, FIBRE, installed)
    vision = StereoVision(CHAIN, VisionConfig(noise=0.5e-3))
    pairs = [(sensor.measure(s), vision.measure(s)) for s in shapes]
    uncalibrated = reconstruction_for(shapes[0])
    found = calibrate(uncalibrated, pairs)
    assert found.twist_offset == pytest.approx(0.6, abs=0.03)
    assert found.twist_rate == pytest.approx(3.0, abs=1.0)
    # The gain also absorbs the interpolation's own slight underestimate of curvature.
    assert found.curvature_gain * 0.8 == pytest.approx(1.0, abs=0.03)
    calibrated = replace(uncalibrated, calibration=found)
    before = tip_errors(uncalibrated, sensor, shapes).mean()
    after = tip_errors(calibrated, sensor, shapes).mean()
    assert after < 1e-3 and after < before / 10
