"""The rendered stereo rig (paper IV-A): two orthogonal cameras, the tube segmented in each,
a 4th-order polynomial per view, triangulated with the model's projection matrices. It
recovers known bent shapes, its calibration errors move the estimate as the geometry says,
and scenarios choose it or the ideal stand-in by name."""

from __future__ import annotations

import functools
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin.design import load_design
from twin.errors import TwinError
from twin.model import names
from twin.model.chain import build_chain
from twin.model.mjcf import Configuration, ModelOptions, build_spec, mount_rotation
from twin.paths import SCENARIOS
from twin.quasistatic import QuasiStaticModel, uniform_field
from twin.scenario.build import build_loop
from twin.scenario.schema import load_scenario
from twin.sensors import VISION, RenderedStereo, RenderedStereoConfig, StereoVision
from twin.sensors.stereo import STEREO_CAMERAS, project, triangulate

CHAIN = build_chain(load_design("long"), magnet_count=2)
# (configuration, field T): bent 24 mm sideways and up; the closed loops' horizontal45
BENT: list[tuple[Configuration, tuple[float, ...]]] = [
    ("vertical", (0.01, 0.01, 0.0)),
    ("horizontal45", (0.0, 0.01, -0.01)),
]


def rig(
    configuration: Configuration, config: RenderedStereoConfig | None = None
) -> tuple[RenderedStereo, mujoco.MjModel]:
    spec = build_spec(CHAIN, "long", ModelOptions("spherical", configuration))
    stereo = RenderedStereo(CHAIN, configuration, config or RenderedStereoConfig())
    stereo.edit_spec(spec)
    model = spec.compile()
    stereo.initialize(model, mujoco.MjData(model))
    return stereo, model


@functools.cache
def bent(
    configuration: Configuration, field: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """qpos of the quasi-static shape in `field`, its tip and its segment ends (the truth)."""
    q = QuasiStaticModel(CHAIN, "spherical", configuration).solve(uniform_field(np.array(field))).q
    _, model = rig(configuration)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    segments = [model.site(names.segment(k)).id for k in range(len(CHAIN.segment_arcs()))]
    return q, data.site_xpos[model.site(names.TIP).id].copy(), data.site_xpos[segments].copy()


@pytest.mark.parametrize(("configuration", "field"), BENT)
def test_a_known_bent_shape_is_recovered_within_half_a_millimetre(configuration, field) -> None:
    q, tip, segments = bent(configuration, field)
    stereo, _ = rig(configuration)
    shape = stereo.render(q, 2.0)
    assert shape is not None and shape.time == 2.0
    straight = segments[-1] - (CHAIN.length * mount_rotation(configuration)[:, 0])
    assert np.linalg.norm(tip - straight) > 15e-3  # truly bent
    assert np.linalg.norm(shape.tip_position - tip) < 0.5e-3
    errors = np.linalg.norm(shape.positions_at(CHAIN.segment_arcs()) - segments, axis=1)
    assert errors.mean() < 0.2e-3 and errors.max() < 0.5e-3
    stereo.close()


def test_the_projection_matrices_are_the_rendered_cameras() -> None:
    """The model's cameras projected by P land on the tube's pixels, at the image centreline."""
    q, _, segments = bent(*BENT[1])
    stereo, model = rig(BENT[1][0])
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    for k, camera in enumerate(stereo.cameras):
        mask = stereo.segment(camera.name, data)
        pixels = project(camera.true_projection, segments[1:-1])
        assert mask[pixels[:, 1].astype(int), pixels[:, 0].astype(int)].all()
        curve = stereo.image_curve(mask, k)
        assert curve is not None
        assert np.abs(curve(pixels[:, 0]) - pixels[:, 1]).max() < 0.5  # pixels
    stereo.close()


def test_the_views_look_across_the_tube_in_both_configurations() -> None:
    """Neither camera sees the tube end-on: vertical — both horizontal; horizontal — front
    and top."""
    cases: list[tuple[Configuration, tuple[list[int], list[int]]]] = [
        ("vertical", ([0, 1, 0], [-1, 0, 0])),
        ("horizontal", ([0, 1, 0], [0, 0, -1])),
    ]
    for configuration, sides in cases:
        stereo, model = rig(configuration)
        tube = mount_rotation(configuration)[:, 0]
        for name, side in zip(STEREO_CAMERAS, sides, strict=True):
            rotation = np.zeros(9)
            mujoco.mju_quat2Mat(rotation, model.cam_quat[model.camera(name).id])
            view = -rotation.reshape(3, 3)[:, 2]
            assert view == pytest.approx(side, abs=1e-12)
            assert abs(view @ tube) < 1e-12
        stereo.close()


def test_a_camera_translation_error_moves_the_estimate_by_that_translation() -> None:
    """Both cameras believed 1 mm off along the same vector: the rig is a translated copy of
    the real one, so every triangulated point moves by that vector, and the tip is the
    moved curve at the arc the moved first point puts it at (arcs run from the holder)."""
    configuration, field = BENT[0]
    q, _, _ = bent(configuration, field)
    stereo, _ = rig(configuration)
    clean = stereo.render(q, 0.0)
    shift = np.array([0.6e-3, -0.5e-3, 0.6e-3])
    stereo.use_poses([(c.position + shift, c.rotation) for c in stereo.cameras])
    moved = stereo.render(q, 0.0)
    assert clean is not None and moved is not None
    assert moved.points - clean.points == pytest.approx(
        np.tile(shift, (len(clean.points), 1)), abs=2e-5
    )
    # the first point, seen from the holder, is that much farther along: so is every arc
    further = moved.arcs[0] - clean.arcs[0]
    assert moved.arcs - clean.arcs == pytest.approx(np.full(len(clean.arcs), further), abs=1e-9)
    expected = clean.positions_at(np.array([CHAIN.length - further]))[0] + shift
    assert moved.tip_position == pytest.approx(expected, abs=2e-5)
    stereo.close()


def test_a_seeded_calibration_error_moves_the_estimate_as_its_geometry_predicts() -> None:
    """Rotation and translation errors drawn from the seed: the measured centreline moves
    onto the curve that triangulating the true centreline's pixels with the believed
    cameras gives."""
    configuration, field = BENT[1]
    q, _, _ = bent(configuration, field)
    config = RenderedStereoConfig(calibration_rotation=1e-3, calibration_translation=0.5e-3, seed=3)
    stereo, _ = rig(configuration, config)
    again, _ = rig(configuration, config)
    assert all(
        np.array_equal(a.assumed_rotation, b.assumed_rotation)
        for a, b in zip(stereo.cameras, again.cameras, strict=True)
    )
    clean, _ = rig(configuration)
    shape, exact = stereo.render(q, 0.0), clean.render(q, 0.0)
    assert shape is not None and exact is not None
    c1, c2 = stereo.cameras
    line = exact.positions_at(np.linspace(0.0, CHAIN.length, 2000))  # the clean rig's: ~0.1 mm
    pixels = [project(c.true_projection, line) for c in (c1, c2)]
    believed = triangulate(c1.projection, c2.projection, *pixels)  # where the rig puts it
    predicted = np.linalg.norm(believed - line, axis=1).mean()
    assert predicted > 0.5e-3  # the error matters: ~1 mm here
    arcs = np.linspace(0.0, CHAIN.length, 50)
    moved = np.linalg.norm(shape.positions_at(arcs) - exact.positions_at(arcs), axis=1)
    assert moved.mean() == pytest.approx(predicted, rel=0.1)
    # and onto that curve, to within what pairing the views by a wrong epipolar geometry adds
    nearest = np.linalg.norm(shape.points[:, None] - believed[None], axis=2).min(axis=1)
    assert nearest.max() < 0.2 * predicted
    for s in (stereo, again, clean):
        s.close()


def test_lens_distortion_and_noise_degrade_the_estimate_gracefully_and_repeatably() -> None:
    configuration, field = BENT[0]
    q, tip, _ = bent(configuration, field)
    errors = []
    for k1 in (0.0, 0.5, 1.0):
        stereo, _ = rig(configuration, RenderedStereoConfig(distortion_k1=k1))
        shape = stereo.render(q, 0.0)
        assert shape is not None
        errors.append(np.linalg.norm(shape.tip_position - tip))
        stereo.close()
    assert errors[0] < errors[1] < errors[2] < 3e-3
    stereo, _ = rig(configuration, RenderedStereoConfig(noise=0.5e-3, seed=4))
    first = stereo.render(q, 0.0)
    stereo.reset()
    repeat = stereo.render(q, 0.0)
    assert first is not None and repeat is not None
    assert np.array_equal(first.points, repeat.points)
    assert 0 < np.linalg.norm(first.tip_position - tip) < 1.5e-3
    stereo.close()


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("width", 10),
        ("height", 480.0),
        ("rate_hz", 0.0),
        ("noise", -1e-3),
        ("distortion_k1", float("nan")),
    ],
)
def test_a_bad_option_is_one_line_naming_it(option: str, value: object) -> None:
    with pytest.raises(TwinError, match=f"^stereo {option} = ") as raised:
        RenderedStereoConfig(**{option: value})  # type: ignore[arg-type]
    assert "\n" not in str(raised.value)


