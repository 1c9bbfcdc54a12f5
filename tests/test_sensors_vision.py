"""The stereo-vision stand-in: a noisy centreline cloud and its 4th-order fit (paper IV-A)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from twin.design.tube import load_design
from twin.model.chain import build_chain
from twin.model.mjcf import mount_position, mount_rotation
from twin.sensors import VISION, StereoVision, VisionConfig
from twin.sensors.vision import fit_centreline

CHAIN = build_chain(load_design("long"))


@dataclass(frozen=True)
class Frames:
    time: float
    link_positions: np.ndarray
    link_rotations: np.ndarray


def straight_tube() -> Frames:
    """Every link frame on the mount's axis: the tube hanging straight down."""
    rotation = mount_rotation("vertical")
    positions = mount_position(CHAIN, "vertical") + CHAIN.link_starts[:, None] * rotation[:, 0]
    return Frames(1.5, positions, np.tile(rotation, (len(CHAIN.links), 1, 1)))


def test_a_quartic_is_fitted_exactly():
    arcs = np.linspace(0.0, CHAIN.length, 50)
    u = arcs / CHAIN.length
    coefficients = np.array([[0, 0, 0.07], [0.01, 0, -0.07], [0.02, -0.01, 0], [0, 0.03, 0]])
    coefficients = np.vstack([coefficients, [-0.01, 0.002, 0.004]])
    points = (u[:, None] ** np.arange(5)) @ coefficients
    assert fit_centreline(arcs, points, CHAIN.length) == pytest.approx(coefficients, abs=1e-12)


def test_straight_tube_is_seen_with_its_tip_at_the_workspace_centre():
    vision = StereoVision(CHAIN, VisionConfig(noise=0.0))
    shape = vision.measure(straight_tube())
    assert shape.time == 1.5 and shape.points.shape == (50, 3)
    assert np.linalg.norm(shape.tip_position) < 1e-12


def test_noise_is_seeded_isotropic_and_of_the_configured_size():
    config = VisionConfig(points=2000, noise=0.5e-3, seed=7)
    truth = straight_tube()
    shape = StereoVision(CHAIN, config).measure(truth)
    again = StereoVision(CHAIN, config).measure(truth)
    assert np.array_equal(shape.points, again.points)
    clean = StereoVision(CHAIN, VisionConfig(points=2000, noise=0.0)).measure(truth).points
    assert np.std(shape.points - clean, axis=0) == pytest.approx([0.5e-3] * 3, rel=0.06)


def test_is_a_loop_sensor():
    vision = StereoVision(CHAIN, VisionConfig(rate_hz=25.0))
    assert (vision.channel, vision.rate_hz) == (VISION, 25.0)
