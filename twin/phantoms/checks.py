"""The checks a phantom must pass: a watertight visual mesh with walls ≥ 1 mm, and collision
hulls that leave the lumen open with its clearance kept (CoACD fails silently: threshold 0.1
sealed a Y-artery with 3 hulls, `max_convex_hull=16` left it open but intruded 2.3 mm)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

MIN_WALL = 1e-3  # m
CLEARANCE_TOLERANCE = 2e-4  # m a hull may reach into the lumen's radius


@dataclass(frozen=True)
class LumenReport:
    open: bool  # every centreline sample lies outside every hull
    sealed_samples: int
    clearance_kept: bool
    worst_intrusion: float  # m: the most any hull reaches inside the lumen radius
    worst_sample: int
    min_clearance_ratio: float  # min over samples of (distance to nearest hull) / radius


def watertight_problem(mesh: trimesh.Trimesh) -> str | None:
    """None if the mesh is a closed, consistently wound, positive-volume surface; else what
    is wrong and how to repair it."""
    if len(mesh.faces) == 0:
        return "it has no faces — export the wall as a solid"
    if not np.isfinite(mesh.vertices).all():
        return "it has non-finite vertex coordinates — repair the export"
    if not mesh.is_watertight:
        return (
            "it is not watertight (open edges or edges shared by more than two faces) — close "
            "its holes (e.g. in MeshLab) first"
        )
    if not mesh.is_winding_consistent:
        return "its faces are not consistently wound — re-orient them coherently (e.g. MeshLab)"
    if mesh.volume <= 0:
        return "it encloses no volume: its faces point inwards — flip its normals (e.g. MeshLab)"
    return None


def hull_equations(hulls: list[np.ndarray]) -> list[np.ndarray]:
    """Each hull's facet planes (k, 4): a point x is inside when A x + b ≤ 0 for all rows."""
    return [ConvexHull(h).equations for h in hulls]


def inside_any(equations: list[np.ndarray], points: np.ndarray, margin: float = 0.0):
    """Which points lie inside some hull (deeper than `margin`)."""
    p = np.atleast_2d(points)
    inside = np.zeros(len(p), dtype=bool)
    for eq in equations:
        inside |= np.all(p @ eq[:, :3].T + eq[:, 3] <= -margin, axis=1)
    return inside


def hull_distance(hulls: list[np.ndarray], points: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest hull surface (exact, via the hulls' triangles)."""
    meshes = [trimesh.convex.convex_hull(h) for h in hulls]
    union = trimesh.util.concatenate(meshes)
    _, distance, _ = trimesh.proximity.closest_point(union, np.atleast_2d(points))
    return np.asarray(distance)


def lumen_check(
    hulls: list[np.ndarray],
    centreline: np.ndarray,
    radii: np.ndarray,
    tolerance: float = CLEARANCE_TOLERANCE,
) -> LumenReport:
    """The two checks: samples outside every hull, and no hull within radius − tolerance."""
    equations = hull_equations(hulls)
    sealed = inside_any(equations, centreline)
    distance = hull_distance(hulls, centreline)
    distance = np.where(sealed, -distance, distance)
    intrusion = radii - distance
    worst = int(np.argmax(intrusion))
    return LumenReport(
        open=not sealed.any(),
        sealed_samples=int(sealed.sum()),
        clearance_kept=bool(intrusion[worst] <= tolerance),
        worst_intrusion=float(intrusion[worst]),
        worst_sample=worst,
        min_clearance_ratio=float(np.min(distance / radii)),
    )


def surface_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    _, distance, _ = trimesh.proximity.closest_point(mesh, np.atleast_2d(points))
    return np.asarray(distance)


def wall_thickness(
    mesh: trimesh.Trimesh,
    lumen_depth,
    outer_depth: float = 0.95 * MIN_WALL,
    samples: int = 4000,
    seed: int = 0,
) -> np.ndarray:
    """Wall thickness at points sampled on the lumen surface: the distance from each to the
    outer surface, m.

    `lumen_depth` tells the lumen surface (|depth| ≈ 0) from the outer surface (depth below
    -outer_depth); the end faces of open channels, between the two, belong to neither.
    """
    centres = mesh.triangles_center
    depth = lumen_depth(centres)
    on_lumen = np.abs(depth) < 5e-5
    outer = _one(mesh.submesh([np.flatnonzero(depth < -outer_depth)], append=True))
    points, _ = trimesh.sample.sample_surface_even(
        mesh.submesh([np.flatnonzero(on_lumen)], append=True), samples, seed=seed
    )
    return surface_distance(outer, points)


def wall_coverage(
    mesh: trimesh.Trimesh,
    lumen_depth,
    hulls: list[np.ndarray],
    depth_into_wall: float = 5e-4,
    samples: int = 4000,
    seed: int = 0,
) -> float:
    """Share of the lumen wall the hulls cover: points on the lumen surface, pushed
    `depth_into_wall` into the wall, that lie inside some hull. A gap is a leak."""
    centres = mesh.triangles_center
    on_lumen = np.flatnonzero(np.abs(lumen_depth(centres)) < 5e-5)
    lumen_surface = _one(mesh.submesh([on_lumen], append=True))
    points, faces = trimesh.sample.sample_surface_even(lumen_surface, samples, seed=seed)
    # Face normals point out of the wall solid, i.e. into the lumen: step against them.
    probe = points - depth_into_wall * lumen_surface.face_normals[faces]
    return float(inside_any(hull_equations(hulls), probe).mean())


def _one(submesh: trimesh.Trimesh | list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """`submesh(..., append=True)` returns one mesh (its type says it may return a list)."""
    assert isinstance(submesh, trimesh.Trimesh)
    return submesh
