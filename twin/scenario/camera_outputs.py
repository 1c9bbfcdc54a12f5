"""What a headless run writes of its tip camera: the video, streamed frame by frame as the
loop renders them (frames are not kept in the record: 120 kB each), and a strip of frames at
chosen instants for the report (paper Fig. 9), re-rendered from the recorded states."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
from matplotlib.figure import Figure

from twin.loop import Sample
from twin.scenario.schema import TipCameraSection
from twin.sensors.camera import CameraFrame

STRIP_FRAMES = 6  # when the scenario names no instants


class VideoRecorder:
    """Appends each tip-camera frame it is given (`SimLoop.watch`) to an H.264 video."""

    def __init__(self, path: Path, fps: float) -> None:
        self._writer = imageio.get_writer(
            path, fps=fps, codec="libx264", quality=7, macro_block_size=1, ffmpeg_log_level="error"
        )

    def __call__(self, frame: CameraFrame) -> None:
        self._writer.append_data(frame.image)

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self._writer.close()


def strip_frames(
    section: TipCameraSection,
    model: mujoco.MjModel,
    samples: Sequence[Sample],
    instants: Sequence[float],
) -> list[CameraFrame]:
    """The tip camera's view at the recorded sample nearest each instant."""
    camera = section.sensor()
    camera.initialize(model, mujoco.MjData(model))
    times = np.array([s.truth.time for s in samples])
    try:
        return [
            camera.render(samples[k].truth.qpos, float(times[k]))
            for k in (int(np.argmin(np.abs(times - t))) for t in instants)
        ]
    finally:
        camera.close()


def default_instants(section: TipCameraSection, duration: float) -> list[float]:
    if section.strip_at_s:
        return list(section.strip_at_s)
    return np.linspace(0, duration, STRIP_FRAMES).tolist()


def strip_png(frames: Sequence[CameraFrame]) -> bytes:
    figure = Figure(figsize=(1.8 * len(frames), 2.1))
    for k, frame in enumerate(frames):
        ax = figure.add_subplot(1, len(frames), k + 1)
        ax.imshow(frame.image)
        ax.set_title(f"t = {frame.time:.2f} s", fontsize=8)
        ax.axis("off")
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()
