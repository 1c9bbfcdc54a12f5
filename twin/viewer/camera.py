"""The tip camera in the viewer: its newest frame and its pose, handed from the sim thread to
the drawing in one immutable record, and the GL context that lets a thread render it.

The frame is the loop's own reading (`SimLoop.watch(TIP_CAMERA, ...)` on the sim thread, which
already rendered it inside the tick): the viewer renders nothing of its own, so a frame costs
the sim only its JPEG encoding when it is shown (~0.3-0.5 ms at 200×200, at most FRAME_HZ a
second). The render inside the tick is the camera's real cost (`twin bench camera`: ~10 ms
with the phantom in view, on this 2-core machine's software GL). The panel's image is
replaced as frames come, not at the scene's frames: those are drawn between chunks of ticks,
and chunks holding a few renders ended too seldom (11-18 images/s with the sim at 1.7-2.3×
real time; from the watcher, 30 at 1.5×: min(FRAME_HZ, camera rate × real-time factor)).

An EGL context is current on one thread at a time, and `mujoco.Renderer` makes its context
current on the thread that builds it: a session built on one thread (the caller, a GUI
callback) and run on the sim thread must let go of it first (`release_gl_context`), or the
sim thread's first render fails with EGL_BAD_ACCESS.
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from twin.loop import SimLoop
from twin.model import names
from twin.sensors.camera import TIP_CAMERA, CameraFrame, TipCamera

# MuJoCo's cameras look along their frame's -z with +y up; viser's frustum looks along +z
# with -y up (OpenCV's): the same frame turned half a turn about x (DOMAIN.md §6).
MUJOCO_TO_VISER = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraView:
    """The tip camera at one snapshot: its newest frame (None before the first) and where the
    camera is now, in viser's convention (looking along +z), copied on the sim thread."""

    frame: CameraFrame | None
    position: np.ndarray  # (3,) m, world
    wxyz: np.ndarray  # (4,) the frustum's orientation


def tip_camera(loop: SimLoop) -> TipCamera | None:
    """The loop's tip-camera sensor, if its scenario has one."""
    return next((s for s in loop.sensors if isinstance(s, TipCamera)), None)


def camera_view(data: mujoco.MjData, camera_id: int, frame: CameraFrame | None) -> CameraView:
    """The camera's pose now, from the plant's data: call it on the sim thread only."""
    rotation = data.cam_xmat[camera_id].reshape(3, 3) @ MUJOCO_TO_VISER
    wxyz = np.empty(4)
    mujoco.mju_mat2Quat(wxyz, rotation.ravel())
    return CameraView(frame, data.cam_xpos[camera_id].copy(), wxyz)


def camera_id(model: mujoco.MjModel) -> int:
    return int(model.camera(names.TIP_CAMERA).id)


def camera_shape(loop: SimLoop) -> tuple[float, float] | None:
    """The loop's tip camera's (vertical field of view in rad, width / height), if any."""
    camera = tip_camera(loop)
    if camera is None:
        return None
    fovy = float(loop.plant.model.cam_fovy[camera_id(loop.plant.model)])
    return float(np.radians(fovy)), camera.config.width / camera.config.height


class LatestFrame:
    """The newest frame of one loop's tip camera: the loop's watcher (sim thread) replaces one
    reference, so a reader gets a whole frame or the one before; and tells `listener`, if
    one is set, on the sim thread, inside the tick."""

    def __init__(self) -> None:
        self.frame: CameraFrame | None = None
        self.listener: Callable[[CameraFrame], None] | None = None

    def __call__(self, frame: CameraFrame) -> None:
        self.frame = frame
        if self.listener is not None:
            self.listener(frame)


# One slot per loop, made on the loop's first showing: a loop keeps its watchers for good.
_SLOTS: weakref.WeakKeyDictionary[SimLoop, LatestFrame] = weakref.WeakKeyDictionary()


def latest_frames(loop: SimLoop) -> LatestFrame | None:
    """The latest-frame slot fed by the loop's tip camera (None without one)."""
    if tip_camera(loop) is None:
        return None
    slot = _SLOTS.get(loop)
    if slot is None:
        slot = _SLOTS[loop] = LatestFrame()
        loop.watch(TIP_CAMERA, slot)
    return slot


def release_gl_context() -> None:
    """Let the calling thread give up the GL context it has current (the one the last
    `mujoco.Renderer` it built made current), so that another thread can render with it.
    EGL (headless, MUJOCO_GL=egl) and GLFW; OSMesa binds a context to a thread until it
    ends, and is not used here."""
    backend = os.environ.get("MUJOCO_GL", "glfw").lower()
    try:
        if backend == "egl":
            from OpenGL import EGL

            EGL.eglReleaseThread()
        elif backend == "glfw":
            import glfw

            if glfw.get_current_context():
                glfw.make_context_current(None)  # type: ignore[arg-type]  # None: release
    except Exception:  # no GL here at all: nothing was current
        return
