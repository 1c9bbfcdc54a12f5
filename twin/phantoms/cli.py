"""`twin phantom import`: a user's mesh becomes a phantom folder (mm at this edge, SI inside).

Every way the input can be bad is refused with one line (TwinError, exit status 2) before
anything is written; the folder is written atomically.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import numpy as np
import trimesh
import typer
from scipy.spatial import cKDTree

from twin.datafile import check_spread, read_number_table
from twin.errors import TwinError
from twin.field import load_coils
from twin.phantoms import checks, decompose
from twin.phantoms.geometry import arc_lengths, frames
from twin.phantoms.library import PLACED_CONFIGURATIONS, Placement, write_phantom

app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)

mm = 1e-3
WORKSPACE_SPAN = 130 * mm  # PaCMag's workspace is a 65 mm-radius, 65 mm-high cylinder
MIN_SPAN = 2 * mm
CENTRELINE_SLACK = 5 * mm
LUMEN_CHECKS = 400  # centreline samples at most tested for lying in the lumen (~2 ms each)
MIN_THRESHOLD = 0.01  # CoACD's concavity threshold runs from 0.01 to 1
# The rings' thickness outward from the lumen's surface: the built-in artery's wall, which
# holds the tube at the stage's top speed (tests/test_phantoms_import.py); beyond a thinner
# wall a ring reaches where nothing else is, for one channel.
RING_THICKNESS = 1.5 * mm
# m a mesh may go on past the centreline's ends with rings: two ring spacings
COVER_SLACK = 2 * decompose.RING_SPACING


def _mm_text(point: np.ndarray) -> str:
    return ", ".join(f"{round(v / mm, 6) + 0.0:.4g}" for v in point)  # no -4.958e-16 for 0


def read_mesh(path: Path, scale: float) -> trimesh.Trimesh:
    """The mesh in metres (the file in mm, times `scale`), refused unless it is usable."""
    if not path.is_file():
        kind = "does not exist" if not path.exists() else "is not a regular file"
        raise TwinError(f"mesh {path} {kind} — check the path")
    if path.suffix.lower() not in (".stl", ".obj"):
        raise TwinError(f"mesh {path} is not .stl or .obj — export it as STL or OBJ")
    try:
        loaded = trimesh.load(path, force="mesh", process=True)
    except Exception as error:  # trimesh raises many kinds for a bad file
        raise TwinError(f"mesh {path} cannot be read ({error}) — is it a valid STL/OBJ?") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise TwinError(f"mesh {path} is empty (no faces) — export the wall as a solid")
    if not np.isfinite(loaded.vertices).all():
        raise TwinError(f"mesh {path} has non-finite (NaN/inf) vertices — repair the export")
    if not (np.isfinite(scale) and scale > 0):
        raise TwinError(f"--scale must be a finite positive number (got {scale})")
    mesh = loaded.copy()
    mesh.apply_scale(scale * mm)
    problem = checks.watertight_problem(mesh)
    if problem:
        raise TwinError(f"mesh {path}: {problem}")
    span = float(np.max(mesh.extents))
    if span > 2 * WORKSPACE_SPAN or span < MIN_SPAN:
        raise TwinError(
            f"mesh {path} is {span / mm:.4g} mm across at --scale {scale:g}, the workspace "
            f"{WORKSPACE_SPAN / mm:.0f} mm — give the --scale that turns the file's units into "
            "mm (1 for mm, 1000 for metres, 25.4 for inches)"
        )
    return mesh


CENTRELINE_COLUMNS = ["x_mm", "y_mm", "z_mm", "radius_mm", "branch"]
MAX_CENTRELINE_ROWS = 100_000
MAX_CENTRELINE_BYTES = 8 << 20  # room for those rows at ~80 bytes each


def read_centreline(path: Path) -> tuple[np.ndarray, np.ndarray | None, tuple[int, ...]]:
    """x_mm,y_mm,z_mm[,radius_mm[,branch]] rows, in mm as the header says (`--scale` is the
    mesh's alone) → m, and each row's line in the file (messages name a row by it)."""

    def columns(header: list[str]) -> None:
        if len(header) < 3 or header != CENTRELINE_COLUMNS[: len(header)]:
            raise TwinError(
                f"centreline {path} has columns {','.join(header)} — give a header line "
                "x_mm,y_mm,z_mm, or x_mm,y_mm,z_mm,radius_mm"
            )

    table, _ = read_number_table(
        path, "centreline", MAX_CENTRELINE_BYTES, MAX_CENTRELINE_ROWS, "centreline sample", columns
    )
    rows, lines = table.values, table.lines
    if len(rows) < 2:
        raise TwinError(f"centreline {path} has one row — give ≥ 2 samples along the lumen")
    points = rows[:, :3] * mm
    radius = rows[:, 3] * mm if rows.shape[1] >= 4 else None
    if radius is not None and (radius <= 0).any():
        row = int(np.argmax(radius <= 0))
        raise TwinError(
            f"centreline {path} row {lines[row]}: radius_mm = {rows[row, 3]:g} — the lumen's "
            "radius must be positive (or leave the column out to have it measured)"
        )
    if (np.linalg.norm(np.diff(points, axis=0), axis=1) == 0).all():
        raise TwinError(f"centreline {path}: all its rows are the same point — give the path")
    check_spread(path, points, "centreline rows")
    return points, radius, lines


def check_centreline_in_mesh(
    path: Path, points: np.ndarray, lines: tuple[int, ...], mesh: trimesh.Trimesh
) -> None:
    """A centreline runs through the lumen: a sample beyond the mesh's bounds (by more than
    CENTRELINE_SLACK, for one that starts just in front of the entry) is in other units or
    belongs to another mesh."""
    low, high = mesh.bounds[0] - CENTRELINE_SLACK, mesh.bounds[1] + CENTRELINE_SLACK
    outside = ((points < low) | (points > high)).any(axis=1)
    if outside.any():
        row = int(np.argmax(outside))
        raise TwinError(
            f"centreline {path} row {lines[row]} at ({_mm_text(points[row])}) mm lies outside "
            "the mesh — it must run through the lumen, in mm (as the mesh is after --scale)"
        )


def check_in_lumen(points: np.ndarray, where: Callable[[int], str], mesh: trimesh.Trimesh) -> None:
    """Every sample lies in the lumen — rays across the centreline there meet the wall all
    round (`decompose.lumen_radii`) — but for a lead-in in front of the entry and a lead-out
    past the far end, each up to CENTRELINE_SLACK. A centreline beside the mesh, or off the
    lumen into the open, passes the hulls' checks: they only ask that it keep clear of them."""
    step = max(1, len(points) // LUMEN_CHECKS)
    checked = np.unique(np.r_[np.arange(0, len(points), step), len(points) - 1])
    arcs = arc_lengths(points)
    line_frames = frames(points)
    enclosed = np.array(
        [decompose.lumen_radii(mesh, points[k], line_frames[k]) is not None for k in checked]
    )
    if not enclosed.any():
        raise TwinError(
            "the centreline never runs through the mesh's lumen: rays across it find no wall "
            "all round — check that it is in mm and belongs to this mesh"
        )
    first, last = checked[enclosed][0], checked[enclosed][-1]
    lead = (checked < first) & (arcs[first] <= CENTRELINE_SLACK)
    lead |= (checked > last) & (arcs[-1] - arcs[last] <= CENTRELINE_SLACK)
    astray = ~enclosed & ~lead
    if astray.any():
        k = int(checked[np.argmax(astray)])
        raise TwinError(
            f"{where(k)} at ({_mm_text(points[k])}) mm is not in the lumen: rays across the "
            "centreline there find no wall all round — it must run through the lumen's middle"
        )


def check_radius(
    given: np.ndarray, measured: np.ndarray, tolerance: float, where: Callable[[int], str]
) -> None:
    """A given lumen radius the mesh's wall does not leave: the hulls on that wall would be
    refused as reaching into the lumen, for the centreline's fault, not theirs."""
    k = int(np.argmax(given - measured))
    if given[k] - measured[k] > tolerance:
        raise TwinError(
            f"{where(k)}: radius_mm = {given[k] / mm:.4g}, but the wall is "
            f"{measured[k] / mm:.3g} mm from it — the centreline is off the lumen's middle "
            "there, or the radius is wrong (leave the column out to have it measured)"
        )


def check_way_in(
    mesh: trimesh.Trimesh, origin: np.ndarray, direction: np.ndarray, problem: str
) -> None:
    """Nothing of the mesh along the ray from `origin`: refused with `problem` otherwise."""
    hits, _, _ = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_location(
        origin[None], direction[None]
    )
    if len(hits):
        nearest = hits[np.argmin(np.linalg.norm(hits - origin, axis=1))]
        raise TwinError(problem.format(at=_mm_text(nearest)))


def estimate_centreline(mesh: trimesh.Trimesh, spacing: float = 1 * mm) -> np.ndarray:
    """Centres of the lumen's cross-sections along the mesh's principal axis: for one
    channel; give --centreline for a branching lumen."""
    centre = mesh.vertices.mean(axis=0)
    _, _, vt = np.linalg.svd(mesh.vertices - centre, full_matrices=False)
    axis = vt[0]
    s = (mesh.vertices - centre) @ axis
    points = []
    for t in np.arange(s.min() + spacing, s.max() - spacing / 2, spacing):
        loops = _section_loops(mesh, centre + t * axis, axis)
        if len(loops) < 2:
            continue  # no hole here: not a lumen cross-section
        inner = min(loops, key=lambda loop: float(np.ptp(loop, axis=0).max()))
        points.append(inner.mean(axis=0))
    if len(points) < 2:
        raise TwinError(
            "no lumen found in the mesh's cross-sections — give its centreline with --centreline"
        )
    return np.array(points)


def _section_loops(mesh: trimesh.Trimesh, origin: np.ndarray, normal: np.ndarray):
    """The closed loops (point sets) where a plane cuts the mesh."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    segments = trimesh.intersections.mesh_plane(mesh, normal, origin)
    if len(segments) == 0:
        return []
    ends = segments.reshape(-1, 3)
    _, index = np.unique(np.round(ends / 1e-9).astype(np.int64), axis=0, return_inverse=True)
    index = index.reshape(-1, 2)
    n = int(index.max()) + 1
    graph = coo_matrix((np.ones(len(index)), (index[:, 0], index[:, 1])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    point_label = label[index.reshape(-1)]
    return [ends[point_label == k] for k in range(count) if (point_label == k).sum() >= 6]


def entry_pose(centreline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The first sample, x along the first few millimetres of the centreline."""
    ahead = centreline[min(len(centreline) - 1, 3)] - centreline[0]
    x = ahead / np.linalg.norm(ahead)
    seed = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    y = np.cross(seed, x)
    y /= np.linalg.norm(y)
    return centreline[0].copy(), np.column_stack([x, y, np.cross(x, y)])


class Collider(StrEnum):
    coacd = "coacd"
    rings = "rings"


def _finer(collider: Collider, threshold: float, max_hulls: int) -> str:
    """What to try when the hulls are too coarse for the lumen."""
    if collider is Collider.rings:
        return "the lumen is not round there: give a centreline through its middle"
    finer = (
        f"--threshold is at CoACD's finest ({MIN_THRESHOLD:g}): try a larger --resolution"
        if threshold <= MIN_THRESHOLD
        else f"try --threshold {max(MIN_THRESHOLD, threshold / 2):g} (now {threshold:g}; slower)"
    )
    if max_hulls != -1:
        finer += " or no --max-hulls"
    return f"{finer}; for one channel, --collider rings (seconds)"


def coacd_collider(mesh: trimesh.Trimesh, params: decompose.CoacdParams) -> tuple[list, dict]:
    """CoACD's hulls of the mesh (cached by mesh hash + parameters), and what made them."""
    start = time.perf_counter()
    hulls, key, cached = decompose.coacd_hulls(mesh, params)
    return hulls, {
        "representation": "coacd",
        **{k: v for k, v in params.__dict__.items()},
        "cache_key": key,
        "mesh_hash": decompose.mesh_hash(mesh),
        "decomposition_s": round(time.perf_counter() - start, 2),
        "cached": cached,
    }


def rings_collider(mesh: trimesh.Trimesh, centreline: np.ndarray) -> tuple[list, dict]:
    """The built-ins' ring hulls, cut from the mesh's lumen surface along the centreline.
    They cover a channel's wall around the centreline, not a closed end past it."""
    ahead = centreline[-1] - centreline[max(0, len(centreline) - 4)]
    check_way_in(
        mesh,
        centreline[-1],
        ahead / np.linalg.norm(ahead),
        "past the centreline's last row the lumen is closed, at ({at}) mm: rings cover a "
        "channel's wall, not its closed end — run the centreline out of an open end, or use "
        "--collider coacd, which covers the end",
    )
    check_rings_cover(mesh, centreline)
    runs = decompose.mesh_rings(mesh, centreline, RING_THICKNESS)
    return [piece for run in runs for piece in decompose.ring_pieces(run)], {
        "representation": "mesh_rings",
        "sectors": decompose.SECTORS,
        "ring_spacing_mm": decompose.RING_SPACING / mm,
        "thickness_mm": RING_THICKNESS / mm,
        "ends_to_mm": decompose.RING_SPACING / decompose.FINE / mm,
    }


def check_rings_cover(mesh: trimesh.Trimesh, centreline: np.ndarray) -> None:
    """Rings cover the wall along the centreline only: refuse a mesh that goes on past
    either end of it by more than COVER_SLACK (the tube would pass through the wall there;
    a centreline over 10 mm of a 50 mm vessel wrote rings for 10 mm, and one in metres for
    0.05 mm)."""
    line = decompose.resampled(centreline, 0.5 * mm)
    nearest = cKDTree(line).query(np.asarray(mesh.vertices))[1]
    for end, inward, name in ((len(line) - 1, len(line) - 2, "last"), (0, 1, "first")):
        axis = line[end] - line[inward]
        axis /= np.linalg.norm(axis)
        beyond = (np.asarray(mesh.vertices)[nearest == end] - line[end]) @ axis
        if len(beyond) and beyond.max() > COVER_SLACK:
            raise TwinError(
                f"the mesh goes on {beyond.max() / mm:.1f} mm past the centreline's {name} "
                "row, where rings would leave its wall open — give the centreline the "
                "lumen's whole length, in mm (or use --collider coacd)"
            )


def fitting_placements(
    mesh: trimesh.Trimesh, extent: float, entry_position: np.ndarray, entry_rotation: np.ndarray
) -> dict[str, Placement]:
    """The centred placements (entry on the tube's axis) that keep the whole mesh inside the
    coils' workspace; refused when none does, as a scenario naming one would be."""
    from twin.phantoms.part import centred_placement

    coils = load_coils()
    placements: dict[str, Placement] = {}
    for configuration in PLACED_CONFIGURATIONS:
        placement = centred_placement(extent, entry_position, configuration, entry_rotation)
        world = mesh.vertices @ placement.rotation.T + placement.position
        if coils.contains(world).all():
            placements[configuration] = placement
    if not placements:
        size = " × ".join(f"{e / mm:.0f}" for e in mesh.extents)
        raise TwinError(
            f"the mesh ({size} mm) does not fit {coils.name}'s workspace (a "
            f"{2e3 * coils.workspace_radius:.0f} mm-wide, {1e3 * coils.workspace_height:.0f} mm-"
            "high cylinder) in any placement along the tube — cut it shorter or check --scale"
        )
    return placements


@app.command("import")
def import_mesh(
    file: Annotated[Path, typer.Argument(help="The wall as a watertight .stl or .obj, in mm.")],
    name: Annotated[str, typer.Option("--name", help="The phantom's name (folder name).")],
    scale: Annotated[float, typer.Option(help="Multiply the file's coordinates first.")] = 1.0,
    centreline: Annotated[
        Path | None,
        typer.Option(
            help="CSV x_mm,y_mm,z_mm[,radius_mm] in mm, from the entry (first row) to the "
            "target 'end' (last row); estimated for one straight-ish channel if absent."
        ),
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Parent folder; default ./phantoms.")] = None,
    collider: Annotated[
        Collider,
        typer.Option(
            help="coacd: CoACD's hulls, any shape (tens of seconds); rings: the wall cut into "
            "rings along the centreline, as the built-ins are, for one round channel."
        ),
    ] = Collider.coacd,
    threshold: Annotated[
        float, typer.Option(min=MIN_THRESHOLD, max=1.0, help="CoACD concavity threshold, 0.01-1.")
    ] = 0.05,
    max_hulls: Annotated[
        int, typer.Option(min=-1, help="CoACD max_convex_hull (-1: no limit).")
    ] = -1,
    resolution: Annotated[int, typer.Option(min=100, help="CoACD sampling resolution.")] = 2000,
    mcts_iterations: Annotated[int, typer.Option(min=1, help="CoACD MCTS iterations.")] = 150,
    preprocess_resolution: Annotated[
        int, typer.Option(min=10, help="CoACD voxel resolution.")
    ] = 50,
    tolerance_mm: Annotated[
        float, typer.Option(min=0.0, help="How far a hull may reach into the lumen's radius.")
    ] = 0.2,
) -> None:
    """Decompose a user's mesh into hulls and write a phantom folder, checked for an open lumen."""
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise TwinError(f"--name {name!r} must be a plain folder name")
    mesh = read_mesh(file, scale)
    if centreline is not None:
        points, radius, lines = read_centreline(centreline)
        check_centreline_in_mesh(centreline, points, lines, mesh)

        def where(k: int) -> str:
            return f"centreline {centreline} row {lines[k]}"
    else:
        points, radius = estimate_centreline(mesh), None

        def where(k: int) -> str:
            return f"the estimated centreline's sample {k + 1}"

    distance = checks.surface_distance(mesh, points)
    inside = mesh.contains(points) if mesh.is_watertight else np.zeros(len(points), bool)
    if inside.any() and centreline is None:
        raise TwinError(
            f"the centreline estimated for one straight-ish channel runs into the wall at "
            f"{int(inside.sum())} of its {len(points)} samples (a branching or curved lumen?) "
            "— give the lumen's centreline with --centreline FILE.csv"
        )
    if inside.any():
        raise TwinError(
            f"{int(inside.sum())} centreline samples lie inside the wall material, not in the "
            "lumen — check that the centreline is in mm"
        )
    check_in_lumen(points, where, mesh)
    if radius is not None:
        check_radius(radius, distance, tolerance_mm * mm, where)
    radius = distance if radius is None else radius
    entry_position, entry_rotation = entry_pose(points)
    check_way_in(
        mesh,
        entry_position,
        -entry_rotation[:, 0],
        "the way in is closed: back from the centreline's first row, the entry, the tube's "
        "axis meets the mesh at ({at}) mm — list the centreline from the open end the tube "
        "goes in by",
    )
    extent = float(np.max(((mesh.vertices - entry_position) @ entry_rotation)[:, 0]))
    placements = fitting_placements(mesh, extent, entry_position, entry_rotation)
    start = time.perf_counter()
    if collider is Collider.rings:
        hulls, made = rings_collider(mesh, points)
    else:
        params = decompose.CoacdParams(
            threshold=threshold,
            max_convex_hull=max_hulls,
            resolution=resolution,
            mcts_iterations=mcts_iterations,
            preprocess_resolution=preprocess_resolution,
        )
        hulls, made = coacd_collider(mesh, params)
    report = checks.lumen_check(hulls, points, radius, tolerance_mm * mm)
    if not report.open:
        raise TwinError(
            f"the {len(hulls)} hulls seal the lumen at {report.sealed_samples} centreline "
            f"samples — {_finer(collider, threshold, max_hulls)}"
        )
    if not report.clearance_kept:
        where = np.round(points[report.worst_sample] / mm, 1).tolist()
        raise TwinError(
            f"a hull reaches {report.worst_intrusion / mm:.2f} mm into the lumen at {where} mm "
            f"(tolerance {tolerance_mm:g} mm) — {_finer(collider, threshold, max_hulls)}, or "
            f"allow it with --tolerance-mm {math.ceil(report.worst_intrusion / mm * 10) / 10:g}"
        )
    folder = (out if out is not None else Path("phantoms")) / name
    write_phantom(
        folder,
        name=name,
        mesh=mesh,
        hulls=hulls,
        centreline=points,
        radius=radius,
        branch=np.zeros(len(points), dtype=int),
        branch_names=("lumen",),
        targets={"end": points[-1]},
        entry_position=entry_position,
        entry_rotation=entry_rotation,
        placements=placements,
        parameters={"source": str(file), "scale": scale, "file_units": "mm"},
        scaled=f"the file's coordinates × {scale:g}, read in mm",
        collider=made,
        checks={
            "watertight": True,
            "lumen_open": report.open,
            "worst_hull_intrusion_mm": round(report.worst_intrusion / mm, 4),
            "centreline": "given" if centreline is not None else "estimated",
        },
    )
    for configuration in PLACED_CONFIGURATIONS:
        if configuration not in placements:
            typer.echo(
                f"left out the {configuration} placement: the mesh does not fit the workspace "
                "that way (place it with phantom.position_mm)"
            )
    cached = ", cached" if made.get("cached") else ""
    typer.echo(
        f"wrote {folder}: {len(hulls)} {made['representation']} hulls{cached} in "
        f"{time.perf_counter() - start:.1f} s, worst intrusion {report.worst_intrusion / mm:.3f} mm"
    )
    typer.echo(
        f"entry at ({_mm_text(points[0])}) mm, the centreline's first sample; target 'end' at "
        f"({_mm_text(points[-1])}) mm, its last"
    )
