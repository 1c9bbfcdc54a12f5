"""The built-in phantoms: geometry checked on the committed folders, staleness by regeneration."""

from __future__ import annotations

import math
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import trimesh

from twin import atomic
from twin.errors import TwinError
from twin.field.coils import workspace_contains
from twin.phantoms import builtin, checks, library
from twin.phantoms.library import geometry_hash, load_phantom
from twin.phantoms.part import placed

mm = 1e-3
NAMES = ("artery", "heart")


@pytest.fixture(scope="module", params=NAMES)
def generated(request) -> builtin.Generated:
    return builtin.BUILTINS[request.param](builtin.combined_reach())


@pytest.mark.parametrize("name", NAMES)
def test_shipped_folder_loads(name: str) -> None:
    p = load_phantom(name)
    assert p.name == name and p.centreline.shape[1] == 3
    assert len(p.radius) == len(p.centreline) and len(p.hulls) > 50
    assert np.allclose(p.entry_rotation @ p.entry_rotation.T, np.eye(3))
    assert set(p.placements) == {"vertical", "horizontal"}


def test_folders_are_current(generated: builtin.Generated) -> None:
    """Regenerating gives the committed geometry and parameters (tools/generate_phantoms.py)."""
    p = load_phantom(generated.name)
    assert p.metadata["geometry_hash"] == geometry_hash(generated.mesh, generated.hulls)
    stored = {k: v for k, v in p.metadata["parameters"].items() if k != "stage_retraction_mm"}
    assert stored == generated.parameters
    assert np.allclose(p.centreline, generated.centreline, atol=1e-7)


def test_watertight_with_walls_over_1mm(generated: builtin.Generated) -> None:
    visual = trimesh.load(load_phantom(generated.name).visual_mesh)  # STL: merge vertices
    assert checks.watertight_problem(generated.mesh) is None
    assert visual.is_watertight and len(visual.faces) == len(generated.mesh.faces)
    outer = 0.9 * builtin._min_wall(generated)  # the open ends' faces lie above this
    wall = checks.wall_thickness(generated.mesh, generated.depth, outer_depth=outer)
    assert wall.min() >= checks.MIN_WALL


def test_centreline_inside_the_lumen_and_outside_every_hull(generated) -> None:
    p = load_phantom(generated.name)
    distance = checks.surface_distance(generated.mesh, p.centreline)
    assert np.all(distance >= p.radius - 0.1 * mm)
    assert not generated.mesh.contains(p.centreline).any()  # in the lumen, not the wall
    report = checks.lumen_check(list(p.hulls), p.centreline, p.radius)
    assert report.open and report.sealed_samples == 0
    assert report.clearance_kept, report  # no hull within radius - 0.2 mm
    assert report.worst_intrusion < 0.2 * mm


def test_hulls_cover_the_wall(generated: builtin.Generated) -> None:
    """Lumen-wall points 0.5 mm into the wall (the penetration budget) lie in some hull."""
    assert checks.wall_coverage(generated.mesh, generated.depth, generated.hulls) > 0.99


def test_targets_reachable_by_the_combined_tube(generated: builtin.Generated) -> None:
    reach = builtin.combined_reach()
    assert reach.min_bend_radius == pytest.approx(0.1407, rel=1e-3)  # 100 mm / 40.7°
    for name, target in generated.targets.items():
        clearance, _ = builtin.reach_clearance(generated.depth, target, reach)
        assert clearance >= 0, (name, clearance)


def test_artery_daughters_at_an_anatomical_angle() -> None:
    p = load_phantom("artery")
    fork = p.branch_centreline("parent")[-1]
    ends = [p.branch_centreline(b)[-1] - fork for b in ("internal", "external")]
    starts = [p.branch_centreline(b)[8] - fork for b in ("internal", "external")]
    for a, b in (ends, starts):
        angle = math.degrees(math.acos(a @ b / np.linalg.norm(a) / np.linalg.norm(b)))
        assert 30 <= angle <= 50
    parent = p.radius[p.branch == 0]
    assert parent[-1] < parent[0]  # tapers
    internal, external = (p.radius[p.branch == k] for k in (1, 2))
    assert internal[-1] < internal[0] and external[-1] < external[0]
    assert np.ptp(p.branch_centreline("parent")[:, 1]) > 0.2 * mm  # undulates


def test_heart_targets_inside_the_ventricle() -> None:
    g = builtin.heart()
    p = load_phantom("heart")
    x_base = g.primitives[2].base
    assert set(p.targets) == {"A", "B", "C"}
    for target in p.targets.values():
        assert target[0] > x_base + 5 * mm  # past the valve
        assert g.primitives[2].a > target[0] - x_base
        assert checks.surface_distance(g.mesh, target[None])[0] > 2.5 * mm
        assert not g.mesh.contains(target[None])[0]
    valve = p.radius[np.argmin(np.abs(p.centreline[:, 0] - (x_base - 0.75 * mm)))]
    assert valve == pytest.approx(4.51 * mm, abs=0.05 * mm)  # the valve opening
    # off the axis in both of the tube's bending planes, so that a rehearsal steers in 3D
    off_axis = np.array([p.targets["B"][1:], p.targets["C"][1:]])
    assert abs(np.linalg.det(off_axis)) > (5 * mm) ** 2


