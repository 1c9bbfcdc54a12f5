"""`twin phantom import`: a good mesh writes the folder; a bad one is one line, exit 2, and
nothing written."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from twin.bench import phantom as bench_phantom
from twin.phantoms import checks, decompose, geometry
from twin.phantoms.library import load_phantom

REPO = Path(__file__).resolve().parent.parent
# Small CoACD settings: a 30 mm tube decomposes in about a second into ~20 hulls.
FAST = [
    "--threshold",
    "0.02",
    "--resolution",
    "500",
    "--mcts-iterations",
    "20",
    "--preprocess-resolution",
    "30",
]


def twin(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "TWIN_CACHE": str(tmp / "cache"), "PYTHONPATH": str(REPO)}
    return subprocess.run(
        [sys.executable, "-m", "twin.cli", "phantom", "import", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp,
        env=env,
    )


def tube(path: Path, height: float = 30.0, **kw) -> Path:
    trimesh.creation.annulus(r_min=4.0, r_max=5.5, height=height, sections=32, **kw).export(path)
    return path


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_good_mesh_writes_the_folder(tmp_path: Path) -> None:
    mesh = tube(tmp_path / "tube.stl")
    result = twin(tmp_path, str(mesh), "--name", "tube", *FAST)
    assert result.returncode == 0, result.stderr
    p = load_phantom(tmp_path / "phantoms" / "tube")
    assert p.metadata["collider"]["representation"] == "coacd"
    assert p.metadata["checks"]["lumen_open"] and len(p.hulls) >= 4
    assert np.allclose(p.radius, 4e-3, atol=0.1e-3)  # the estimated clearance: r_min
    assert np.allclose(p.centreline[:, :2], 0, atol=0.1e-3)  # along the tube's axis
    assert abs(p.entry_rotation[2, 0]) == pytest.approx(1.0)
    # a second import comes from the cache keyed by mesh hash + parameters
    again = twin(tmp_path, str(mesh), "--name", "tube2", *FAST, "--out", "elsewhere")
    assert again.returncode == 0 and "cached" in again.stdout
    key = load_phantom(tmp_path / "elsewhere" / "tube2").metadata["collider"]["cache_key"]
    assert key == p.metadata["collider"]["cache_key"]


def test_a_placement_the_mesh_does_not_fit_is_left_out(tmp_path: Path) -> None:
    """80 mm long: it fits PaCMag's 130 mm-wide workspace lying down, not its 65 mm height
    standing up; the folder holds the placement a scenario can use, and says so."""
    mesh = tube(tmp_path / "long.stl", height=80.0)
    # (this coarse, fast decomposition keeps the 80 mm lumen's clearance to 0.4 mm)
    result = twin(tmp_path, str(mesh), "--name", "long", *FAST, "--tolerance-mm", "0.5")
    assert result.returncode == 0, result.stderr
    assert "left out the vertical placement" in result.stdout
    assert set(load_phantom(tmp_path / "phantoms" / "long").placements) == {"horizontal"}


def vessel(folder: Path) -> tuple[Path, Path, np.ndarray, np.ndarray]:
    """A channel like the artery's parent, as a user would export it: 50 mm long, 4 mm off
    straight, its lumen radius tapering 6 -> 5 mm with three 0.4 mm undulations, its wall
    1.5 mm. The mesh and its centreline (every other station) in mm, and the path and radius
    (m) the mesh was made from."""
    n, m = 120, 48
    s = np.linspace(0.0, 1.0, n)
    path = np.column_stack([50.0 * s, 4.0 * s**2, 0 * s])
    radius = 6.0 - s + 0.4 * np.sin(6 * np.pi * s)
    frames = geometry.frames(path)
    phi = 2 * np.pi * np.arange(m) / m
    around = np.cos(phi)[None, :, None] * frames[:, None, :, 1]
    around = around + np.sin(phi)[None, :, None] * frames[:, None, :, 2]

    def ring(r: np.ndarray) -> np.ndarray:
        return (path[:, None] + r[:, None, None] * around).reshape(-1, 3)

    def at(i: int, j: int) -> int:
        return i * m + j % m

    out = n * m  # the outer surface's vertices follow the inner's
    faces = []
    for i in range(n - 1):
        for j in range(m):
            a, b, c, d = at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)
            faces += [
                [out + a, out + b, out + c],
                [out + a, out + c, out + d],
                [a, c, b],
                [a, d, c],
            ]
    for i, flip in ((0, True), (n - 1, False)):
        for j in range(m):
            a, b = at(i, j), at(i, j + 1)
            ends = [[a, out + a, out + b], [a, out + b, b]]
            faces += [f[::-1] for f in ends] if flip else ends
    mesh = trimesh.Trimesh(np.vstack([ring(radius), ring(radius + 1.5)]), faces)
    if mesh.volume < 0:
        mesh.invert()
    stl, csv = folder / "vessel.stl", folder / "vessel.csv"
    mesh.export(stl)
    table = np.column_stack([path, radius])[::2]
    rows = "\n".join(",".join(f"{v:.4f}" for v in row) for row in table)
    csv.write_text(f"x_mm,y_mm,z_mm,radius_mm\n{rows}\n")
    return stl, csv, path * 1e-3, radius * 1e-3


def test_rings_cut_a_curved_tapered_vessel_in_seconds(tmp_path: Path) -> None:
    """CoACD's default hulls reach 1.14 mm into this lumen (measured: 37 s, refused); the
    rings follow the lumen's surface to 0.1 mm and leave no gap in the wall between the
    centreline's ends, where the tube would leak through."""
    stl, csv, path, radius = vessel(tmp_path)
    result = twin(
        tmp_path, str(stl), "--name", "v", "--centreline", str(csv), "--collider", "rings"
    )
    assert result.returncode == 0, result.stderr
    p = load_phantom(tmp_path / "phantoms" / "v")
    assert p.metadata["collider"]["representation"] == "mesh_rings"
    assert p.metadata["checks"]["worst_hull_intrusion_mm"] <= 0.12
    assert all(h.shape == (8, 3) for h in p.hulls)  # as cheap to collide as the built-ins'
    # none thin (the vessel runs along x): a thin piece lets the tube sink deeper
    assert min(np.ptp(h[:, 0]) for h in p.hulls) >= 0.5 * decompose.RING_SPACING
    # probes 0.5 mm into the wall all round, at the stations of the mesh's own path
    frames = geometry.frames(path)
    phi = np.linspace(0.0, 2 * np.pi, 96, endpoint=False)
    directions = np.cos(phi)[None, :, None] * frames[:, None, :, 1]
    directions = directions + np.sin(phi)[None, :, None] * frames[:, None, :, 2]
    probes = path[:, None] + (radius + 0.5e-3)[:, None, None] * directions
    # strictly between the centreline's ends: its first and last samples are stations 0, 118
    covered = checks.inside_any(checks.hull_equations(p.hulls), probes[1:118].reshape(-1, 3))
    assert covered.all(), f"{int((~covered).sum())} probes in the wall lie in no hull"


