"""Phantom folders: write one, load one.

A folder `<name>/` holds
- `phantom.toml`: name, what it was generated from (mm, degrees), what is scaled, targets and
  the entry pose (mm, in the phantom frame), placements in PaCMag's frame, the collider's
  representation and parameters, the checks' figures and a hash of the geometry;
- `visual.stl`: the watertight wall, binary STL in mm (print it as it is);
- `hulls.npz`: the collision hulls' vertices, m, one array per hull (`h0000`, ...);
- `centreline.csv`: `x_mm,y_mm,z_mm,radius_mm,branch`, lumen radius = clearance along it.
"""

from __future__ import annotations

import hashlib
import io
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from twin import atomic, tomltext
from twin.errors import TwinError
from twin.model.mjcf import Configuration
from twin.paths import ASSETS

PHANTOMS = ASSETS / "phantoms"
FORMAT = 1
# the tube mounts a phantom records a placement for (Fig. 9 a-b)
PLACED_CONFIGURATIONS: tuple[Configuration, ...] = ("vertical", "horizontal")
mm = 1e-3


@dataclass(frozen=True)
class Placement:
    """The phantom frame's pose in PaCMag's (world) frame."""

    position: np.ndarray  # (3,) m
    rotation: np.ndarray  # (3, 3), columns: phantom axes in world


@dataclass(frozen=True, eq=False)
class Phantom:
    """A phantom loaded from its folder; SI units, phantom frame (entry pose given in it)."""

    name: str
    folder: Path
    visual_mesh: Path  # binary STL in mm
    hulls: tuple[np.ndarray, ...]  # each (k, 3) m
    centreline: np.ndarray  # (n, 3) m
    radius: np.ndarray  # (n,) m, lumen clearance along the centreline
    branch: np.ndarray  # (n,) int, index into branch_names
    branch_names: tuple[str, ...]
    targets: dict[str, np.ndarray]  # name -> (3,) m
    entry_position: np.ndarray  # (3,) m
    entry_rotation: np.ndarray  # (3, 3): x into the lumen
    placements: dict[str, Placement]
    metadata: dict = field(default_factory=dict)

    def branch_centreline(self, name: str) -> np.ndarray:
        return self.centreline[self.branch == self.branch_names.index(name)]


def save_hulls(path: Path, hulls: list[np.ndarray]) -> None:
    """One array per hull, named h0000, h0001, ... (np.savez's keywords)."""
    arrays: dict[str, Any] = {f"h{k:04d}": h for k, h in enumerate(hulls)}
    np.savez(path, **arrays)


def geometry_hash(mesh: trimesh.Trimesh, hulls: list[np.ndarray]) -> str:
    """A hash of the geometry rounded to 1 µm, so regeneration can be compared cheaply."""
    digest = hashlib.sha256()
    digest.update(np.round(np.asarray(mesh.vertices) / mm, 3).astype("<f8").tobytes())
    digest.update(np.asarray(mesh.faces, dtype="<i8").tobytes())
    for h in hulls:
        digest.update(np.round(h / mm, 3).astype("<f8").tobytes())
    return digest.hexdigest()


def _mm(v) -> list:
    return np.round(np.asarray(v, dtype=float) / mm, 6).tolist()


def write_phantom(
    folder: Path,
    *,
    name: str,
    mesh: trimesh.Trimesh,
    hulls: list[np.ndarray],
    centreline: np.ndarray,
    radius: np.ndarray,
    branch: np.ndarray,
    branch_names: tuple[str, ...],
    targets: dict[str, np.ndarray],
    entry_position: np.ndarray,
    entry_rotation: np.ndarray,
    placements: dict[str, Placement],
    parameters: dict,
    scaled: str,
    collider: dict,
    checks: dict,
    overwrite: bool = False,
) -> Path:
    """Write the folder atomically: it appears whole or not at all; `overwrite` lets it
    replace a folder twin did not write (a shipped one)."""
    meta: dict[str, Any] = {
        "name": name,
        "format": FORMAT,
        "visual_mesh": "visual.stl",
        "visual_mesh_units": "mm",
        "branches": list(branch_names),
        "geometry_hash": geometry_hash(mesh, hulls),
        "scaled": scaled,
        "parameters": parameters,
        "entry": {
            "position_mm": _mm(entry_position),
            "rotation": np.round(entry_rotation, 9).tolist(),
        },
        "targets_mm": {k: _mm(v) for k, v in targets.items()},
        "placements": {
            k: {"position_mm": _mm(p.position), "rotation": np.round(p.rotation, 9).tolist()}
            for k, p in placements.items()
        },
        "collider": {**collider, "hulls": len(hulls)},
        "checks": checks,
    }
    # Rotations are lists of rows: flatten them for the small writer, rebuilt on load.
    meta["entry"]["rotation"] = np.ravel(meta["entry"]["rotation"]).tolist()
    for p in meta["placements"].values():
        p["rotation"] = np.ravel(p["rotation"]).tolist()
    with atomic.directory(Path(folder), overwrite) as tmp:
        (tmp / "phantom.toml").write_text(tomltext.document(meta))
        scaled_mesh = mesh.copy()
        scaled_mesh.apply_scale(1 / mm)
        scaled_mesh.export(tmp / "visual.stl")
        save_hulls(tmp / "hulls.npz", hulls)
        rows = np.column_stack([centreline / mm, radius / mm, branch])
        buffer = io.StringIO()
        np.savetxt(buffer, rows, fmt=["%.4f"] * 4 + ["%d"], delimiter=",")
        (tmp / "centreline.csv").write_text("x_mm,y_mm,z_mm,radius_mm,branch\n" + buffer.getvalue())
    return Path(folder)


