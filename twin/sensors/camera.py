"""The tip camera: the 0.91 mm miniature camera in the tube's working channel (paper IV-C,
Fig. 9), rendered from the scene the plant steps, with the endoscope's LED beside it.

At this scale MuJoCo's defaults see through walls: its near clip is `visual.map.znear` times
the model's extent, and the compiler's extent (half the scene's size) put it 1–4 mm in front
of the lens (DOMAIN.md §6). The camera sets both explicitly, so a wall 0.3 mm away fills the
image; and a headlight lights nothing inside a lumen, so a light rides on the tip."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin.loop import Channel
from twin.model import names
from twin.plant import PlantState

SCENE_EXTENT = 0.1  # m: PaCMag's workspace is 130 mm across
NEAR_CLIP = 1e-4  # m in front of the lens
FAR_CLIP = 0.5  # m


@dataclass(frozen=True)
class CameraFrame:
    """One rendered image."""

    time: float  # s
    image: np.ndarray  # (height, width, 3) uint8 RGB, row 0 at the top
    camera: str  # the MJCF camera it came from


TIP_CAMERA: Channel[CameraFrame] = Channel(names.TIP_CAMERA, recorded=False)


@dataclass(frozen=True)
class TipCameraConfig:
    width: int = 200  # pixels
    height: int = 200
    rate_hz: float = 30.0
    light: bool = True  # the endoscope's LED


class TipCamera:
    """The `Sensor` of the loop: the tube's tip camera (`names.TIP_CAMERA`, built with the
    tube, looking along its axis with the design's field of view), rendered at its rate."""

    def __init__(self, config: TipCameraConfig = TipCameraConfig()) -> None:
        self.config = config
        self.channel = TIP_CAMERA
        self.rate_hz = config.rate_hz
        self._renderer: mujoco.Renderer | None = None
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        spec.stat.extent = SCENE_EXTENT
        spec.visual.map.znear = NEAR_CLIP / SCENE_EXTENT
        spec.visual.map.zfar = FAR_CLIP / SCENE_EXTENT
        if not self.config.light:
            return
        camera = next(c for c in spec.cameras if c.name == names.TIP_CAMERA)
        tip = camera.parent
        tip.add_light(
            name=names.TIP_LIGHT,
            pos=camera.pos,
            dir=[1, 0, 0],  # along the tube, as the camera looks
            type=mujoco.mjtLightType.mjLIGHT_SPOT,
            cutoff=60.0,  # degrees, always
            exponent=2.0,
            diffuse=[0.9, 0.9, 0.85],
            specular=[0.2, 0.2, 0.2],
            attenuation=[1.0, 0.0, 0.0],
            castshadow=False,
        )

    def initialize(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.close()
        self._renderer = mujoco.Renderer(model, self.config.height, self.config.width)
        self._model, self._data = model, data

    def reset(self) -> None:
        pass

    def measure(self, truth: PlantState) -> CameraFrame:
        return self._frame(truth.time)

    def skip(self, time: float) -> None:
        pass  # a render draws no noise: an unseen frame is simply not rendered

    def render(self, qpos: np.ndarray, time: float) -> CameraFrame:
        """A fresh render of the scene at `qpos`. It writes the data it was initialised on:
        give it a spare MjData, not the plant's."""
        assert self._data is not None, "initialize() first"
        self._data.qpos[:] = qpos
        mujoco.mj_forward(self._model, self._data)
        return self._frame(time)

    def _frame(self, time: float) -> CameraFrame:
        assert self._renderer is not None and self._data is not None, "initialize() first"
        self._renderer.update_scene(self._data, camera=names.TIP_CAMERA)
        return CameraFrame(time, self._renderer.render(), names.TIP_CAMERA)

    def close(self) -> None:
        """Free the GL context (a Renderer's is freed when it is collected, too)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
