"""The PaCMag coil system as data (paper Section III-B).

The coil file carries its units in its key names (mm, A) because people edit it; `load_coils`
validates it and converts it once into the SI dataclass `CoilSystem`.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twin.datafile import load_data
from twin.errors import TwinError
from twin.paths import COILS

# Strict numbers (an integer literal stands for a float; no strings, booleans, NaN or
# infinity) in physical bounds wide enough for any coil system one might build, tight enough
# that the Biot-Savart sums and the field expansion stay far from a float's limits.
Millimetres = Annotated[float, Field(ge=0.1, le=10_000, allow_inf_nan=False)]  # up to 10 m
Amperes = Annotated[float, Field(gt=0, le=100_000, allow_inf_nan=False)]
Text = Annotated[str, Field(min_length=1, max_length=1000)]
AXES = {"x": 0, "y": 1, "z": 2}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _Frame(_Strict):
    description: Text


class _Workspace(_Strict):
    radius_mm: Millimetres
    height_mm: Millimetres


class _Amplifier(_Strict):
    model: Text
    continuous_current_A: Amperes
    peak_current_A: Amperes


class _Truth(_Strict):
    loops_axial: Annotated[int, Field(ge=1, le=8)]
    loops_radial: Annotated[int, Field(ge=1, le=8)]


class _Pair(_Strict):
    name: Text
    axis: Literal["x", "y", "z"]
    mean_radius_mm: Millimetres
    spacing_mm: Millimetres
    turns_per_coil: Annotated[int, Field(ge=1, le=1_000_000)]
    winding_width_mm: Millimetres
    winding_depth_mm: Millimetres
    channel: Annotated[int, Field(ge=1, le=3)]
    current_limit_A: Amperes


class _CoilFile(_Strict):
    name: Text
    frame: _Frame
    workspace: _Workspace
    amplifier: _Amplifier
    truth: _Truth
    pair: Annotated[list[_Pair], Field(min_length=3, max_length=3)]


@dataclass(frozen=True)
class CoilPair:
    """Two equal coaxial coils in series on one amplifier channel, centred on the origin."""

    name: str
    axis: int  # 0, 1, 2 for world x, y, z
    radius: float  # mean winding radius
    spacing: float  # between the two coils' mid-planes
    turns: int  # per coil
    width: float  # winding extent along the axis
    depth: float  # winding extent along the radius
    channel: int
    current_limit: float  # A

    @property
    def sphere_radius(self) -> float:
        """Distance from the centre to the middle of every turn's cross-section."""
        return math.hypot(self.radius, self.spacing / 2)

    @property
    def half_diagonal(self) -> float:
        return math.hypot(self.width / 2, self.depth / 2)


@dataclass(frozen=True)
class CoilSystem:
    """PaCMag in SI units; the world frame is its frame, the workspace a cylinder about z."""

    name: str
    frame: str
    pairs: tuple[CoilPair, CoilPair, CoilPair]
    workspace_radius: float
    workspace_height: float
    amplifier: str
    loops_axial: int  # Gauss-Legendre filaments across each winding cross-section
    loops_radial: int
    sha256: str  # of the coil file's bytes: ties a calibration to the file it was fitted on

    @property
    def current_limits(self) -> np.ndarray:
        return np.array([p.current_limit for p in self.pairs])

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest sphere about the centre that holds the workspace."""
        return math.hypot(self.workspace_radius, self.workspace_height / 2)

    def contains(self, points: np.ndarray) -> np.ndarray:
        return workspace_contains(points, self.workspace_radius, self.workspace_height)


def beyond_limits(currents: np.ndarray, limits: np.ndarray) -> tuple[int, int] | None:
    """(row, pair) of the first of the (n, 3) currents, A, beyond its pair's limit; None when
    all are within (to rounding: a current the inverse capped at its limit is within)."""
    over = np.abs(np.asarray(currents, dtype=float).reshape(-1, 3)) > limits * (1 + 1e-12)
    if not over.any():
        return None
    row, pair = np.argwhere(over)[0]
    return int(row), int(pair)


def workspace_contains(points: np.ndarray, radius: float, height: float) -> np.ndarray:
    """Which of the (n, 3) points lie in the cylinder r <= radius, |z| <= height / 2."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return (p[:, 0] ** 2 + p[:, 1] ** 2 <= radius**2) & (np.abs(p[:, 2]) <= height / 2)