def test_the_phantom_tool_replaces_a_shipped_folder_a_fresh_clone_has_no_record_of(
    tmp_path: Path,
) -> None:
    """The ledger of what twin wrote is not committed: tools/generate_phantoms.py must
    still regenerate the shipped folders, and leave the same files."""
    folder = tmp_path / "heart"
    shutil.copytree(library.PHANTOMS / "heart", folder)
    (folder / "stale.txt").write_text("from an older generator")
    builtin.write_builtin("heart", folder)

    def files(where: Path) -> list[str]:
        return sorted(f.name for f in where.iterdir() if f.name != atomic.LEDGER)

    assert files(folder) == files(library.PHANTOMS / "heart")
    shipped = (library.PHANTOMS / "heart" / "phantom.toml").read_text()
    assert (folder / "phantom.toml").read_text() == shipped


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("configuration", ["vertical", "horizontal"])
def test_fits_the_workspace(name: str, configuration: str) -> None:
    p = load_phantom(name)
    part = placed(p, configuration)
    vertices = trimesh.load(p.visual_mesh, process=False).vertices * mm
    assert workspace_contains(part.world(vertices), 65 * mm, 65 * mm).all()
    # the entry faces along the tube (the mount's x) and the tube's axis passes through it
    entry = part.world(p.entry_position[None])[0]
    axis = part.rotation @ p.entry_rotation[:, 0]
    down = np.array([0, 0, -1.0]) if configuration == "vertical" else np.array([1.0, 0, 0])
    assert np.allclose(axis, down) and np.allclose(np.cross(entry, down), 0, atol=1e-9)


def test_bad_folders_are_one_line(tmp_path) -> None:
    with pytest.raises(TwinError, match="neither a shipped phantom"):
        load_phantom(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(TwinError, match=r"no phantom\.toml"):
        load_phantom(tmp_path / "empty")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "phantom.toml").write_text("format = 1\nname = 'x'\n")
    with pytest.raises(TwinError, match="not a usable phantom folder") as error:
        load_phantom(broken)
    assert "\n" not in str(error.value)


def _broken_copy(tmp_path: Path, edit: Callable[[Path], None]) -> Path:
    folder = tmp_path / "artery"
    shutil.copytree(library.PHANTOMS / "artery", folder)
    edit(folder)
    return folder


def _replace_in_toml(old: str, new: str) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        text = (folder / "phantom.toml").read_text()
        assert re.search(old, text), old
        (folder / "phantom.toml").write_text(re.sub(old, new, text, count=1))

    return edit


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        # a scaled matrix: MuJoCo placed the walls by its rotation part, the targets and the
        # routes went 30 mm elsewhere by the matrix itself, and nothing said so
        (
            _replace_in_toml(
                r"(\[placements\.horizontal\]\nposition_mm = .*\n)rotation = .*",
                r"\1rotation = [0.5, 0, 0, 0, 0.5, 0, 0, 0, 0.5]",
            ),
            "placements.horizontal.rotation is not a rotation",
        ),
        (
            _replace_in_toml(
                r"(\[entry\]\nposition_mm = .*\n)rotation = .*",
                r"\1rotation = [-1, 0, 0, 0, 1, 0, 0, 0, 1]",
            ),
            "entry.rotation is not a rotation",  # a reflection
        ),
        (
            _replace_in_toml(r"internal_end = \[[^\]]*\]", 'internal_end = ["far", 0, 0]'),
            "targets_mm.internal_end must be 3 numbers",
        ),
        (lambda folder: (folder / "hulls.npz").unlink(), "hulls.npz is missing"),
        (
            lambda folder: (folder / "hulls.npz").write_text("not a zip"),
            "hulls.npz is not a NumPy .npz archive",
        ),
        (
            lambda folder: (folder / "centreline.csv").write_text("x\n1,2,far,4,0\n1,2,3,4,0\n"),
            "centreline.csv: could not convert",
        ),
    ],
    ids=["scaled-placement", "reflected-entry", "target-text", "no-hulls", "hulls-text", "csv"],
)
def test_a_broken_phantom_folder_names_what_is_broken(
    tmp_path: Path, edit: Callable[[Path], None], message: str
) -> None:
    with pytest.raises(TwinError) as error:
        load_phantom(_broken_copy(tmp_path, edit))
    text = str(error.value)
    assert message in text and "twin phantom import" in text and "\n" not in text, text