@pytest.mark.parametrize("angle_deg", [-45.0, 0.0])
def test_the_tube_stays_inside_an_imported_vessel_at_top_speed(
    tmp_path: Path, angle_deg: float
) -> None:
    """The contacts tests' insertion (tests/test_contacts.py), through the imported rings."""
    stl, csv, _, _ = vessel(tmp_path)
    result = twin(
        tmp_path, str(stl), "--name", "v", "--centreline", str(csv), "--collider", "rings"
    )
    assert result.returncode == 0, result.stderr
    plant, part, _ = bench_phantom.scene("planar", str(tmp_path / "phantoms" / "v"), "horizontal")
    wanted = bench_phantom.steering("horizontal", 1.1, angle=np.radians(angle_deg))
    run = bench_phantom.insert(plant, part, 13e-3 - plant.stage.start, wanted, 2.0)
    assert plant.state().tip_position[0] > part.position[0] + 30e-3  # 30 mm in, at least
    assert -np.inf < run.worst_excess <= 0.0  # every segment in the lumen
    assert plant.worst_wall_depth <= 0.5e-3 and run.self_contacts == 0


def _cup(path: Path) -> Path:
    """The tube closed at its +z end by a 1.5 mm cap: a blind channel (lumen r 4 mm)."""
    outer = trimesh.creation.cylinder(radius=5.5, height=30.0, sections=32)
    inner = trimesh.creation.cylinder(radius=4.0, height=30.0, sections=32)
    inner.apply_translation([0, 0, -1.5])  # open at z = -15, closed from 13.5 to 15
    trimesh.boolean.difference([outer, inner], engine="manifold").export(path)
    return path


