"""Collision geometry: convex pieces MuJoCo can collide with (it collides with a mesh's hull).

Two sources. The built-ins tile their wall with convex pieces generated straight from the
parametric geometry: each ring of the lumen is cut into sectors, and a piece is the hull of
two neighbouring rings' sector corners and the same corners grown outward by the collider
thickness. The inner corners sit at r / cos(Δφ/2), so each piece's inner face is tangent to
the lumen circle and the pieces share their corners: no gaps and no intrusion by
construction, and no decomposition to run or cache. Where branches meet, a piece that cuts
into another lumen is clipped by that lumen's tangent plane (still convex) or dropped.

A user's mesh goes through CoACD, its parameters recorded and its hulls cached by mesh hash +
parameters (a few-thousand-face vessel takes tens of seconds; DOMAIN.md §6), or, for one
channel, is cut into the same rings (`mesh_rings`): each ring's radius is measured along
each sector edge from the centreline to the mesh's lumen surface.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from twin import atomic
from twin.phantoms.geometry import arc_lengths, frames
from twin.phantoms.library import save_hulls

SECTORS = 12
RING_SPACING = 2.5e-3  # m between collider rings along a centreline
FINE = 50  # steps of a ring spacing to which `mesh_rings` finds a mesh's ends
CLIP_TOLERANCE = 2e-5  # m a piece may reach into a lumen before it is clipped
CLIP_PASSES = 4

Depth = Callable[[np.ndarray], np.ndarray]  # lumen depth of (n, 3) points, m (> 0 inside)


@dataclass(frozen=True)
class Ring:
    """A lumen cross-section: a circle (centre, radius) in the plane of axes u, v, and the
    circle it grows to on the wall side (outer_centre, outer_radius). A measured section
    has a radius along each sector edge instead, (SECTORS + 1, 1): `mesh_rings`."""

    centre: np.ndarray
    u: np.ndarray
    v: np.ndarray
    radius: float | np.ndarray
    outer_centre: np.ndarray
    outer_radius: float | np.ndarray


def tube_rings(points: np.ndarray, radii: np.ndarray, frames: np.ndarray, thickness: float):
    return [
        Ring(p, f[:, 1], f[:, 2], float(r), p, float(r) + thickness)
        for p, r, f in zip(points, radii, frames, strict=True)
    ]


def ring_pieces(rings: list[Ring], sectors: int = SECTORS) -> list[np.ndarray]:
    """Convex pieces (each an (8, 3) point set) tiling the wall between consecutive rings."""
    half = np.pi / sectors
    phi = 2 * half * np.arange(sectors + 1)
    corners = []
    for ring in rings:
        direction = np.cos(phi)[:, None] * ring.u + np.sin(phi)[:, None] * ring.v
        inner = ring.centre + ring.radius / np.cos(half) * direction
        outer = ring.outer_centre + ring.outer_radius / np.cos(half) * direction
        corners.append((inner, outer))
    pieces = []
    for (a_in, a_out), (b_in, b_out) in itertools.pairwise(corners):
        for j in range(sectors):
            s = slice(j, j + 2)
            pieces.append(np.vstack([a_in[s], a_out[s], b_in[s], b_out[s]]))
    return pieces


def mesh_rings(mesh: trimesh.Trimesh, centreline: np.ndarray, thickness: float) -> list[list[Ring]]:
    """Rings for `ring_pieces` cut from a one-channel mesh, every RING_SPACING along its
    centreline, each sector edge's radius measured to the mesh's lumen surface
    (`lumen_radii`); the pieces' outer faces lie `thickness` out. A run of rings ends
    where a ray finds no surface (in front of the entry, past the end), its last ring found
    to a FINE step of the spacing, so the wall is covered to within that of its ends."""
    line = resampled(centreline, RING_SPACING / FINE)
    line_frames = frames(line)

    def ring(k: int) -> Ring | None:
        radii = lumen_radii(mesh, line[k], line_frames[k])
        if radii is None:
            return None
        _, u, v = line_frames[k].T
        r = radii[:, None]
        return Ring(line[k], u, v, r, line[k], r + thickness)

    stations = np.unique(np.r_[np.arange(0, len(line), FINE), len(line) - 1])
    rings = {int(k): ring(int(k)) for k in stations}
    for a, b in itertools.pairwise(stations.tolist()):
        if (rings[a] is None) != (rings[b] is None):
            inside, outside = (a, b) if rings[a] is not None else (b, a)
            edge = rings[inside]
            while abs(inside - outside) > 1:  # bisect for the mesh's end
                mid = (inside + outside) // 2
                found = ring(mid)
                if found is None:
                    outside = mid
                else:
                    inside, edge = mid, found
            rings[inside] = edge
    runs: list[list[tuple[int, Ring]]] = [[]]
    for k in sorted(rings):
        found = rings[k]
        if found is not None:
            runs[-1].append((k, found))
        elif runs[-1]:
            runs.append([])
    return [_spaced(run) for run in runs if len(run) >= 2]


def _spaced(run: list[tuple[int, Ring]]) -> list[Ring]:
    """A run's rings (by index along the fine line) with none nearer than half a spacing to
    the one before; an end found just past a station replaces it. Thin pieces let the tube
    sink deeper into the wall: with the bisection's rings kept (pieces 0.05-1.25 mm long at
    the entry) a jam at the stage's top speed sank 0.72 mm, without them 0.48 mm."""
    kept = [run[0]]
    for k, ring in run[1:-1]:
        if k - kept[-1][0] >= FINE // 2:
            kept.append((k, ring))
    if run[-1][0] - kept[-1][0] < FINE // 2 and len(kept) > 1:
        kept.pop()
    return [ring for _, ring in [*kept, run[-1]]]


