"""The compiled scene drawn from its own geoms (mjviser): the mount, the stage, every phantom,
whatever a scene part adds, with no viewer code of its own. The tube's links and magnets are
left out: `Scene` draws them in one batch whose per-link colours show each flexure's stop.

Most of a scene is welded to the world and is drawn once. mjviser poses a moving body each
frame from arrays of every body's pose (`update_from_arrays`): ~270 µs a frame on this
machine, twice a whole frame of the twin's own drawing (~130 µs), so it is called only when
the scene holds a moving body with a drawn geom other than the tube's (none do today: the
stage's slide carries the tube and no geom of its own).
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np
import viser
from mjviser import ViserMujocoScene
from mjviser.conversions import get_body_name, group_geoms_by_visual_compat, is_fixed_body

from twin.model.mjcf import COLLIDER_GROUP

HIDDEN = 5  # a geom group mjviser hides: the sites, markers for code and not parts
# Where mjviser puts its nodes: removed with everything under them when a scene is replaced.
ROOTS = ("/fixed_bodies", "/bodies", "/hull", "/decor")


@dataclass(frozen=True)
class BodyPoses:
    """Every body's world pose at one moment, copied on the sim thread (MuJoCo's order)."""

    xpos: np.ndarray  # (nbody, 3)
    xmat: np.ndarray  # (nbody, 3, 3)

    @classmethod
    def of(cls, data: mujoco.MjData) -> BodyPoses:
        return cls(data.xpos.copy(), data.xmat.reshape(-1, 3, 3).copy())


class ModelDrawing:
    """One compiled model's geoms in a viser scene, but for the bodies in `skip`."""

    def __init__(
        self,
        server: viser.ViserServer,
        model: mujoco.MjModel,
        skip: Iterable[int],
        colliders: bool = False,
    ) -> None:
        for root in ROOTS:  # a previous session's scene, whatever bodies it had
            server.scene.remove_by_name(root)
        # A copy: mjviser writes its own defaults into `vis`, and the skipped bodies' geoms
        # are made transparent (which mjviser leaves out); the plant's model stays as it is.
        shown = copy.copy(model)
        skipped = np.isin(shown.geom_bodyid, np.fromiter(skip, int))
        shown.geom_rgba[skipped, 3] = 0.0
        shown.site_group[:] = HIDDEN
        self.model = shown
        self._scene = ViserMujocoScene(server, shown, num_envs=1)
        self._scene.camera_tracking_enabled = False  # the world frame stays where it is
        drawn = shown.geom_rgba[:, 3] > 0
        self.moving = sorted(
            {int(b) for b in shown.geom_bodyid[drawn] if not is_fixed_body(shown, int(b))}
        )
        self.show_colliders(colliders)

    def draw(self, poses: BodyPoses) -> None:
        """Pose the moving bodies (if any) from one snapshot's poses."""
        if self.moving:
            self._scene.update_from_arrays(poses.xpos[None], poses.xmat[None])

    def show_colliders(self, shown: bool) -> None:
        # What mjviser's own "G3" checkbox does (create_groups_gui).
        self._scene.geom_groups_visible[COLLIDER_GROUP] = shown
        self._scene._sync_visibilities()

    def node_name(self, geom: str) -> str | None:
        """The scene node that draws the named geom, None for one left out (mjviser merges a
        body's geoms of one group into one mesh, split only by texture)."""
        m = self.model
        g = m.geom(geom).id
        if m.geom_rgba[g, 3] == 0:
            return None
        body, group = int(m.geom_bodyid[g]), int(m.geom_group[g])
        same = [
            i
            for i in range(m.ngeom)
            if m.geom_bodyid[i] == body and m.geom_group[i] == group and m.geom_rgba[i, 3] > 0
        ]
        subgroups = group_geoms_by_visual_compat(m, same)
        k = next(k for k, ids in enumerate(subgroups) if g in ids)
        name = get_body_name(m, body)
        if is_fixed_body(m, body):
            return f"/fixed_bodies/{name}/group{group}" + (f"/sub{k}" if len(subgroups) > 1 else "")
        return f"/bodies/{name}/group{group}" + (f"/sub{k}" if k > 0 else "")
