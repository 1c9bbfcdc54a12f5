"""The tip camera renders what the tip would see: the wall in front of it and nothing
through it, a view that changes as the tube bends, the same frame a fresh render of the
same state gives, and one-line errors for options it cannot have."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin.cli import run_cli
from twin.design import load_design
from twin.model import names
from twin.model.chain import build_chain
from twin.model.mjcf import ModelOptions, build_spec
from twin.scenario.build import build_loop
from twin.scenario.schema import load_scenario
from twin.sensors.camera import TIP_CAMERA, CameraFrame, TipCamera

WALL_RGBA = [1.0, 0.0, 0.0, 1.0]
BEYOND_RGBA = [0.0, 1.0, 0.0, 1.0]


def camera_facing_a_wall(gap: float) -> tuple[TipCamera, mujoco.MjModel, mujoco.MjData]:
    """The straight long tube hanging down, a red wall `gap` below its tip camera and a green
    block 5 mm beyond the wall."""
    chain = build_chain(load_design("long"))
    spec = build_spec(chain, "long", ModelOptions("planar", "vertical"))
    camera = TipCamera()
    camera.edit_spec(spec)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lens = data.cam_xpos[model.camera(names.TIP_CAMERA).id].copy()
    for z, rgba, name in (
        (lens[2] - gap - 0.5e-3, WALL_RGBA, "wall"),
        (lens[2] - 6e-3, BEYOND_RGBA, "beyond"),
    ):
        spec.worldbody.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.02, 0.02, 0.5e-3],
            pos=[lens[0], lens[1], z],
            rgba=rgba,
            contype=0,
            conaffinity=0,
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera.initialize(model, data)
    return camera, model, data


def shares(image: np.ndarray) -> tuple[float, float]:
    """Share of pixels that are the wall's red, and the block's green."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return float(((r > 2 * g + 20) & (r > 2 * b + 20)).mean()), float((g > r + 40).mean())


def test_a_wall_0p3_mm_ahead_fills_the_image_and_hides_what_is_behind_it() -> None:
    camera, _, data = camera_facing_a_wall(0.3e-3)
    frame = camera.render(data.qpos.copy(), 0.0)
    red, green = shares(frame.image)
    assert red > 0.98 and green == 0.0
    camera.close()


def test_without_the_near_clip_the_camera_would_see_through_the_wall() -> None:
    """The check above could pass by accident: with MuJoCo's default near clip (znear 0.01
    of the compiler's extent) the same camera sees the green block through the wall."""
    camera, model, data = camera_facing_a_wall(0.3e-3)
    model.vis.map.znear = 0.01
    model.stat.extent = 0.2
    renderer = mujoco.Renderer(model, 200, 200)
    renderer.update_scene(data, camera=names.TIP_CAMERA)
    red, green = shares(renderer.render())
    assert green > 0.5 and red < 0.5
    renderer.close()
    camera.close()


CAMERA_SCENE = """rig = "feasibility"
name = "camera"
fidelity = "planar"
duration_s = 3
[control]
kind = "field"
points = [[0, 0, 0, 36], [3, 10, 0, 34]]
[stage]
start_mm = -45
schedule = [[0, -45], [1, -45], [3, -25]]
[[phantom]]
name = "artery"
placement = "horizontal"
[tip_camera]
strip_at_s = [1, 3]
"""


def test_a_frame_from_a_run_is_a_fresh_render_of_the_same_state_and_bending_changes_it(
    tmp_path: Path,
) -> None:
    path = tmp_path / "camera.toml"
    path.write_text(CAMERA_SCENE)
    loop = build_loop(load_scenario(path))
    seen: list[tuple[CameraFrame, np.ndarray]] = []

    def keep(sample) -> None:
        frame = sample.readings.latest(TIP_CAMERA)
        if frame is not None and abs(sample.truth.time - frame.time) < 1e-9:
            seen.append((frame, sample.truth.qpos))

    loop.run(3.0, on_sample=keep)
    assert all(TIP_CAMERA.name not in s.readings for s in loop.samples)  # not recorded
    fresh = TipCamera()
    fresh.initialize(loop.plant.model, mujoco.MjData(loop.plant.model))
    for frame, qpos in seen[:: max(1, len(seen) // 5)]:
        again = fresh.render(qpos, frame.time)
        assert np.array_equal(again.image, frame.image)
    first, last = seen[0][0].image.astype(int), seen[-1][0].image.astype(int)
    assert np.abs(first - last).mean() > 20  # the tip lifted and went in: a different view
    fresh.close()


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [
        ("[tip_camera]\nwidth = 0", "tip_camera.width"),
        ("[tip_camera]\nwidth = 201", "tip_camera.width"),
        ("[tip_camera]\nrate_hz = 500", "tip_camera.rate_hz"),
        ('[tip_camera]\ncamera = "nosuch"', "unknown key 'tip_camera.camera'"),
        ("[tip_camera]\nstrip_at_s = [99]", "after the run"),
    ],
)
def test_a_bad_camera_option_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: str, pattern: str
) -> None:
    path = tmp_path / "camera.toml"
    path.write_text(CAMERA_SCENE.replace("[tip_camera]\nstrip_at_s = [1, 3]", edit))
    capsys.readouterr()
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and pattern in lines[0], lines


def test_a_headless_run_writes_the_video_and_the_strip(tmp_path: Path) -> None:
    import imageio.v3 as iio

    path = tmp_path / "camera.toml"
    path.write_text(CAMERA_SCENE)
    assert run_cli(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    folder = tmp_path / "out" / "camera"
    frames = list(iio.imiter(folder / "tip_camera.mp4"))
    assert len(frames) == pytest.approx(3 * 200 / 7, abs=2) and frames[0].shape == (200, 200, 3)
    strip = iio.imread(folder / "tip_camera_strip.png")
    assert strip.shape[1] > 1.5 * strip.shape[0]  # two frames side by side
    assert "tip_camera_strip.png" in (folder / "report.md").read_text()
