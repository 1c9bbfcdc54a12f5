"""Parametric watertight phantom meshes: lumens swept along centrelines, carved from shells.

A phantom is a wall solid: the union of the lumen's outward offsets (lumen radius + wall)
minus the union of the lumens, built with manifold3d, whose booleans keep a mesh watertight.
Offsetting every lumen primitive by the same wall and taking the union makes the wall between
lumen and outside the wall thickness everywhere. Lumens run past the open ends, so the
entry and the branch ends are open. SI units (m) throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import manifold3d
import numpy as np
import trimesh

RING_SEGMENTS = 48  # around each swept ring: faceting costs r·(1 - cos(π/48)) ≈ 0.2 % of r


@dataclass(frozen=True)
class Tube:
    """A lumen channel: a circle of radius `radii[i]` swept along `points` (n, 3)."""

    points: np.ndarray
    radii: np.ndarray
    open_start: bool = False
    open_end: bool = False


@dataclass(frozen=True)
class Ball:
    centre: np.ndarray
    radius: float


@dataclass(frozen=True)
class HalfEllipsoid:
    """The half (x ≥ base) of an ellipsoid centred at (base, 0, 0) with semi-axes (a, b, b)."""

    base: float
    a: float
    b: float


Primitive = Tube | Ball | HalfEllipsoid


def arc_lengths(points: np.ndarray) -> np.ndarray:
    """Arc length (n,) from the first point along a polyline (n, 3)."""
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]


def frames(points: np.ndarray) -> np.ndarray:
    """Parallel-transport frames (n, 3, 3) along a polyline: columns tangent, normal, binormal."""
    p = np.asarray(points, dtype=float)
    tangents = np.gradient(p, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    t0 = tangents[0]
    seed = np.array([0.0, 0.0, 1.0]) if abs(t0[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    normal = seed - t0 * (seed @ t0)
    normal /= np.linalg.norm(normal)
    out = np.empty((len(p), 3, 3))
    for i, t in enumerate(tangents):
        normal = normal - t * (normal @ t)
        normal /= np.linalg.norm(normal)
        out[i] = np.column_stack([t, normal, np.cross(t, normal)])
    return out


def tube_mesh(tube: Tube, offset: float = 0.0, extend: float = 0.0) -> trimesh.Trimesh:
    """A closed swept tube of radius `radii + offset`, lengthened by `extend` at its open ends."""
    p = np.asarray(tube.points, dtype=float)
    r = np.asarray(tube.radii, dtype=float) + offset
    f = frames(p)
    # An open end moves its end ring out by `extend` rather than adding one: a lumen ring
    # lying in the plane of the shell's end cap makes the boolean's output non-manifold.
    if extend > 0 and tube.open_start:
        p = np.vstack([p[0] - extend * f[0, :, 0], p[1:]])
    if extend > 0 and tube.open_end:
        p = np.vstack([p[:-1], p[-1] + extend * f[-1, :, 0]])
    n, m = len(p), RING_SEGMENTS
    phi = 2 * np.pi * np.arange(m) / m
    ring = (
        np.cos(phi)[None, :, None] * f[:, None, :, 1]
        + np.sin(phi)[None, :, None] * f[:, None, :, 2]
    )
    vertices = (p[:, None, :] + r[:, None, None] * ring).reshape(-1, 3)
    vertices = np.vstack([vertices, p[0], p[-1]])
    faces = []
    for i in range(n - 1):
        for j in range(m):
            a, b = i * m + j, i * m + (j + 1) % m
            c, d = a + m, b + m
            faces += [[a, b, d], [a, d, c]]
    start, end = n * m, n * m + 1
    for j in range(m):
        faces.append([start, (j + 1) % m, j])
        faces.append([end, (n - 1) * m + j, (n - 1) * m + (j + 1) % m])
    mesh = trimesh.Trimesh(vertices, np.array(faces), process=False)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def to_manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    result = manifold3d.Manifold(
        manifold3d.Mesh(
            vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
            tri_verts=np.asarray(mesh.faces, dtype=np.uint32),
        )
    )
    if result.status() != manifold3d.Error.NoError:
        raise ValueError(f"not a manifold: {result.status()}")
    return result


def from_manifold(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    mesh = solid.to_mesh64()
    # Manifold's own vertex indexing is watertight; trimesh's merging (process=True) would
    # fuse sliver vertices nanometres apart and make edges shared by four faces.
    return trimesh.Trimesh(
        np.asarray(mesh.vert_properties[:, :3], dtype=float),
        np.asarray(mesh.tri_verts),
        process=False,
    )


def primitive_solid(primitive: Primitive, offset: float, extend: float) -> manifold3d.Manifold:
    """One lumen primitive grown by `offset` (the wall's outer surface when offset = wall)."""
    if isinstance(primitive, Tube):
        return to_manifold(tube_mesh(primitive, offset, extend))
    if isinstance(primitive, Ball):
        ball = manifold3d.Manifold.sphere(primitive.radius + offset, RING_SEGMENTS)
        return ball.translate(tuple(float(c) for c in primitive.centre))
    a, b = primitive.a + offset, primitive.b + offset
    ball = manifold3d.Manifold.sphere(1.0, 2 * RING_SEGMENTS).scale((a, b, b))
    half = ball.trim_by_plane((1.0, 0.0, 0.0), -offset)  # keeps x ≥ -offset
    return half.translate((primitive.base, 0.0, 0.0))


def wall_solid(primitives: list[Primitive], walls: list[float]) -> trimesh.Trimesh:
    """The watertight wall: the union of the primitives, each grown by its wall, minus the
    union of the lumens (open ends run 2 walls past the shell so they stay open)."""
    outer = manifold3d.Manifold.batch_boolean(
        [primitive_solid(p, w, 0.0) for p, w in zip(primitives, walls, strict=True)],
        manifold3d.OpType.Add,
    )
    inner = manifold3d.Manifold.batch_boolean(
        [primitive_solid(p, 0.0, 2 * max(walls)) for p in primitives], manifold3d.OpType.Add
    )
    solid = outer - inner
    if solid.status() != manifold3d.Error.NoError or solid.is_empty():
        raise ValueError("the wall boolean failed")
    return from_manifold(solid)


def lumen_depth(primitives: list[Primitive], points: np.ndarray) -> np.ndarray:
    """How deep each point lies inside the lumen (m; negative outside), from the primitives.

    Exact for balls and for tubes whose radius varies slowly along them; a lower bound inside
    a half-ellipsoid (its inscribed-ball estimate). Open tube ends count as open.
    """
    p = np.atleast_2d(np.asarray(points, dtype=float))
    best = np.full(len(p), -np.inf)
    for prim in primitives:
        if isinstance(prim, Ball):
            depth = prim.radius - np.linalg.norm(p - prim.centre, axis=1)
        elif isinstance(prim, Tube):
            depth = _tube_depth(prim, p)
        else:
            q = (p - np.array([prim.base, 0, 0])) / np.array([prim.a, prim.b, prim.b])
            depth = (1 - np.linalg.norm(q, axis=1)) * min(prim.a, prim.b)
            depth = np.where(p[:, 0] >= prim.base, depth, np.minimum(depth, p[:, 0] - prim.base))
        best = np.maximum(best, depth)
    return best


def _tube_depth(tube: Tube, p: np.ndarray) -> np.ndarray:
    a, b = tube.points[:-1], tube.points[1:]
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    best = np.full(len(p), -np.inf)
    for k in range(len(a)):
        t = np.clip((p - a[k]) @ ab[k] / length2[k], 0.0, 1.0)
        closest = a[k] + t[:, None] * ab[k]
        radius = tube.radii[k] + t * (tube.radii[k + 1] - tube.radii[k])
        depth = radius - np.linalg.norm(p - closest, axis=1)
        # Beyond a closed end the tube stops: only points across the end disc count.
        if k == 0 and not tube.open_start:
            depth = np.where((p - a[0]) @ ab[0] < 0, -np.inf, depth)
        if k == len(a) - 1 and not tube.open_end:
            depth = np.where((p - b[-1]) @ ab[-1] > 0, -np.inf, depth)
        best = np.maximum(best, depth)
    return best