def shipped() -> list[str]:
    return sorted(p.parent.name for p in PHANTOMS.glob("*/phantom.toml"))


def folder_of(name_or_path: str | Path) -> Path:
    """The folder of a shipped phantom by name, or the phantom folder at a path."""
    text = str(name_or_path)
    return PHANTOMS / text if (PHANTOMS / text / "phantom.toml").exists() else Path(text)


def geometry_of(name_or_path: str | Path) -> str | None:
    """The phantom's recorded geometry hash (None if it cannot be read: loading it says why)."""
    try:
        meta = tomllib.loads((folder_of(name_or_path) / "phantom.toml").read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    return meta.get("geometry_hash")


def load_phantom(name_or_path: str | Path) -> Phantom:
    """A shipped phantom by name (`artery`, `heart`) or a phantom folder by path."""
    folder = folder_of(name_or_path)
    where = f"phantom {folder}"
    if not folder.is_dir():
        known = ", ".join(shipped()) or "none"
        looked = (
            ""
            if folder.is_absolute()
            else f" ({folder.absolute()}, relative to the working folder)"
        )
        raise TwinError(
            f"{where} is neither a shipped phantom ({known}) nor a folder{looked} — check the "
            "name, or the path"
        )
    try:
        meta = tomllib.loads((folder / "phantom.toml").read_text())
    except FileNotFoundError:
        raise TwinError(f"{where} has no phantom.toml — is it a phantom folder?") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise TwinError(f"{where}: phantom.toml cannot be read: {error}") from None
    try:
        if meta.get("format") != FORMAT:
            raise ValueError(f"format {meta.get('format')!r}, expected {FORMAT}")
        visual = folder / meta["visual_mesh"]
        for path in (visual, folder / "hulls.npz", folder / "centreline.csv"):
            if not path.is_file():
                raise ValueError(f"{path.name} is missing")
        try:
            with np.load(folder / "hulls.npz") as data:
                hulls = tuple(np.asarray(data[k], dtype=float) for k in sorted(data.files))
        except (ValueError, zipfile.BadZipFile):
            raise ValueError("hulls.npz is not a NumPy .npz archive of arrays") from None
        if not hulls or any(h.ndim != 2 or h.shape[1] != 3 or len(h) < 4 for h in hulls):
            raise ValueError("hulls.npz holds no usable hulls")
        try:
            rows = np.loadtxt(folder / "centreline.csv", delimiter=",", skiprows=1, ndmin=2)
        except ValueError as error:
            raise ValueError(f"centreline.csv: {error}") from None
        if rows.shape[1] != 5 or len(rows) < 2:
            raise ValueError("centreline.csv needs x_mm,y_mm,z_mm,radius_mm,branch rows")
        names = tuple(meta["branches"])
        branch = rows[:, 4].astype(int)
        if branch.min() < 0 or branch.max() >= len(names):
            raise ValueError("centreline.csv names a branch phantom.toml does not list")
        entry = meta["entry"]
        placements = {
            k: Placement(
                _point(v["position_mm"], f"placements.{k}.position_mm") * mm,
                _rotation(v["rotation"], f"placements.{k}.rotation"),
            )
            for k, v in meta.get("placements", {}).items()
        }
        numbers = [rows, *hulls]
        if not all(np.isfinite(a).all() for a in numbers):
            raise ValueError("non-finite numbers in the centreline or hulls")
        return Phantom(
            name=meta["name"],
            folder=folder,
            visual_mesh=visual,
            hulls=hulls,
            centreline=rows[:, :3] * mm,
            radius=rows[:, 3] * mm,
            branch=branch,
            branch_names=names,
            targets={k: _point(v, f"targets_mm.{k}") * mm for k, v in meta["targets_mm"].items()},
            entry_position=_point(entry["position_mm"], "entry.position_mm") * mm,
            entry_rotation=_rotation(entry["rotation"], "entry.rotation"),
            placements=placements,
            metadata=meta,
        )
    except (KeyError, ValueError, TypeError, OSError) as error:
        what = f"missing key {error}" if isinstance(error, KeyError) else str(error)
        raise TwinError(
            f"{where} is not a usable phantom folder: {what} — restore it, or write it again "
            "with `twin phantom import`"
        ) from None


def _point(value: object, key: str) -> np.ndarray:
    """(3,) from phantom.toml's `key`, or a ValueError naming it."""
    try:
        point = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{key} must be 3 numbers, got {value!r}") from None
    if point.shape != (3,) or not np.isfinite(point).all():
        raise ValueError(f"{key} must be 3 finite numbers, got {value!r}")
    return point


def _rotation(value: object, key: str) -> np.ndarray:
    """A 3×3 rotation from phantom.toml's 9 numbers (by rows), or a ValueError naming `key`:
    MuJoCo places a body by a matrix's rotation part alone, so anything else would put the
    walls where the targets and routes, computed with the matrix itself, are not."""
    try:
        matrix = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        matrix = np.zeros(0)
    if matrix.shape != (9,) or not np.isfinite(matrix).all():
        raise ValueError(f"{key} must be 9 finite numbers (a rotation matrix by rows)")
    matrix = matrix.reshape(3, 3)
    if not np.allclose(matrix.T @ matrix, np.eye(3), atol=1e-6) or np.linalg.det(matrix) < 0:
        raise ValueError(f"{key} is not a rotation (orthonormal rows, determinant +1)")
    return matrix