def test_centreline_is_read_in_mm_whatever_the_mesh_scale(tmp_path: Path) -> None:
    """A mesh in metres with --scale 1000, and the centreline in mm as its header says."""
    mesh = trimesh.creation.annulus(r_min=4e-3, r_max=5.5e-3, height=30e-3, sections=32)
    mesh.export(tmp_path / "metres.stl")
    (tmp_path / "c.csv").write_text("x_mm,y_mm,z_mm\n0,0,-14\n0,0,14\n")
    args = ["--scale", "1000", "--centreline", str(tmp_path / "c.csv"), "--collider", "rings"]
    result = twin(tmp_path, str(tmp_path / "metres.stl"), "--name", "m", *args)
    assert result.returncode == 0, result.stderr
    assert "entry at (0, 0, -14) mm" in result.stdout  # which end the tube goes in by
    p = load_phantom(tmp_path / "phantoms" / "m")
    assert np.allclose(p.centreline[[0, -1], 2], [-14e-3, 14e-3])
    assert np.allclose(p.radius, 4e-3, atol=0.05e-3)


def _open_box(path: Path) -> Path:
    box = trimesh.creation.box(extents=(10, 10, 10))
    trimesh.Trimesh(box.vertices, box.faces[2:]).export(path)  # one side missing
    return path


def _inverted(path: Path) -> Path:
    mesh = trimesh.creation.annulus(r_min=4.0, r_max=5.5, height=30.0, sections=32)
    mesh.invert()
    mesh.export(path)
    return path


def _nan(folder: Path) -> Path:
    path = folder / "nan.stl"
    path.write_text(
        "solid x\nfacet normal 0 0 1\nouter loop\nvertex nan 0 0\nvertex 1 0 0\n"
        "vertex 0 1 0\nendloop\nendfacet\nendsolid x\n"
    )
    return path


def _branched(folder: Path) -> Path:
    """The shipped artery's wall: its centreline forks, which one estimated channel is not."""
    path = folder / "branched.stl"
    shutil.copyfile(REPO / "assets" / "phantoms" / "artery" / "visual.stl", path)
    return path


