"""The 3D scene: the coil system and its workspace (drawn once), the compiled model's own
geoms (the mount, the stage, phantoms: `ModelDrawing`), and over them the tube and its
magnets, coloured by how near each flexure is to its stop, the model's ghost, the fibre's and
the fused shapes, the tip's trace, the field at the tip and the tip camera's frustum (posed
every frame).

It knows nothing of the loop: `show_tube` takes the model and geometry of one session and
`draw` one state, so any plant state (live or recorded) can be shown.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import viser

from twin.field import CoilSystem
from twin.model import names
from twin.model.chain import Chain
from twin.model.mjcf import COLLIDER_RGBA
from twin.plant import PlantState
from twin.viewer import geometry as g
from twin.viewer.camera import CameraView
from twin.viewer.model import BodyPoses, ModelDrawing

# Looking at a point right of the centre puts the workspace left of the GUI panel.
CAMERA_POSITION = (0.1, -0.105, 0.045)
CAMERA_LOOK_AT = (0.015, 0.011, 0.0)
COIL_RING = 2e-3  # drawn ring radius of a coil
PAIR_COLOURS = ((220, 90, 90), (90, 190, 90), (90, 120, 230))  # pairs on world x, y, z
TUBE = np.array([175, 180, 190])  # titanium, far from its stops
AMBER = np.array([245, 190, 40])
RED = np.array([225, 35, 35])  # on its stop
STOP_COLOUR_BREAK = 0.7  # stop ratio where the colour has turned amber
MAGNET = (150, 25, 25)
GHOST = (110, 170, 255)
GHOST_OPACITY = 0.3
GHOST_RADIUS = 1.6  # × the tube's: a sheath around the tube where plant and model agree
TRACE = (230, 60, 200)
TRACE_WIDTH = 5e-4
TRACE_POINTS = 200  # control samples: 20 s at 10 Hz
FIELD = (40, 200, 230)
FIELD_M_PER_T = 1.0  # arrow length: 1 mm per mT
FIELD_SHAFT, FIELD_HEAD, FIELD_HEAD_LENGTH = 3e-4, 9e-4, 3e-3  # radii and the head's length
DESIRED = (255, 150, 30)
FBG = (25, 25, 25)  # apart from every coil and overlay colour
FUSED = (250, 215, 40)
SHAPE_WIDTH = 4e-4  # the FBG's and the fused shape's lines
FRUSTUM = (0, 140, 120)
FRUSTUM_SCALE = 4e-3  # m: a few tube diameters, seen beside the tip at the first view's zoom
FRUSTUM_WIDTH = 1.5e-4
COLLIDER = np.round(255 * np.array(COLLIDER_RGBA[:3])).astype(np.uint8)
# Drawn this much over their radius: at their own they would z-fight with the tube they wrap.
COLLIDER_DRAWN = 1.05


@dataclass(frozen=True)
class Overlays:
    """What is drawn over the tube: shapes as (n, 3) segment end points from the base's next
    (None: not shown) and recent tip positions (k ≥ 1, 3). An overlay already drawn is not
    sent again: they change only with a control tick."""

    model: np.ndarray | None  # the quasi-static model's shape
    fbg: np.ndarray | None  # reconstructed from the FBG fibre
    fused: np.ndarray | None  # the fusion's, which closed-loop control acts on
    trace: np.ndarray


def _ramp(ratio: np.ndarray) -> np.ndarray:
    """Colour (n, 3) per stop ratio in [0, 1]: grey, amber at 0.7, red at 1."""
    r = ratio[:, None]
    low = TUBE + (AMBER - TUBE) * (r / STOP_COLOUR_BREAK)
    high = AMBER + (RED - AMBER) * ((r - STOP_COLOUR_BREAK) / (1 - STOP_COLOUR_BREAK))
    return np.where(r < STOP_COLOUR_BREAK, low, high).astype(np.uint8)


# The ramp in 1/255 steps, finer than the colours can tell apart: a frame looks its colours
# up instead of blending them: 5 µs instead of 11 (a frame's time is the sim's: the GIL).
STOP_STEPS = 255
STOP_TABLE = _ramp(np.linspace(0.0, 1.0, STOP_STEPS + 1))


def stop_colours(ratio: np.ndarray) -> np.ndarray:
    """Colour (n, 3) per stop ratio |primary angle| / limit, to the nearest 1/255."""
    return STOP_TABLE[(np.clip(ratio, 0.0, 1.0) * STOP_STEPS + 0.5).astype(np.intp)]


class Scene:
    def __init__(self, server: viser.ViserServer, coils: CoilSystem) -> None:
        self.server = server
        scene = server.scene
        scene.set_up_direction("+z")
        # Shadows of millimetre parts say nothing and the environment map only adds sheen;
        # both cost a CPU-rendered browser (headless Chromium, or a laptop without a GPU)
        # most of its frame rate: measured 0.9 frames/s with them, 11 without.
        scene.configure_default_lights(cast_shadow=False)
        scene.configure_environment_map(None)
        scene.add_light_hemisphere(
            "/light/sky", sky_color=(255, 255, 255), ground_color=(120, 120, 130), intensity=1.5
        )
        # Framed on the workspace (the coils, up to 0.32 m out, stay at the view's edge).
        camera = server.initial_camera
        camera.position = CAMERA_POSITION
        camera.look_at = CAMERA_LOOK_AT
        camera.up = (0.0, 0.0, 1.0)
        camera.near = 1e-3
        # Each coil as a thin ring at its mean radius and place: the real windings (45-65 mm
        # square) would hide the workspace from every view.
        for pair, colour in zip(coils.pairs, PAIR_COLOURS, strict=True):
            for side, sign in (("a", 1), ("b", -1)):
                scene.add_mesh_simple(
                    f"/coils/pair{pair.channel}_{side}",
                    *g.torus(pair.radius, COIL_RING, pair.axis, sign * pair.spacing / 2),
                    color=colour,
                    opacity=0.5,
                )
        r, h = coils.workspace_radius, coils.workspace_height
        vertices, faces = g.open_cylinder(r, h)
        scene.add_mesh_simple(
            "/workspace/wall",
            vertices,
            faces,
            color=(120, 150, 230),
            opacity=0.08,
            side="double",
        )
        rims = np.vstack([g.circle(r, np.array([0.0, 0.0, z])) for z in (-h / 2, h / 2)])
        scene.add_line_segments("/workspace/rims", rims, (120, 150, 230), thickness=3e-4)
        self.generation = -1  # which session the tube nodes were built for
        self.colliders = False  # collision-only geoms shown: phantom hulls, tube colliders
        self.model: ModelDrawing | None = None
        self.tube_colliders: TubeColliders | None = None
        self._truth: PlantState | None = None  # the last state drawn

    def show_colliders(self, shown: bool) -> None:
        """Show or hide collision-only geoms (the phantoms' hulls and the tube's collider
        capsules), now and for later models."""
        self.colliders = shown
        if self.model is not None:
            self.model.show_colliders(shown)
        if self.tube_colliders is not None:
            self.tube_colliders.show(shown, self._truth)

    def show_tube(
        self,
        generation: int,
        model: mujoco.MjModel,
        chain: Chain,
        magnet_radius: float,
        model_base: np.ndarray,
        desired: np.ndarray | None,
        camera: tuple[float, float] | None = None,
    ) -> None:
        """(Re)build the nodes for one session's compiled model and chain; same names replace
        the old ones. `camera`: the tip camera's (vertical field of view in rad, aspect), if
        the session has one."""
        scene = self.server.scene
        tube = [model.body(names.link(j)).id for j in range(len(chain.links))]
        tube += [model.body(names.magnet(k)).id for k in range(chain.magnet_count)]
        self.model = ModelDrawing(self.server, model, tube, self.colliders)
        self.tube_colliders = TubeColliders(scene, model, len(chain.links))
        scene.configure_environment_map(None)  # mjviser turns one on (see __init__ for why not)
        cylinder = g.unit_cylinder()
        n_links = len(chain.links)
        lengths = np.array([2 * link.com for link in chain.links])
        self._limits = np.array([f.limit for f in chain.flexures])
        self._model_base = model_base
        self._radius = chain.radius
        self._magnet_half = chain.magnet_thickness / 2
        m = chain.magnet_count
        identity = np.tile([1.0, 0.0, 0.0, 0.0], (n_links + m, 1))
        # One batch for the links and, after them, the magnets: one pose update per frame.
        radii = np.full(n_links, chain.radius)
        self.bodies = scene.add_batched_meshes_simple(
            "/tube/bodies",
            *cylinder,
            batched_wxyzs=identity,
            batched_positions=np.zeros((n_links + m, 3)),
            batched_scales=np.vstack(
                [
                    np.column_stack([lengths, radii, radii]),
                    np.tile([chain.magnet_thickness, magnet_radius, magnet_radius], (m, 1)),
                ]
            ),
            batched_colors=np.vstack([np.tile(TUBE, (n_links, 1)), np.tile(MAGNET, (m, 1))]),
            lod="off",
        )
        self._colours = self.bodies.batched_colors.copy()
        n_segments = len(chain.segment_arcs())
        self.ghost = scene.add_batched_meshes_simple(
            "/tube/ghost",
            *cylinder,
            batched_wxyzs=identity[:n_segments],
            batched_positions=np.zeros((n_segments, 3)),
            batched_scales=np.zeros((n_segments, 3)),
            batched_colors=GHOST,
            opacity=GHOST_OPACITY,
            lod="off",
            visible=False,
        )
        # The trace and the field arrow are one small array each per update: their points.
        self.trace = scene.add_line_segments(
            "/tube/trace", np.zeros((TRACE_POINTS - 1, 2, 3)), TRACE, thickness=TRACE_WIDTH
        )
        self.shapes = {
            name: scene.add_line_segments(
                f"/tube/{name}",
                np.zeros((n_segments, 2, 3)),
                colour,
                thickness=SHAPE_WIDTH,
                visible=False,
            )
            for name, colour in (("fbg", FBG), ("fused", FUSED))
        }
        self.field = scene.add_arrows(
            "/tube/field",
            np.zeros((1, 2, 3)),
            FIELD,
            shaft_radius=FIELD_SHAFT,
            head_radius=FIELD_HEAD,
            head_length=FIELD_HEAD_LENGTH,
        )
        if desired is not None:
            scene.add_line_segments("/tube/desired", g.polyline(desired), DESIRED, thickness=4e-4)
        elif scene.get_handle_by_name("/tube/desired") is not None:
            scene.remove_by_name("/tube/desired")
        self.frustum: viser.CameraFrustumHandle | None = None
        if camera is not None:
            self.frustum = scene.add_camera_frustum(
                "/tube/tip_camera",
                fov=camera[0],
                aspect=camera[1],
                scale=FRUSTUM_SCALE,
                thickness=FRUSTUM_WIDTH,
                color=FRUSTUM,
                cast_shadow=False,
                receive_shadow=False,
                visible=False,  # until the first snapshot poses it
            )
        elif scene.get_handle_by_name("/tube/tip_camera") is not None:
            scene.remove_by_name("/tube/tip_camera")
        self._drawn: Overlays | None = None
        self._truth = None  # the last session's: another tube
        self.generation = generation

    def draw(
        self,
        truth: PlantState,
        bodies: BodyPoses,
        overlays: Overlays,
        camera: CameraView | None = None,
    ) -> None:
        """Pose every moving node for one state (the tube from `truth`, the model's other
        moving bodies, if any, from `bodies`, the tip camera's frustum from `camera`), and
        the overlays if they are new."""
        wxyzs = truth.link_quaternions
        m = len(truth.magnet_positions)
        # The magnets' frames are the last link's: their centres lie on its axis.
        magnets = truth.magnet_positions - self._magnet_half * truth.link_rotations[-1][:, 0]
        # Link j hangs from flexure j - 1: it shows how near that flexure is to its stop.
        ratio = np.abs(truth.primary_angles) / self._limits
        colours = stop_colours(np.concatenate([[0.0], ratio]))
        with self.server.atomic():
            self.bodies.batched_positions = np.vstack([truth.link_positions, magnets])
            self.bodies.batched_wxyzs = np.vstack([wxyzs, np.repeat(wxyzs[-1:], m, 0)])
            if not np.array_equal(colours, self._colours[:-m]):  # mostly unchanged: skip it
                self._colours = np.vstack([colours, self._colours[-m:]])
                self.bodies.batched_colors = self._colours
            tip, field = truth.tip_position, truth.field_at_tip
            self.field.points = np.stack([tip, tip + FIELD_M_PER_T * field])[None]
            self.field.visible = bool(field.any())  # no direction to point in
            if overlays is not self._drawn:
                self._draw_overlays(overlays)
                self._drawn = overlays
            if self.model is not None:
                self.model.draw(bodies)
            if self.tube_colliders is not None and self.colliders:
                self.tube_colliders.draw(truth)
            if self.frustum is not None and camera is not None:
                self.frustum.position = camera.position
                self.frustum.wxyz = camera.wxyz
                if not self.frustum.visible:
                    self.frustum.visible = True
        self._truth = truth

    def _draw_overlays(self, overlays: Overlays) -> None:
        if overlays.model is not None:
            self._draw_ghost(np.vstack([self._model_base, overlays.model]))
        self.ghost.visible = overlays.model is not None
        for name, shape in (("fbg", overlays.fbg), ("fused", overlays.fused)):
            if shape is not None:
                self.shapes[name].points = g.polyline(np.vstack([self._model_base, shape]))
            self.shapes[name].visible = shape is not None
        points = overlays.trace[-TRACE_POINTS:]
        if len(points) < TRACE_POINTS:  # zero-length segments pad to a fixed count
            points = np.vstack([np.repeat(points[:1], TRACE_POINTS - len(points), 0), points])
        self.trace.points = g.polyline(points)

    def _draw_ghost(self, points: np.ndarray) -> None:
        """Lay the ghost's unit cylinders along the polyline through `points`."""
        positions, wxyzs, scales = g.segment_poses(
            points[:-1], points[1:], GHOST_RADIUS * self._radius
        )
        self.ghost.batched_positions = positions
        self.ghost.batched_wxyzs = wxyzs
        # Segment lengths change with bending by far less than can be seen: not resent
        # below a micrometre, which spares a message most ticks.
        if np.abs(scales - self.ghost.batched_scales).max() > 1e-6:
            self.ghost.batched_scales = scales


class TubeColliders:
    """The tube's collider capsules (`names.collider`: one for every `mjcf.COLLIDER_LINKS`
    links), as the compiled model holds them: a cylinder and two end spheres each. The
    twin's own batch, as the tube is, posed only while shown."""

    def __init__(self, scene: viser.SceneApi, model: mujoco.MjModel, n_links: int) -> None:
        ids = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, names.collider(j))
            for j in range(n_links)
        ]
        self._links = np.array([j for j, geom in enumerate(ids) if geom >= 0])
        held = np.array([geom for geom in ids if geom >= 0])
        radius, half = COLLIDER_DRAWN * model.geom_size[held, 0], model.geom_size[held, 1]
        self._span = 2 * half  # along the link's x from its origin (`mjcf._capsule`)
        n = len(held)
        identity = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self.cylinders = scene.add_batched_meshes_simple(
            "/tube/colliders/cylinders",
            *g.unit_cylinder(),
            batched_wxyzs=identity,
            batched_positions=np.zeros((n, 3)),
            batched_scales=np.column_stack([self._span, radius, radius]),
            batched_colors=np.tile(COLLIDER, (n, 1)),
            opacity=COLLIDER_RGBA[3],
            lod="off",
            visible=False,
        )
        self.ends = scene.add_batched_meshes_simple(
            "/tube/colliders/ends",
            *g.unit_sphere(),
            batched_wxyzs=np.vstack([identity, identity]),
            batched_positions=np.zeros((2 * n, 3)),
            batched_scales=np.tile(radius, (3, 2)).T,
            batched_colors=np.tile(COLLIDER, (2 * n, 1)),
            opacity=COLLIDER_RGBA[3],
            lod="off",
            visible=False,
        )

    def show(self, shown: bool, truth: PlantState | None) -> None:
        """Shown, posed from `truth` (None: from the next state drawn), or hidden."""
        if shown and truth is not None:
            self.draw(truth)
        elif not shown:
            self.cylinders.visible = self.ends.visible = False

    def draw(self, truth: PlantState) -> None:
        starts = truth.link_positions[self._links]
        axes = truth.link_rotations[self._links][:, :, 0]
        self.cylinders.batched_positions = starts
        self.cylinders.batched_wxyzs = truth.link_quaternions[self._links]
        self.ends.batched_positions = np.vstack([starts, starts + self._span[:, None] * axes])
        if not self.cylinders.visible:
            self.cylinders.visible = self.ends.visible = True
