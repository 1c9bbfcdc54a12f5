"""The built-in phantoms, generated from anatomical parameters (DOMAIN.md §6), scaled as
printed phantoms for this rig are: the tube is 3 mm across with 4 mm magnets at its tip, bends
at most one flexure limit per 3.3 mm (a radius of ≥ 140 mm in one flexure plane, ≥ 99 mm
across both) and works in PaCMag's 65 mm × 65 mm cylinder.

Phantom frame: the entry at the origin, insertion along +x; the artery branches in x-y.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import trimesh

from twin.phantoms import decompose
from twin.phantoms.geometry import Ball, HalfEllipsoid, Primitive, Tube, frames, lumen_depth
from twin.phantoms.geometry import wall_solid as build_wall

mm = 1e-3
SAMPLE_SPACING = 0.5 * mm  # centreline samples


@dataclass(frozen=True)
class Generated:
    """Everything a phantom folder holds, before it is written (SI units)."""

    name: str
    mesh: trimesh.Trimesh
    hulls: list[np.ndarray]
    centreline: np.ndarray  # (n, 3)
    radius: np.ndarray  # (n,)
    branch: np.ndarray  # (n,) index into branch_names
    branch_names: tuple[str, ...]
    targets: dict[str, np.ndarray]
    entry_position: np.ndarray
    entry_rotation: np.ndarray
    parameters: dict  # what it was generated from, mm and degrees
    scaled: str  # what is scaled from anatomy, in words
    collider: dict  # representation and its parameters
    primitives: list[Primitive] = field(default_factory=list)

    def depth(self, points: np.ndarray) -> np.ndarray:
        return lumen_depth(self.primitives, points)


# --- tube reach -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Reach:
    """The combined manipulator's geometric limits for reach checks."""

    length: float = 100 * mm
    radius: float = 1.5 * mm
    magnet_radius: float = 2.0 * mm
    magnet_length: float = 2.0 * mm
    min_bend_radius: float = 140 * mm  # one flexure plane: 30 flexures of 1.36° over 100 mm
    max_turn: float = math.radians(40.8)  # one plane (57.7° needs both series, diagonally)


def combined_reach() -> Reach:
    """The limits of the combined design, from its flexures (paper Eqs. 2-3)."""
    from twin.design import load_design
    from twin.model.chain import build_chain

    design = load_design("combined")
    chain = build_chain(design)
    per_plane = [f for f in chain.flexures if f.primary == "z"]
    turn = sum(f.limit for f in per_plane)
    return Reach(
        length=chain.length,
        radius=chain.radius,
        magnet_radius=design.magnets.outer_radius,
        magnet_length=chain.magnet_count * chain.magnet_thickness,
        min_bend_radius=chain.length / turn,
        max_turn=turn,
    )


def reach_path(
    target: np.ndarray, bend_radius: float, samples: int = 400
) -> tuple[np.ndarray, np.ndarray, float]:
    """A tube shape ending at `target` (phantom frame): straight along +x, then one arc of
    `bend_radius` in the plane of x and the target. Returns the path (n, 3), each sample's
    distance back from the tip (m), and the arc's turn (rad)."""
    lateral = np.array([0.0, target[1], target[2]])
    offset = float(np.linalg.norm(lateral))
    if offset < 1e-9:
        xs = np.linspace(target[0] - 0.1, target[0], samples)
        path = np.column_stack([xs, np.zeros(samples), np.zeros(samples)])
        return path, target[0] - xs, 0.0
    e = lateral / offset
    turn = math.acos(1 - offset / bend_radius)
    start = target[0] - bend_radius * math.sin(turn)
    phi = np.linspace(0, turn, samples)
    arc_x = start + bend_radius * np.sin(phi)
    arc_y = bend_radius * (1 - np.cos(phi))
    lead = np.linspace(min(start, 0.0) - 5 * mm, start, samples // 4, endpoint=False)
    x = np.concatenate([lead, arc_x])
    y = np.concatenate([np.zeros_like(lead), arc_y])
    path = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)]) + y[:, None] * e
    step = np.linalg.norm(np.diff(path, axis=0), axis=1)
    back = np.concatenate([np.cumsum(step[::-1])[::-1], [0.0]])
    return path, back, turn