def test_a_scenario_names_its_vision_and_refuses_others(tmp_path: Path) -> None:
    text = (SCENARIOS / "closed_square_rig_6Hz.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('vision = "rendered"', 'vision = "fancy"'))
    with pytest.raises(TwinError, match=r"sensors\.vision") as raised:
        load_scenario(bad)
    assert "\n" not in str(raised.value)
    assert load_scenario(SCENARIOS / "closed_square_rig_6Hz.toml").sensors.vision == "rendered"


def test_a_rig_like_loop_sees_through_the_rendered_rig() -> None:
    loop = build_loop(load_scenario(SCENARIOS / "closed_line_rig_100Hz.toml"))
    vision = next(s for s in loop.sensors if s.channel == VISION)
    assert isinstance(vision, RenderedStereo)
    assert sum(s.channel == VISION for s in loop.sensors) == 1
    loop.run(0.5)
    seen = [(s.truth.tip_position, s.readings.latest(VISION)) for s in loop.samples]
    errors = [np.linalg.norm(v.tip_position - t) for t, v in seen if v is not None]
    assert len(errors) == len(seen) and np.mean(errors) < 1.5e-3  # 0.5 mm noise per column


def test_the_ideal_stand_in_is_kept_where_a_scenario_asks_for_it(tmp_path: Path) -> None:
    path = tmp_path / "ideal.toml"
    text = (SCENARIOS / "closed_line_rig_100Hz.toml").read_text()
    path.write_text(text.replace('vision = "rendered"', 'vision = "ideal"'))
    loop = build_loop(load_scenario(path))
    assert isinstance(next(s for s in loop.sensors if s.channel == VISION), StereoVision)
    model = loop.plant.model
    assert all(
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, n) == -1 for n in STEREO_CAMERAS
    )
