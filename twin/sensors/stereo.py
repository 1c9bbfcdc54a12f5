"""The rig's stereo vision, rendered (paper IV-A): two orthogonal cameras watch the (red-painted)
tube, it is segmented in each image, its image centreline fitted with a 4th-order polynomial
per view, and the two views triangulated into the 3D centreline, to which the same 4th-order
polynomial along the arc as the ideal stand-in (`twin.sensors.vision`) is fitted.

Camera placement. Both cameras are fixed in the world, 0.3 m from the middle of the straight
tube, and look across the tube's base axis, so that neither sees it end-on: `stereo_front`
looks along world +y in every configuration; `stereo_side` looks along world −x (from +x) in
the vertical configuration and down along −z (from above) in the horizontal ones. The two
views share one world axis, the one along the tube (z vertical, x horizontal); each camera is
rolled so that axis runs along its image rows (u, base on the left), so every image column
crosses the tube once for bends below 90°.

Pipeline per frame: a segmentation render of each view (MuJoCo's per-pixel object id: the
tube's link capsules are the tube; the tip magnets are not); per image column the mean row
of the tube's pixels, columns near the ends dropped (the holder and the magnets cut the
tube's cross-section there); optional lens distortion and pixel noise on those samples (a
noise value per image column, drawn for every column each frame); a 4th-order polynomial
v(u) per view; points sampled on view 1's curve paired with view 2's by the epipolar line (a
root of the quartic), triangulated (DLT) with the projection matrices
taken from the model — or from a perturbed pose, the calibration error; arc lengths along the
triangulated curve from the tube's base (the holder, where the rig clamps it); the 3D fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from twin.errors import TwinError
from twin.loop import Channel
from twin.model import names
from twin.model.mjcf import Configuration, mount_position, mount_rotation
from twin.sensors.camera import FAR_CLIP, NEAR_CLIP, SCENE_EXTENT
from twin.sensors.vision import POLYNOMIAL_ORDER, VISION, VisionShape, fit_centreline

if TYPE_CHECKING:
    from twin.model.chain import Chain
    from twin.plant import PlantState

STEREO_FRONT = "stereo_front"  # camera looking along world +y
STEREO_SIDE = "stereo_side"  # camera across both the tube and the front camera
STEREO_CAMERAS = (STEREO_FRONT, STEREO_SIDE)
DISTANCE = 0.3  # m from the middle of the straight tube to each lens
COVERAGE = 1.4  # the image width spans this many tube lengths along the tube
END_TRIM = 0.5  # tube diameters of columns dropped at either end of the visible tube
MIN_COLUMNS = 20  # fewer tube columns in a view and the frame is dropped
GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)  # an int: numpy compares an enum object by object
DEPTH_RANGE = 0.15  # m either side of DISTANCE rendered: depth precision for the segmentation


@dataclass(frozen=True)
class RenderedStereoConfig:
    """The rig's cameras as configured; errors are the rig's imperfections (paper V: its
    ground truth "is also prone to calibration error" and lens distortion)."""

    width: int = 320  # pixels per view, the tube along the width: 0.3 mm/pixel for 70 mm
    height: int = 240
    rate_hz: float = 30.0
    points: int = 50  # triangulated centreline points per frame
    noise: float = 0.0  # m, 1σ of each image-centreline sample (per column), at the aim
    calibration_rotation: float = 0.0  # rad, 1σ per axis of each camera's assumed attitude
    calibration_translation: float = 0.0  # m, 1σ per axis of each camera's assumed position
    distortion_k1: float = 0.0  # radial lens distortion (normalised coordinates), uncorrected
    seed: int = 0

    def __post_init__(self) -> None:
        for key, low, high in (("width", 64, 4096), ("height", 48, 4096), ("points", 8, 10_000)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise TwinError(
                    f"stereo {key} = {value!r} must be a whole number in [{low}, {high}]"
                )
        checks = (
            ("rate_hz", self.rate_hz, 0.0, 10_000.0, False),
            ("noise", self.noise, 0.0, 0.01, True),
            ("calibration_rotation", self.calibration_rotation, 0.0, 0.1, True),
            ("calibration_translation", self.calibration_translation, 0.0, 0.05, True),
            ("distortion_k1", self.distortion_k1, -1.0, 1.0, True),
        )
        for name, number, bottom, top, closed in checks:
            inside = (bottom <= number if closed else bottom < number) and number <= top
            if not (math.isfinite(number) and inside):
                bracket = "[" if closed else "("
                raise TwinError(
                    f"stereo {name} = {number!r} must be within {bracket}{bottom:g}, {top:g}]"
                )


@dataclass(frozen=True)
class StereoCamera:
    """One camera: where it is rendered from, where the rig believes it is, and the pinhole
    projection (3, 4) of that belief, pixels with row 0 at the top."""

    name: str
    position: np.ndarray  # (3,) m, as rendered
    rotation: np.ndarray  # (3, 3) camera axes as columns (MuJoCo: looks along −z, +y up)
    assumed_position: np.ndarray
    assumed_rotation: np.ndarray
    focal: float  # pixels
    centre: np.ndarray  # (2,) principal point, pixels

    @property
    def projection(self) -> np.ndarray:
        return projection_matrix(
            self.assumed_position, self.assumed_rotation, self.focal, self.centre
        )

    @property
    def true_projection(self) -> np.ndarray:
        return projection_matrix(self.position, self.rotation, self.focal, self.centre)


def projection_matrix(
    position: np.ndarray, rotation: np.ndarray, focal: float, centre: np.ndarray
) -> np.ndarray:
    """P (3, 4) with (u w, v w, w) = P (X, 1): u right and v down from the top-left corner of
    the image (pixel j's centre at u = j + 0.5), w the depth along the view (−z_cam)."""
    intrinsic = np.array([[focal, 0.0, -centre[0]], [0.0, -focal, -centre[1]], [0.0, 0.0, -1.0]])
    return intrinsic @ np.hstack([rotation.T, -(rotation.T @ position)[:, None]])


def project(projection: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Pixel coordinates (M, 2) of world points (M, 3)."""
    h = points @ projection[:, :3].T + projection[:, 3]
    return h[:, :2] / h[:, 2:]


def triangulate(p1: np.ndarray, p2: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """DLT: the world points (M, 3) seen at pixels x1 in view 1 and x2 in view 2 (M, 2)."""
    rows = np.stack(
        [
            x1[:, :1] * p1[2] - p1[0],
            x1[:, 1:] * p1[2] - p1[1],
            x2[:, :1] * p2[2] - p2[0],
            x2[:, 1:] * p2[2] - p2[1],
        ],
        axis=1,
    )  # (M, 4, 4): rows · (X, 1) = 0
    # Each row is scaled by ~focal; the least squares in X (inhomogeneous) is well posed.
    a, b = rows[:, :, :3], -rows[:, :, 3]
    normal = np.einsum("mki,mkj->mij", a, a)
    return np.linalg.solve(normal, np.einsum("mki,mk->mi", a, b)[:, :, None])[:, :, 0]


def fundamental(p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """F (3, 3) with x2ᵀ F x1 = 0 for pixels of the same point in views 1 and 2."""
    centre1 = np.linalg.svd(p1)[2][-1]  # the null vector of P1: camera 1's centre
    e2 = p2 @ centre1
    skew = np.array([[0, -e2[2], e2[1]], [e2[2], 0, -e2[0]], [-e2[1], e2[0], 0]])
    return skew @ p2 @ np.linalg.pinv(p1)


@dataclass(frozen=True)
class ImageCurve:
    """One view's tube centreline: v = Σ a_n ((u − offset)/scale)ⁿ over [start, end] (u)."""

    coefficients: np.ndarray  # (POLYNOMIAL_ORDER + 1,)
    offset: float
    scale: float
    start: float
    end: float

    def __call__(self, u: np.ndarray) -> np.ndarray:
        return np.polynomial.polynomial.polyval((u - self.offset) / self.scale, self.coefficients)

    def slope(self, u: np.ndarray) -> np.ndarray:
        d = np.polynomial.polynomial.polyder(self.coefficients)
        return np.polynomial.polynomial.polyval((u - self.offset) / self.scale, d) / self.scale


def camera_axes(configuration: Configuration) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, view direction, image-right axis) of each camera, in the world: both look across
    the tube's base axis, and the world axis along the tube runs to the right in both."""
    tube = mount_rotation(configuration)[:, 0]
    along = np.zeros(3)
    k = int(np.argmax(np.abs(tube)))
    along[k] = math.copysign(1.0, tube[k])
    side = np.array([-1.0, 0.0, 0.0]) if k == 2 else np.array([0.0, 0.0, -1.0])
    return [(STEREO_FRONT, np.array([0.0, 1.0, 0.0]), along), (STEREO_SIDE, side, along)]


class RenderedStereo:
    """The `Sensor` of the loop on the `VISION` channel: the rig's stereo vision, rendered
    from the scene the plant steps, returning the same `VisionShape` as the ideal stand-in."""

    def __init__(
        self,
        chain: Chain,
        configuration: Configuration,
        config: RenderedStereoConfig = RenderedStereoConfig(),
    ) -> None:
        self.channel: Channel[VisionShape] = VISION
        self.rate_hz = config.rate_hz
        self.config = config
        self._length = chain.length
        self._radius = chain.radius
        self._links = len(chain.links)
        base = mount_position(chain, configuration)
        self._aim = base + mount_rotation(configuration)[:, 0] * chain.length / 2
        self._axes = camera_axes(configuration)
        height = COVERAGE * chain.length * config.height / config.width  # m at the aim
        self._fovy = 2 * math.degrees(math.atan(height / 2 / DISTANCE))
        self._noise_px = config.noise / (COVERAGE * chain.length / config.width)
        self._renderer: mujoco.Renderer | None = None
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None
        self.cameras: tuple[StereoCamera, ...] = ()
        self.reset()

    # -- the Sensor protocol --------------------------------------------------------------

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        spec.stat.extent = SCENE_EXTENT  # the same clip planes as the tip camera's
        spec.visual.map.znear = NEAR_CLIP / SCENE_EXTENT
        spec.visual.map.zfar = FAR_CLIP / SCENE_EXTENT
        for name, view, right in self._axes:
            up = np.cross(-view, right)
            spec.worldbody.add_camera(
                name=name,
                pos=self._aim - DISTANCE * view,
                xyaxes=[*right, *up],
                fovy=self._fovy,  # degrees, always
            )

    def initialize(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.close()
        c = self.config
        self._renderer = mujoco.Renderer(model, c.height, c.width)
        self._renderer.enable_segmentation_rendering()
        self._model, self._data = model, data
        self._spare = mujoco.MjData(model)  # for `render`: the plant's data stays the plant's
        tube = np.zeros(model.ngeom + 1, dtype=bool)  # the last entry: background (id −1)
        tube[[model.geom(names.link(j)).id for j in range(self._links)]] = True
        self._tube_geoms = tube
        self._base_body = model.body(names.link(0)).id
        rng = np.random.default_rng([c.seed, 7])  # the rig's calibration: fixed per seed
        cameras = []
        for name, *_ in self._axes:
            camera = model.camera(name)
            position = model.cam_pos[camera.id].copy()  # world cameras: their world pose
            flat = np.zeros(9)
            mujoco.mju_quat2Mat(flat, model.cam_quat[camera.id])
            rotation = flat.reshape(3, 3)
            turn = Rotation.from_rotvec(rng.normal(0.0, c.calibration_rotation, 3)).as_matrix()
            shift = rng.normal(0.0, c.calibration_translation, 3)
            focal = c.height / 2 / math.tan(math.radians(model.cam_fovy[camera.id]) / 2)
            cameras.append(
                StereoCamera(
                    name,
                    position,
                    rotation,
                    position + shift,
                    turn @ rotation,
                    focal,
                    np.array([c.width / 2, c.height / 2]),
                )
            )
        self.cameras = tuple(cameras)
        self._set_geometry()

    def reset(self) -> None:
        """Restart the pixel noise, so a reset run repeats itself exactly."""
        self._rng = np.random.default_rng(self.config.seed)

    def measure(self, truth: PlantState) -> VisionShape | None:
        assert self._data is not None, "initialize() first"
        return self._shape(self._data, truth.time)

    def skip(self, time: float) -> None:
        self._pixel_noise()

    def render(self, qpos: np.ndarray, time: float) -> VisionShape | None:
        """A fresh frame of the scene at `qpos` (e.g. a recorded `PlantState.qpos`), from a
        spare MjData: what `measure` would have seen then, less the pixel noise's sequence."""
        assert self._model is not None, "initialize() first"
        self._spare.qpos[:] = qpos
        mujoco.mj_forward(self._model, self._spare)
        return self._shape(self._spare, time)

    def _shape(self, data: mujoco.MjData, time: float) -> VisionShape | None:
        masks = [self.segment(name, data) for name in STEREO_CAMERAS]
        return self.shape_from(masks, time, data.xpos[self._base_body])

    # -- the pipeline ---------------------------------------------------------------------

    def use_poses(self, assumed: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """Take these (position, rotation) as the rig's calibration of each camera."""
        self.cameras = tuple(
            StereoCamera(c.name, c.position, c.rotation, p, r, c.focal, c.centre)
            for c, (p, r) in zip(self.cameras, assumed, strict=True)
        )
        self._set_geometry()

    def _set_geometry(self) -> None:
        p1, p2 = (c.projection for c in self.cameras)
        self._projections = (p1, p2)
        self._fundamental = fundamental(p1, p2)

    def segment(self, camera: str, data: mujoco.MjData | None = None) -> np.ndarray:
        """(height, width) bool: the tube's pixels in the view of `camera` of `data` (by
        default the data it was initialised on, the plant's)."""
        r = self._renderer
        assert r is not None and self._data is not None, "initialize() first"
        r.update_scene(self._data if data is None else data, camera=camera)
        for gl in r.scene.camera:  # clip to the workspace for depth precision
            scale = (DISTANCE - DEPTH_RANGE) / gl.frustum_near
            gl.frustum_near *= scale
            gl.frustum_top *= scale
            gl.frustum_bottom *= scale
            gl.frustum_center *= scale
            gl.frustum_width *= scale
            gl.frustum_far = DISTANCE + DEPTH_RANGE
        ids = r.render()
        return (ids[..., 1] == GEOM) & self._tube_geoms[ids[..., 0]]

    def _pixel_noise(self) -> np.ndarray | None:
        """(2 views, width) px: one frame's noise on each image column's centreline sample.
        A whole block per frame, whatever the tube covers, so that a frame skipped unrendered
        (`skip`) draws what a rendered one would."""
        if not self.config.noise:
            return None
        return self._rng.normal(0.0, self._noise_px, (len(STEREO_CAMERAS), self.config.width))

    def image_curve(
        self, mask: np.ndarray, view: int, noise: np.ndarray | None = None
    ) -> ImageCurve | None:
        """The view's centreline fitted as v(u), or None when too little of the tube shows;
        `noise` (width,) px is added to each column's sample."""
        counts = mask.sum(axis=0)
        columns = np.flatnonzero(counts)
        if len(columns) < MIN_COLUMNS:
            return None
        rows = np.arange(mask.shape[0]) + 0.5
        v = (rows @ mask)[columns] / counts[columns]
        u = columns + 0.5
        camera = self.cameras[view]
        trim = END_TRIM * 2 * self._radius * camera.focal / DISTANCE
        keep = (u > u[0] + trim) & (u < u[-1] - trim)
        if keep.sum() < MIN_COLUMNS:
            return None
        u, v, columns = u[keep], v[keep], columns[keep]
        c = self.config
        if c.distortion_k1:
            x, y = (u - camera.centre[0]) / camera.focal, (v - camera.centre[1]) / camera.focal
            factor = 1.0 + c.distortion_k1 * (x * x + y * y)
            u = camera.centre[0] + camera.focal * x * factor
            v = camera.centre[1] + camera.focal * y * factor
        if noise is not None:
            v = v + noise[columns]
        offset, scale = 0.5 * (u[0] + u[-1]), 0.5 * (u[-1] - u[0])
        coefficients = np.polynomial.polynomial.polyfit((u - offset) / scale, v, POLYNOMIAL_ORDER)
        return ImageCurve(coefficients, offset, scale, float(u[0]), float(u[-1]))

    def shape_from(
        self, masks: list[np.ndarray], time: float, base: np.ndarray
    ) -> VisionShape | None:
        """Triangulate the two views' centrelines into the tube's fitted 3D shape; arcs are
        measured from `base`, the tube's clamped end (the rig knows its holder)."""
        noise = self._pixel_noise()
        curves = [
            self.image_curve(mask, k, None if noise is None else noise[k])
            for k, mask in enumerate(masks)
        ]
        first, second = curves
        if first is None or second is None:
            return None
        u1 = np.linspace(first.start, first.end, self.config.points)
        x1 = np.stack([u1, first(u1), np.ones_like(u1)], axis=1)
        lines = x1 @ self._fundamental.T  # (a, b, c): a u + b v + c = 0 in view 2
        a, b, c = lines.T
        u2 = -(b * second(u1) + c) / a  # the line at the row view 1 saw: near the root
        for _ in range(6):  # Newton on a u + b v(u) + c = 0 (the lines are near vertical)
            u2 -= (a * u2 + b * second(u2) + c) / (a + b * second.slope(u2))
        seen = (u2 >= second.start) & (u2 <= second.end) & np.isfinite(u2)
        if seen.sum() < POLYNOMIAL_ORDER + 2:
            return None
        x2 = np.stack([u2, second(u2)], axis=1)[seen]
        points = triangulate(*self._projections, x1[seen, :2], x2)
        if np.linalg.norm(points[-1] - base) < np.linalg.norm(points[0] - base):
            points = points[::-1]
        steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        arcs = np.linalg.norm(points[0] - base) + np.concatenate([[0.0], np.cumsum(steps)])
        coefficients = fit_centreline(arcs, points, self._length)
        return VisionShape(time, self._length, arcs, points, coefficients)

    def close(self) -> None:
        """Free the GL context (a Renderer's is freed when it is collected, too)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
