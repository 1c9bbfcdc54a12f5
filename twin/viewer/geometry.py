"""Meshes and batched poses for the viewer, in SI metres.

Every moving part of the scene is a batched mesh of one unit shape whose instances are placed
by pose (position, quaternion) and per-axis scale: a frame then sends a few small arrays per
node and never new geometry.
"""

from __future__ import annotations

import numpy as np
import trimesh

Mesh = tuple[np.ndarray, np.ndarray]  # vertices (V, 3) float32, faces (F, 3) uint32


def unit_cylinder(sides: int = 16) -> Mesh:
    """Radius 1 about the x axis, from x = 0 to x = 1, capped: scaled to (length, r, r)."""
    angle = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    rim = [np.column_stack([np.full(sides, x), ring]) for x in (0.0, 1.0)]
    vertices = np.vstack([*rim, [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    k = np.arange(sides)
    k1 = (k + 1) % sides
    near, far = 2 * sides, 2 * sides + 1
    faces = np.vstack(
        [
            np.column_stack([k, k1, sides + k]),
            np.column_stack([k1, sides + k1, sides + k]),
            np.column_stack([np.full(sides, near), k1, k]),
            np.column_stack([np.full(sides, far), sides + k, sides + k1]),
        ]
    )
    return vertices.astype(np.float32), faces.astype(np.uint32)


def unit_sphere(subdivisions: int = 2) -> Mesh:
    """Radius 1 about the origin (an icosphere): scaled to (r, r, r)."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    return sphere.vertices.astype(np.float32), sphere.faces.astype(np.uint32)


def unit_cone(sides: int = 16) -> Mesh:
    """Base of radius 1 at x = 0, apex at x = 1."""
    angle = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    base = np.column_stack([np.zeros(sides), np.cos(angle), np.sin(angle)])
    vertices = np.vstack([base, [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])
    k = np.arange(sides)
    k1 = (k + 1) % sides
    faces = np.vstack(
        [
            np.column_stack([k, k1, np.full(sides, sides)]),
            np.column_stack([k1, k, np.full(sides, sides + 1)]),
        ]
    )
    return vertices.astype(np.float32), faces.astype(np.uint32)


def arrow(length: float, shaft_radius: float, head_length: float, head_radius: float) -> Mesh:
    """An arrow along x from the origin, `length` long overall."""
    shaft, shaft_faces = unit_cylinder()
    head, head_faces = unit_cone()
    shaft = shaft * np.array([length - head_length, shaft_radius, shaft_radius], np.float32)
    head = head * np.array([head_length, head_radius, head_radius], np.float32)
    head[:, 0] += length - head_length
    faces = np.vstack([shaft_faces, head_faces + len(shaft)])
    return np.vstack([shaft, head]), faces


def torus(
    major: float, minor: float, axis: int, offset: float, sides: int = 64, tube: int = 8
) -> Mesh:
    """A coil: a torus of radii (major, minor) about world `axis`, centred `offset` along it."""
    u = np.linspace(0, 2 * np.pi, sides, endpoint=False)[:, None]
    v = np.linspace(0, 2 * np.pi, tube, endpoint=False)[None, :]
    radial = major + minor * np.cos(v)
    height = np.broadcast_to(minor * np.sin(v), (sides, tube))
    local = np.stack([radial * np.cos(u), radial * np.sin(u), height], axis=-1).reshape(-1, 3)
    local[:, 2] += offset
    # The torus is made about z; a cyclic shift of the coordinates carries z onto `axis`.
    vertices = np.roll(local, axis + 1, axis=1)
    i, j = np.meshgrid(np.arange(sides), np.arange(tube), indexing="ij")
    a = i * tube + j
    b = ((i + 1) % sides) * tube + j
    c = ((i + 1) % sides) * tube + (j + 1) % tube
    d = i * tube + (j + 1) % tube
    faces = np.vstack(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    return vertices.astype(np.float32), faces.astype(np.uint32)


def open_cylinder(radius: float, height: float, sides: int = 64) -> Mesh:
    """The workspace wall: a tube about z centred on the origin, no caps."""
    angle = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = radius * np.column_stack([np.cos(angle), np.sin(angle)])
    vertices = np.vstack(
        [np.column_stack([ring, np.full(sides, z)]) for z in (-height / 2, height / 2)]
    )
    k = np.arange(sides)
    k1 = (k + 1) % sides
    faces = np.vstack(
        [np.column_stack([k, k1, sides + k]), np.column_stack([k1, sides + k1, sides + k])]
    )
    return vertices.astype(np.float32), faces.astype(np.uint32)


def circle(radius: float, centre: np.ndarray, sides: int = 64) -> np.ndarray:
    """Line segments (sides, 2, 3) of a circle about z."""
    angle = np.linspace(0, 2 * np.pi, sides + 1)
    points = centre + radius * np.column_stack([np.cos(angle), np.sin(angle), np.zeros(sides + 1)])
    return polyline(points)


def polyline(points: np.ndarray) -> np.ndarray:
    """Consecutive points (n, 3) as line segments (n - 1, 2, 3)."""
    return np.stack([points[:-1], points[1:]], axis=1)


def segment_poses(
    start: np.ndarray, end: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, wxyz and (length, r, r) scales that lay `unit_cylinder` from each start
    (n, 3) to each end (n, 3): the shortest rotation from x onto each segment."""
    delta = end - start
    length = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    d = delta / np.where(length > 0, length, 1.0)[:, None]
    # (1 + x·d, x × d) normalised is the half-way quaternion from x to d; for d = -x it is
    # undefined, and a half turn about z does it. A zero-length segment gets the identity.
    wxyz = np.zeros((len(d), 4))
    wxyz[:, 0] = 1.0 + d[:, 0]
    wxyz[:, 2] = -d[:, 2]
    wxyz[:, 3] = d[:, 1]
    wxyz[wxyz[:, 0] < 1e-9] = (0.0, 0.0, 0.0, 1.0)
    wxyz /= np.sqrt(np.einsum("ij,ij->i", wxyz, wxyz))[:, None]
    scales = np.empty((len(d), 3))
    scales[:, 0] = length
    scales[:, 1:] = radius
    return start, wxyz, scales