def reach_clearance(
    depth: Callable[[np.ndarray], np.ndarray], target: np.ndarray, reach: Reach
) -> tuple[float, float]:
    """The best clearance (m; ≥ 0 means the tube fits) over bend radii from the limit up,
    of a straight + arc tube ending at `target`, counting only the part inside the phantom
    (x ≥ 0); magnets at the tip. Returns (clearance, bend radius)."""
    best = (-np.inf, reach.min_bend_radius)
    for factor in (1.0, 1.1, 1.25, 1.5, 2.0, 3.0, 5.0):
        bend = reach.min_bend_radius * factor
        path, back, turn = reach_path(target, bend)
        if turn > reach.max_turn or bend * turn > reach.length:
            continue
        inside = path[:, 0] >= 0
        need = np.where(back <= reach.magnet_length, reach.magnet_radius, reach.radius)
        clearance = float(np.min(depth(path[inside]) - need[inside]))
        if clearance > best[0]:
            best = (clearance, bend)
    return best


# --- artery ---------------------------------------------------------------------------------

ARTERY = {
    "scale": 2.0,
    "parent_diameter_mm": 6.8,  # common carotid
    "parent_taper": 0.9,  # end / start diameter
    "parent_length_mm": 12.5,  # anatomical, before scaling
    "internal_diameter_mm": 5.6,  # internal carotid, 5-8.6
    "external_diameter_mm": 4.3,  # external carotid, 4.1-4.3
    "daughter_taper": 0.9,
    "daughter_length_mm": 17.5,
    "internal_angle_deg": 15.0,  # from the parent axis; 40° between daughters (36-49°)
    "external_angle_deg": 25.0,
    "undulation_amplitude_mm": 0.2,
    "undulation_half_waves": 2,
    "bulb_ratio": 1.05,  # carotid bulb: a ball at the fork, this much wider than the parent
    "wall_mm": 1.5,
}


def _channel(start, direction, normal, length, r0, r1, amplitude, half_waves):
    n = max(round(length / SAMPLE_SPACING), 2) + 1
    s = np.linspace(0.0, length, n)
    wiggle = amplitude * np.sin(math.pi * half_waves * s / length)
    points = start + s[:, None] * direction + wiggle[:, None] * normal
    return points, np.linspace(r0, r1, n)


def artery(reach: Reach | None = None) -> Generated:
    p = ARTERY
    k = p["scale"] * mm
    wall = p["wall_mm"] * mm
    r0 = p["parent_diameter_mm"] / 2 * k
    r0_end = r0 * p["parent_taper"]
    length0 = p["parent_length_mm"] * k
    z = np.array([0.0, 0.0, 1.0])
    parent, parent_r = _channel(
        np.zeros(3),
        np.array([1.0, 0, 0]),
        np.array([0.0, 1, 0]),
        length0,
        r0,
        r0_end,
        p["undulation_amplitude_mm"] * k,
        p["undulation_half_waves"],
    )
    fork = parent[-1]
    channels = [(parent, parent_r)]
    names = ["parent"]
    targets = {}
    for name, sign in (("internal", 1.0), ("external", -1.0)):
        angle = math.radians(p[f"{name}_angle_deg"]) * sign
        direction = np.array([math.cos(angle), math.sin(angle), 0.0])
        r = p[f"{name}_diameter_mm"] / 2 * k
        points, radii = _channel(
            fork,
            direction,
            z,
            p["daughter_length_mm"] * k,
            r,
            r * p["daughter_taper"],
            p["undulation_amplitude_mm"] * k * sign,
            p["undulation_half_waves"],
        )
        channels.append((points, radii))
        names.append(name)
        targets[f"{name}_end"] = points[-round(3 * mm / SAMPLE_SPACING)]
    primitives: list[Primitive] = [
        Tube(parent, parent_r, open_start=True),
        Ball(fork, float(r0_end * p["bulb_ratio"])),
        *(Tube(c, r, open_end=True) for c, r in channels[1:]),
    ]
    mesh = build_wall(primitives, [wall] * len(primitives))
    depth = lambda q: lumen_depth(primitives, q)  # noqa: E731
    pieces = []
    for points, radii in channels:
        rings_at = np.unique(
            np.r_[
                np.arange(0, len(points), int(decompose.RING_SPACING / SAMPLE_SPACING)),
                len(points) - 1,
            ]
        )
        rings = decompose.tube_rings(
            points[rings_at], radii[rings_at], frames(points)[rings_at], wall
        )
        pieces += decompose.ring_pieces(rings)
    pieces += decompose.ball_pieces(fork, float(r0_end * p["bulb_ratio"]), wall)
    hulls = decompose.clip_to_lumen(pieces, depth)
    centreline = np.vstack([c for c, _ in channels])
    radius = np.concatenate([r for _, r in channels])
    branch = np.concatenate([np.full(len(c), i) for i, (c, _) in enumerate(channels)])
    return Generated(
        name="artery",
        mesh=mesh,
        hulls=hulls,
        centreline=centreline,
        radius=radius,
        branch=branch,
        branch_names=tuple(names),
        targets=targets,
        entry_position=np.zeros(3),
        entry_rotation=np.eye(3),
        parameters=dict(p),
        scaled=(
            "every length ×2 from a carotid bifurcation (DOMAIN.md §6): the 4 mm magnets at the "
            "tube's tip need an external carotid wider than 4.2 mm, and the tube's ≥ 140 mm bend "
            "radius needs the width to turn into a 25° branch; angles are anatomical"
        ),
        collider=_ring_collider(wall),
        primitives=primitives,
    )