def resampled(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points every `spacing` along a polyline, its ends included."""
    arcs = arc_lengths(points)
    keep = np.r_[True, np.diff(arcs) > 0]  # repeated samples would stall the interpolation
    arcs, points = arcs[keep], points[keep]
    at = np.linspace(0.0, arcs[-1], max(2, math.ceil(arcs[-1] / spacing) + 1))
    return np.column_stack([np.interp(at, arcs, points[:, k]) for k in range(3)])


def lumen_radii(mesh: trimesh.Trimesh, point: np.ndarray, frame: np.ndarray) -> np.ndarray | None:
    """The lumen's radius along each of a ring's SECTORS + 1 edges about `point`, in the plane
    across the centreline (`frame`'s columns: tangent, u, v): where a ray from the point
    first meets the mesh's cut by that plane. None if a ray meets none: the point is not
    enclosed by the wall (in front of the entry, beside the mesh, at a hole)."""
    tangent, u, v = frame.T
    segments = trimesh.intersections.mesh_plane(mesh, tangent, point)
    if len(segments) == 0:
        return None
    a = np.stack([(segments[:, 0] - point) @ u, (segments[:, 0] - point) @ v], axis=1)
    e = np.stack([(segments[:, 1] - segments[:, 0]) @ u, (segments[:, 1] - segments[:, 0]) @ v], 1)
    phi = 2 * np.pi * np.arange(SECTORS + 1) / SECTORS
    d = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    # point + λ d = a + μ e, solved for every (ray, segment) by 2-D cross products
    cross_de = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (a[None, :, 0] * e[None, :, 1] - a[None, :, 1] * e[None, :, 0]) / cross_de
        mu = (a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]) / cross_de
    hit = (lam > 0) & (mu >= 0) & (mu <= 1)
    reach = np.where(hit, lam, np.inf).min(axis=1)
    return reach if np.isfinite(reach).all() else None


def ball_pieces(
    centre: np.ndarray, radius: float, thickness: float, sectors: int = SECTORS
) -> list[np.ndarray]:
    """Latitude-longitude tiles of a spherical wall, inner faces tangent to the sphere."""
    pieces = []
    n_lat = sectors // 2
    for i in range(n_lat):
        lat = np.pi * np.array([i, i + 1]) / n_lat - np.pi / 2
        for j in range(sectors):
            lon = 2 * np.pi * np.array([j, j + 1]) / sectors
            d = np.array(
                [
                    [np.cos(a) * np.cos(b), np.cos(a) * np.sin(b), np.sin(a)]
                    for a in lat
                    for b in lon
                ]
            )
            grow = 1 / (np.cos(np.pi / sectors) * np.cos(np.pi / (2 * n_lat)))
            pieces.append(
                np.vstack([centre + radius * grow * d, centre + (radius + thickness) * grow * d])
            )
    return pieces


def clip_to_lumen(pieces: list[np.ndarray], depth: Depth) -> list[np.ndarray]:
    """Clip each piece by the tangent planes of the lumen it cuts into; drop what is left
    inside. Each clip keeps a piece convex (a hull cut by a half-space)."""
    kept = []
    for piece in pieces:
        points: np.ndarray | None = piece
        volume0 = _volume(piece)
        for _ in range(CLIP_PASSES):
            assert points is not None  # the loop breaks as soon as a clip empties it
            probe = _probe_points(points)
            d = depth(probe)
            worst = int(np.argmax(d))
            if d[worst] <= CLIP_TOLERANCE:
                break
            q = probe[worst]
            normal = -_gradient(depth, q)  # points out of the lumen
            plane_point = q + (d[worst] + 0.5 * CLIP_TOLERANCE) * normal
            points = _clip(points, plane_point, normal)
            if points is None or _volume(points) < 0.02 * volume0:
                points = None
                break
        else:
            assert points is not None
            points = None if depth(_probe_points(points)).max() > CLIP_TOLERANCE else points
        if points is not None:
            kept.append(points)
    return kept


def _probe_points(points: np.ndarray) -> np.ndarray:
    """The piece's vertices, edge midpoints and face centres: where a lumen would cut in."""
    hull = ConvexHull(points)
    v = points[hull.vertices]
    tri = points[hull.simplices]
    mids = np.vstack([(tri[:, 0] + tri[:, 1]) / 2, (tri[:, 1] + tri[:, 2]) / 2, tri.mean(axis=1)])
    return np.vstack([v, mids, (2 * tri.mean(axis=1) + tri[:, 0]) / 3])


def _gradient(depth: Depth, q: np.ndarray, h: float = 1e-5) -> np.ndarray:
    offsets = np.vstack([np.eye(3), -np.eye(3)]) * h
    d = depth(q + offsets)
    g = (d[:3] - d[3:]) / (2 * h)
    norm = np.linalg.norm(g)
    return g / norm if norm > 0 else np.array([1.0, 0.0, 0.0])


def _clip(points: np.ndarray, origin: np.ndarray, normal: np.ndarray) -> np.ndarray | None:
    s = (points - origin) @ normal
    inside = s >= 0
    if inside.sum() == 0:
        return None
    new = [points[inside]]
    for i in np.flatnonzero(inside):
        for j in np.flatnonzero(~inside):
            t = s[i] / (s[i] - s[j])
            new.append(points[i] + t * (points[j] - points[i]))
    result = np.vstack(new)
    return result if _volume(result) > 0 else None


def _volume(points: np.ndarray) -> float:
    try:
        return float(ConvexHull(points).volume)
    except (QhullError, ValueError):
        return 0.0


def hull_mesh(points: np.ndarray) -> trimesh.Trimesh:
    hull = ConvexHull(points)
    mesh = trimesh.Trimesh(points[hull.vertices], np.searchsorted(hull.vertices, hull.simplices))
    trimesh.repair.fix_normals(mesh)
    return mesh


# --- CoACD, for a user's mesh -------------------------------------------------------------


@dataclass(frozen=True)
class CoacdParams:
    threshold: float = 0.05
    max_convex_hull: int = -1
    preprocess_mode: str = "auto"
    preprocess_resolution: int = 50
    resolution: int = 2000
    mcts_nodes: int = 20
    mcts_iterations: int = 150
    mcts_max_depth: int = 3
    seed: int = 0


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype="<i8").tobytes())
    return digest.hexdigest()


def cache_key(mesh: trimesh.Trimesh, params: CoacdParams) -> str:
    text = json.dumps({"mesh": mesh_hash(mesh), "coacd": asdict(params)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def default_cache() -> Path:
    root = os.environ.get("TWIN_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "twin"
    )
    return Path(root) / "coacd"


def coacd_hulls(
    mesh: trimesh.Trimesh, params: CoacdParams, cache: Path | None = None
) -> tuple[list[np.ndarray], str, bool]:
    """CoACD hulls of `mesh` (lists of vertices, m), its cache key, and whether it was cached."""
    key = cache_key(mesh, params)
    folder = (cache or default_cache()) / key
    stored = folder / "hulls.npz"
    if stored.exists():
        with np.load(stored) as data:
            return [data[k] for k in sorted(data.files)], key, True
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)), **asdict(params)
    )
    hulls = [np.asarray(vertices, dtype=float) for vertices, _ in parts]
    try:
        with atomic.directory(folder) as tmp:
            save_hulls(tmp / "hulls.npz", hulls)
    except Exception:  # a cache that cannot be written only costs time
        pass
    return hulls, key, False