def load_coils(path: str | Path | None = None) -> CoilSystem:
    """Load and check a coil-system file; the shipped PaCMag file by default."""
    path = Path(path) if path is not None else COILS / "pacmag.toml"
    parsed, data = load_data(path, _CoilFile, "coil")
    amplifier = parsed.amplifier
    if amplifier.continuous_current_A > amplifier.peak_current_A:
        raise TwinError(
            f"{path}: amplifier.continuous_current_A {amplifier.continuous_current_A:g} exceeds "
            f"amplifier.peak_current_A {amplifier.peak_current_A:g}"
        )
    coils = _to_si(parsed, hashlib.sha256(data).hexdigest())
    check_coils(coils, parsed.amplifier.peak_current_A, path)
    return coils


def _to_si(f: _CoilFile, sha256: str) -> CoilSystem:
    mm = 1e-3
    pairs = tuple(
        CoilPair(
            name=p.name,
            axis=AXES[p.axis],
            radius=p.mean_radius_mm * mm,
            spacing=p.spacing_mm * mm,
            turns=p.turns_per_coil,
            width=p.winding_width_mm * mm,
            depth=p.winding_depth_mm * mm,
            channel=p.channel,
            current_limit=p.current_limit_A,
        )
        for p in f.pair
    )
    return CoilSystem(
        name=f.name,
        frame=f.frame.description,
        pairs=pairs,  # type: ignore[arg-type]  # the file model holds exactly three
        workspace_radius=f.workspace.radius_mm * mm,
        workspace_height=f.workspace.height_mm * mm,
        amplifier=f.amplifier.model,
        loops_axial=f.truth.loops_axial,
        loops_radial=f.truth.loops_radial,
        sha256=sha256,
    )


def check_coils(c: CoilSystem, peak_current: float, source: str | Path) -> None:
    """Reject coil systems that cannot be built or whose field the expansion cannot represent."""
    pairs = c.pairs
    if len({p.name for p in pairs}) != len(pairs):
        raise TwinError(f"{source}: the three pairs need distinct names")
    if sorted(p.axis for p in pairs) != [0, 1, 2]:
        raise TwinError(f"{source}: the three pairs need the axes x, y and z, one each")
    if sorted(p.channel for p in pairs) != [1, 2, 3]:
        raise TwinError(f"{source}: the pairs need amplifier channels 1, 2 and 3, one each")
    for p in pairs:
        if p.current_limit > peak_current:
            raise TwinError(
                f"{source}: {p.name} current_limit_A {p.current_limit:g} exceeds the amplifier's "
                f"peak_current_A {peak_current:g}"
            )
        if p.depth >= 2 * p.radius or p.width >= p.spacing:
            raise TwinError(
                f"{source}: {p.name} windings overlap each other or the axis — make "
                "winding_depth_mm < 2·mean_radius_mm and winding_width_mm < spacing_mm"
            )
        # Outside the largest source-free sphere about the centre a multipole expansion of the
        # potential diverges, so the workspace must lie inside every pair's shell of turns.
        nearest = p.sphere_radius - p.half_diagonal
        if nearest <= c.bounding_radius:
            raise TwinError(
                f"{source}: {p.name} windings come within {nearest * 1e3:.1f} mm of the centre, "
                f"inside the workspace's bounding sphere ({c.bounding_radius * 1e3:.1f} mm) — "
                "enlarge mean_radius_mm or spacing_mm"
            )
    # Each pair's turns lie on their own spherical shell; disjoint shells cannot touch.
    shells = sorted(pairs, key=lambda p: p.sphere_radius)
    for inner, outer in itertools.pairwise(shells):
        gap = (outer.sphere_radius - outer.half_diagonal) - (
            inner.sphere_radius + inner.half_diagonal
        )
        if gap <= 0:
            raise TwinError(
                f"{source}: the windings of {inner.name} and {outer.name} may touch (their "
                f"shells overlap by {-gap * 1e3:.1f} mm) — nest them further apart"
            )
