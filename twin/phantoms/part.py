"""A phantom placed in PaCMag's frame, as a part that edits a scene's MjSpec."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin.model.mjcf import (
    COLLIDER_GROUP,
    COLLIDER_RGBA,
    TUBE_CONAFFINITY,
    TUBE_CONTYPE,
    Configuration,
    mount_rotation,
)
from twin.phantoms import names
from twin.phantoms.library import Phantom, Placement

# Hulls collide with the tube only: their contype meets the tube's conaffinity, and their
# conaffinity (0) meets nothing, so they ignore each other and anything else in the scene.
PHANTOM_CONTYPE, PHANTOM_CONAFFINITY = TUBE_CONAFFINITY, 0
assert PHANTOM_CONTYPE & TUBE_CONAFFINITY and not PHANTOM_CONTYPE & TUBE_CONTYPE
WALL_RGBA = (0.85, 0.45, 0.42, 1.0)  # a lumen-wall pink the tip camera's LED shows
TARGET_RGBA = (0.1, 0.8, 0.2, 1.0)
TARGET_RADIUS = 0.6e-3
VISUAL_GROUP = 2
ENTRY_GAP = 1e-3  # m between the tip at rest and the entry


@dataclass(frozen=True, eq=False)
class PhantomPart:
    """`phantom` with its frame at `position` (m), axes `rotation` (columns) in the world."""

    phantom: Phantom
    position: np.ndarray
    rotation: np.ndarray

    def world(self, points: np.ndarray) -> np.ndarray:
        """Phantom-frame points (n, 3) in the world frame."""
        return np.asarray(points) @ self.rotation.T + self.position

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        """Add the phantom as a static body: a visual mesh that collides with nothing, convex
        hulls that collide with the tube only, and sites at the entry and the targets."""
        # `Physics` leaves collision detection off: these hulls are what it is for
        spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        name = self.phantom.name
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(self.rotation, dtype=float).reshape(-1))
        body = spec.worldbody.add_body(name=names.body(name), pos=self.position, quat=quat)
        spec.add_mesh(
            name=names.visual_mesh(name),
            file=str(self.phantom.visual_mesh.resolve()),
            scale=[1e-3] * 3,  # the STL is in mm
        )
        body.add_geom(
            name=names.visual_geom(name),
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=names.visual_mesh(name),
            contype=0,
            conaffinity=0,
            group=VISUAL_GROUP,
            rgba=WALL_RGBA,
            density=0,
        )
        for k, hull in enumerate(self.phantom.hulls):
            spec.add_mesh(name=names.hull_mesh(name, k), uservert=hull.reshape(-1).tolist())
            body.add_geom(
                name=names.hull_geom(name, k),
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=names.hull_mesh(name, k),
                contype=PHANTOM_CONTYPE,
                conaffinity=PHANTOM_CONAFFINITY,
                group=COLLIDER_GROUP,
                rgba=COLLIDER_RGBA,
                density=0,
            )
        body.add_site(
            name=names.entry_site(name), pos=self.phantom.entry_position, size=[2e-4, 0, 0]
        )
        for target, point in self.phantom.targets.items():
            body.add_site(
                name=names.target_site(name, target),
                pos=point,
                size=[TARGET_RADIUS, 0, 0],
                rgba=TARGET_RGBA,
            )


def placed(phantom: Phantom, placement: str | Placement) -> PhantomPart:
    """The phantom at one of its recorded placements (or a given one)."""
    if isinstance(placement, str):
        placement = phantom.placements[placement]
    return PhantomPart(phantom, placement.position, placement.rotation)


def centred_placement(
    extent: float,
    entry_position: np.ndarray,
    configuration: Configuration,
    entry_rotation: np.ndarray | None = None,
) -> Placement:
    """Entry on the tube's axis, facing along it, the phantom's `extent` along the axis
    centred on the workspace.

    The tube's straight rest tip is at the workspace centre (`mount_position`): a scenario
    using this placement retracts the stage by `extent / 2 + ENTRY_GAP` so the tip rests just
    in front of the entry, and inserts up to `extent` from there.
    """
    entry_rotation = np.eye(3) if entry_rotation is None else np.asarray(entry_rotation)
    mount = mount_rotation(configuration)  # the entry's x along the tube, y and z across
    rotation = mount @ entry_rotation.T
    entry_world = -extent / 2 * mount[:, 0]
    return Placement(entry_world - rotation @ np.asarray(entry_position), rotation)