def _ring_collider(thickness: float) -> dict:
    return {
        "representation": "ring_hulls",
        "sectors": decompose.SECTORS,
        "ring_spacing_mm": decompose.RING_SPACING / mm,
        "thickness_mm": thickness / mm,
        "clip_tolerance_mm": decompose.CLIP_TOLERANCE / mm,
    }


# --- heart ----------------------------------------------------------------------------------

HEART = {
    "scale": 0.55,
    "sinotubular_diameter_mm": 25.7,
    "annulus_diameter_mm": 22.0,  # 20.6-23
    "sinus_diameter_mm": 31.0,  # sinuses of Valsalva
    "aorta_length_mm": 33.0,  # entry to the valve, anatomical
    "valve_opening_diameter_mm": 16.4,  # open leaflets, ~0.75 of the annulus
    "valve_thickness_mm": 1.5,  # after scaling: the leaflet plate
    "ventricle_diameter_mm": 48.0,  # 39-59
    "ventricle_length_ratio": 1.4,
    "aorta_wall_mm": 1.5,
    "ventricle_wall_mm": 2.5,
}


def _heart_profile(p: dict) -> tuple[np.ndarray, float, float, float]:
    """The lumen's (x, r) profile from the entry to the apex, and x of valve, base, apex."""
    k = p["scale"] * mm
    r_stj = p["sinotubular_diameter_mm"] / 2 * k
    r_sinus = p["sinus_diameter_mm"] / 2 * k
    r_ann = p["annulus_diameter_mm"] / 2 * k
    r_valve = p["valve_opening_diameter_mm"] / 2 * k
    x_valve = p["aorta_length_mm"] * k
    x_base = x_valve + p["valve_thickness_mm"] * mm
    big = p["ventricle_diameter_mm"] / 2 * k
    length = p["ventricle_diameter_mm"] * p["ventricle_length_ratio"] * k
    x_sinus0 = x_valve * 0.55
    xs = np.linspace(0, x_valve, 41)
    bulge = np.where(
        xs > x_sinus0, np.sin(np.pi * np.clip((xs - x_sinus0) / (x_valve - x_sinus0), 0, 1)), 0
    )
    taper = r_stj + (r_ann - r_stj) * np.clip((xs - x_sinus0) / (x_valve - x_sinus0), 0, 1)
    aorta = np.column_stack([xs, taper + (r_sinus - r_stj) * bulge])
    phi = np.linspace(0, np.pi / 2, 31)
    ellipse = np.column_stack([x_base + length * np.sin(phi), big * np.cos(phi)])
    profile = np.vstack(
        [
            aorta,
            np.column_stack([np.full(4, x_valve), np.linspace(r_ann, r_valve, 5)[1:]]),
            [[x_base, r_valve]],
            np.column_stack([np.full(3, x_base), np.linspace(r_valve, big, 5)[1:-1]]),
            ellipse,
        ]
    )
    return profile, x_valve, x_base, x_base + length