@pytest.mark.parametrize(
    ("make", "args", "expected"),
    [
        (lambda d: (d / "junk.stl").write_bytes(b"\x00garbage") or d / "junk.stl", [], "mesh"),
        (lambda d: (d / "empty.stl").write_text("") or d / "empty.stl", [], "mesh"),
        (lambda d: _open_box(d / "open.stl"), [], "watertight"),
        (lambda d: _inverted(d / "inside-out.stl"), [], "flip its normals"),  # said: close holes
        (_nan, [], "mesh"),
        (lambda d: tube(d / "big.stl"), ["--scale", "1000"], "--scale"),
        (lambda d: tube(d / "seal.stl"), ["--threshold", "0.9", "--max-hulls", "1"], "threshold"),
        (lambda d: tube(d / "long.stl", height=150.0), [], "does not fit"),
        (lambda d: tube(d / "t.stl"), ["--threshold", "-1"], "--threshold"),
        (lambda d: tube(d / "r.stl"), ["--centreline", "{negative}"], "must be positive"),
        (lambda d: tube(d / "f.stl"), ["--centreline", "{beyond}"], "row 4 at (0, 0, -500)"),
        (lambda d: tube(d / "h.stl"), ["--centreline", "{unnamed}"], "give a header line"),
        (lambda d: tube(d / "s.stl"), ["--centreline", "{short}"], "row 3 has 3 values"),
        (_branched, [], "give the lumen's centreline with --centreline"),
        (lambda d: tube(d / "o.stl"), ["--centreline", "{beside}", "--collider", "rings"], "never"),
        (lambda d: tube(d / "b.stl"), ["--centreline", "{beside}"], "never runs through"),
        (lambda d: tube(d / "x.stl"), ["--centreline", "{exits}"], "row 4 at (9, 0, 0) mm is not"),
        (
            lambda d: tube(d / "c.stl"),
            ["--centreline", "{off_centre}"],
            "radius_mm = 4, but the wall is",
        ),
        (lambda d: _cup(d / "cup.stl"), ["--centreline", "{closed_first}"], "the way in is closed"),
        (
            lambda d: _cup(d / "cup2.stl"),
            ["--centreline", "{blind}", "--collider", "rings"],
            "past the centreline's last row the lumen is closed",
        ),
        # rings were written along the centreline's 9 mm alone: the wall past it had none
        (
            lambda d: tube(d / "p.stl"),
            ["--centreline", "{part}", "--collider", "rings"],
            "the mesh goes on 20.0 mm past the centreline's last row",
        ),
        (lambda d: tube(d / "m.stl"), ["--centreline", "{metres}"], "look like metres"),
    ],
    ids=[
        "unreadable",
        "empty",
        "not-watertight",
        "inside-out",
        "nan",
        "huge-scale",
        "sealed",
        "outside-the-workspace",
        "bad-coacd-option",
        "negative-lumen-radius",
        "centreline-beyond-the-mesh",
        "centreline-header-without-units",
        "centreline-row-missing-its-radius",
        "branched-without-centreline",
        "rings-around-a-centreline-beside-the-lumen",
        "coacd-around-a-centreline-beside-the-lumen",
        "centreline-leaving-the-lumen",
        "centreline-radius-the-wall-does-not-leave",
        "entry-at-a-closed-end",
        "rings-for-a-blind-end",
        "rings-along-part-of-the-lumen",
        "centreline-in-metres",
    ],
)
def test_bad_mesh_is_one_line_exit_2_nothing_written(tmp_path: Path, make, args, expected):
    mesh = make(tmp_path)
    # Rows are named by their line in the file: comments and blank lines count.
    centrelines = {
        "negative": "x_mm,y_mm,z_mm,radius_mm\n0,0,14,-1\n0,0,0,-1\n0,0,-14,-1",
        "beyond": "x_mm,y_mm,z_mm\n# entry first\n0,0,14\n0,0,-500",
        "unnamed": "x,y,z\n0,0,14\n0,0,-14",
        "short": "x_mm,y_mm,z_mm,radius_mm\n0,0,14,4\n0,0,-14",
        "beside": "x_mm,y_mm,z_mm\n7,0,14\n7,0,-14",  # outside the 5.5 mm outer wall
        "exits": "x_mm,y_mm,z_mm\n0,0,10\n0,0,0\n9,0,0",  # out through the wall
        "off_centre": "x_mm,y_mm,z_mm,radius_mm\n3,0,14,4\n3,0,-14,4",  # 1 mm from the wall
        "closed_first": "x_mm,y_mm,z_mm\n0,0,12\n0,0,-14",  # entry under the cup's cap
        "blind": "x_mm,y_mm,z_mm\n0,0,-14\n0,0,12",
        "part": "x_mm,y_mm,z_mm\n0,0,14\n0,0,5",
        "metres": "x_mm,y_mm,z_mm\n0,0,0.014\n0,0,-0.014",
    }
    for name, text in centrelines.items():
        (tmp_path / f"{name}.csv").write_text(f"{text}\n")
    args = [a.format(**{k: str(tmp_path / f"{k}.csv") for k in centrelines}) for a in args]
    before = snapshot(tmp_path)
    result = twin(tmp_path, str(mesh), "--name", "bad", *FAST, *args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], lines
    assert "Traceback" not in result.stderr
    after = {k: v for k, v in snapshot(tmp_path).items() if not k.startswith("cache/")}
    assert after == before