def _profile_radius(profile: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Distance from axis points (x, 0, 0) to the surface of revolution of `profile`."""
    a, b = profile[:-1], profile[1:]
    ab = b - a
    q = np.column_stack([xs, np.zeros_like(xs)])
    best = np.full(len(xs), np.inf)
    for k in range(len(a)):
        t = np.clip((q - a[k]) @ ab[k] / max(ab[k] @ ab[k], 1e-18), 0, 1)
        best = np.minimum(best, np.linalg.norm(q - (a[k] + t[:, None] * ab[k]), axis=1))
    return best


def heart(reach: Reach | None = None) -> Generated:
    p = HEART
    reach = reach or combined_reach()
    k = p["scale"] * mm
    profile, x_valve, x_base, x_apex = _heart_profile(p)
    n_aorta = 41
    aorta = Tube(
        np.column_stack([profile[:n_aorta, 0], np.zeros((n_aorta, 2))]),
        profile[:n_aorta, 1],
        open_start=True,
    )
    r_valve = p["valve_opening_diameter_mm"] / 2 * k
    valve = Tube(
        np.array([[x_valve - 0.5 * mm, 0, 0], [x_base + 0.5 * mm, 0, 0]]),
        np.array([r_valve, r_valve]),
    )
    big = p["ventricle_diameter_mm"] / 2 * k
    ventricle = HalfEllipsoid(x_base, x_apex - x_base, big)
    primitives: list[Primitive] = [aorta, valve, ventricle]
    walls = [p["aorta_wall_mm"] * mm, p["aorta_wall_mm"] * mm, p["ventricle_wall_mm"] * mm]
    mesh = build_wall(primitives, walls)

    xs = np.arange(0, x_apex - 3 * mm, SAMPLE_SPACING)
    centreline = np.column_stack([xs, np.zeros((len(xs), 2))])
    radius = _profile_radius(profile, xs)

    # Targets: tube tips of straight + arc shapes through the valve, kept ≥ 3 mm (magnet
    # radius + 1 mm) from the ventricle wall: A towards the apex on the axis, B bent in the
    # phantom's x-z plane and C in its x-y plane, so that a rehearsal steers in both.
    depth = lambda q: lumen_depth(primitives, q)  # noqa: E731
    length = x_apex - x_base
    targets = {"A": np.array([x_base + 0.7 * length, 0.0, 0.0])}
    for name, psi, bend, along in (
        ("B", math.pi / 2, reach.min_bend_radius, 0.5),
        ("C", 0.0, reach.min_bend_radius, 0.45),
    ):
        e = np.array([0.0, math.cos(psi), math.sin(psi)])
        x = x_base + along * length
        start = -8 * mm  # bend from 8 mm before the entry: the valve passes the bent tube
        lateral = bend - math.sqrt(bend**2 - (x - start) ** 2)
        targets[name] = np.array([x, 0.0, 0.0]) + lateral * e

    rings = []
    normals = _profile_normals(profile)
    resampled, res_normals = _thin(profile, normals)
    thickness = walls[0]
    for (x, r), (nx, nr) in zip(resampled, res_normals, strict=True):
        rings.append(
            decompose.Ring(
                np.array([x, 0, 0]),
                np.array([0.0, 1, 0]),
                np.array([0.0, 0, 1]),
                float(r),
                np.array([x + thickness * nx, 0, 0]),
                float(r + thickness * nr),
            )
        )
    # 16 sectors: a seam stands r·(1/cos(π/16) − 1) ≈ 0.23 mm off the 11.6 mm ventricle wall.
    hulls = [h for h in decompose.ring_pieces(rings, 16) if decompose._volume(h) > 0]
    del depth
    return Generated(
        name="heart",
        mesh=mesh,
        hulls=hulls,
        centreline=centreline,
        radius=radius,
        branch=np.zeros(len(xs), dtype=int),
        branch_names=("aorta_to_apex",),
        targets=targets,
        entry_position=np.zeros(3),
        entry_rotation=np.eye(3),
        parameters=dict(p),
        scaled=(
            "every anatomical length ×0.55 (a 48 mm ventricle 67 mm long does not fit the 65 mm "
            "workspace with the aortic root in front of it); valve plate and walls are not "
            "scaled (printable ≥ 1.5 mm); the ventricle is coaxial with the aortic root, which "
            "in a heart is tilted from the ventricle's long axis"
        ),
        collider={**_ring_collider(thickness), "sectors": 16, "revolved": True},
        primitives=primitives,
    )


def _profile_normals(profile: np.ndarray) -> np.ndarray:
    """Unit normals of the (x, r) profile pointing into the wall (tangent turned +90°),
    averaged at the vertices (mitred) so neighbouring pieces meet."""
    t = np.diff(profile, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    seg = np.column_stack([-t[:, 1], t[:, 0]])
    n = np.vstack([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _thin(profile: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Profile vertices about `decompose.RING_SPACING` apart, keeping corners (turns over
    20°) and ends."""
    t = np.diff(profile, axis=0)
    heading = np.arctan2(t[:, 1], t[:, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading))))
    corner = np.concatenate([[True], turn > math.radians(20), [True]])
    keep = [0]
    for k in range(1, len(profile)):
        far = np.linalg.norm(profile[k] - profile[keep[-1]]) >= decompose.RING_SPACING
        if corner[k] or far:
            keep.append(k)
    return profile[keep], normals[keep]


BUILTINS = {"artery": artery, "heart": heart}


def checks_of(g: Generated, reach: Reach) -> dict:
    """The figures a folder records (mm): lumen checks, wall, coverage, reach."""
    from twin.phantoms import checks

    lumen = checks.lumen_check(g.hulls, g.centreline, g.radius)
    wall = checks.wall_thickness(g.mesh, g.depth, outer_depth=0.9 * _min_wall(g))
    reach_mm = {}
    for name, target in g.targets.items():
        clearance, bend = reach_clearance(g.depth, target, reach)
        reach_mm[name] = {"clearance_mm": round(clearance / mm, 3), "bend_radius_mm": bend / mm}
    return {
        "watertight": checks.watertight_problem(g.mesh) is None,
        "lumen_open": lumen.open,
        "worst_hull_intrusion_mm": round(lumen.worst_intrusion / mm, 4),
        "min_wall_mm": round(float(wall.min()) / mm, 3),
        "wall_coverage": round(checks.wall_coverage(g.mesh, g.depth, g.hulls), 4),
        "reach": reach_mm,
    }


def _min_wall(g: Generated) -> float:
    walls = [v for k, v in g.parameters.items() if k.endswith("wall_mm")]
    return min(walls) * mm


def write_builtin(name: str, folder) -> Generated:
    """Generate `name` and write its folder (tools/generate_phantoms.py)."""
    from twin.phantoms.library import PLACED_CONFIGURATIONS, Placement, write_phantom
    from twin.phantoms.part import centred_placement

    reach = combined_reach()
    g = BUILTINS[name](reach)
    extent = float(g.mesh.bounds[1, 0] - g.entry_position[0])
    placements: dict[str, Placement] = {
        c: centred_placement(extent, g.entry_position, c) for c in PLACED_CONFIGURATIONS
    }
    write_phantom(
        folder,
        name=g.name,
        mesh=g.mesh,
        hulls=g.hulls,
        centreline=g.centreline,
        radius=g.radius,
        branch=g.branch,
        branch_names=g.branch_names,
        targets=g.targets,
        entry_position=g.entry_position,
        entry_rotation=g.entry_rotation,
        placements=placements,
        parameters={**g.parameters, "stage_retraction_mm": round((extent / 2 + 1e-3) / mm, 3)},
        scaled=g.scaled,
        collider=g.collider,
        checks=checks_of(g, reach),
        overwrite=True,  # the shipped folders: a fresh clone has no record that twin wrote them
    )
    return g
