"""A notched-tube design as data.

Design files carry their units in their key names (mm, µm, deg, GPa, MPa, g) because people
edit them; `load_design` converts them once into the SI dataclass `Design` that the rest of
the package uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

from twin.datafile import load_data
from twin.errors import TwinError
from twin.paths import DESIGNS

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _Tube(_Strict):
    outer_radius_mm: Positive
    inner_radius_mm: Positive
    length_mm: Positive
    segments: Annotated[int, Field(ge=1)]


class _Flexure(_Strict):
    length_mm: Positive
    width_um: Positive
    cut_width_um: Positive
    cut_angle_deg: Annotated[float, Field(gt=0, lt=180)]


class _Material(_Strict):
    name: str
    youngs_modulus_GPa: Positive
    poisson_ratio: Annotated[float, Field(gt=0, lt=0.5)]
    yield_strength_MPa: Positive
    density_kg_m3: Positive


class _Magnets(_Strict):
    count: Annotated[int, Field(ge=1)]
    dipole_moment_Am2: Positive
    mass_g: Positive
    outer_diameter_mm: Positive
    inner_diameter_mm: Positive
    thickness_mm: Positive


class _Camera(_Strict):
    diameter_mm: Positive
    fov_deg: Annotated[float, Field(gt=0, lt=180)]


class _Fibre(_Strict):
    core_radius_um: Positive
    outer_core_angles_deg: Annotated[list[float], Field(min_length=2)]
    station_arc_mm: Annotated[list[Positive], Field(min_length=2)]


class _DesignFile(_Strict):
    name: str
    tube: _Tube
    flexure: _Flexure
    material: _Material
    magnets: _Magnets
    camera: _Camera
    fibre: _Fibre


@dataclass(frozen=True)
class Magnets:
    count: int
    dipole_moment: float  # A·m² per magnet, along the tube axis
    mass: float  # kg per magnet
    outer_radius: float
    inner_radius: float
    thickness: float


@dataclass(frozen=True)
class Design:
    """A notched tube in SI units. Symbols follow the paper (Section II-A, Table I)."""

    name: str
    R: float  # outer radius
    r: float  # inner radius
    L: float  # tube length
    N: int  # flexure pairs per series (segments)
    l: float  # flexure length  # noqa: E741 - the paper's symbol
    w: float  # flexure width (thin direction)
    w_c: float  # cut width
    psi: float  # cut angle, rad
    material: str
    E: float
    nu: float
    sigma_y: float
    density: float
    magnets: Magnets
    camera_diameter: float
    camera_fov: float  # rad, vertical
    fibre_core_radius: float
    fibre_core_angles: tuple[float, ...]  # rad, outer cores
    fibre_stations: tuple[float, ...]  # arc length from the base

    @property
    def t(self) -> float:
        """Flexure thickness t = R - r (paper II-A)."""
        return self.R - self.r

    @property
    def G(self) -> float:
        return self.E / (2 * (1 + self.nu))


def load_design(name_or_file: str | Path) -> Design:
    """Load a shipped design by name (`long`, `short`, `combined`) or a design file by path."""
    path = Path(name_or_file)
    if not path.suffix and not path.exists():
        path = DESIGNS / f"{name_or_file}.toml"
        if not path.exists():
            shipped = ", ".join(sorted(p.stem for p in DESIGNS.glob("*.toml")))
            raise TwinError(f"unknown design '{name_or_file}' — use one of {shipped} or a file")
    parsed, _ = load_data(path, _DesignFile, "design")
    design = _to_si(parsed)
    check_buildable(design, path)
    return design


def _to_si(f: _DesignFile) -> Design:
    mm, um, deg = 1e-3, 1e-6, math.pi / 180
    m = f.magnets
    return Design(
        name=f.name,
        R=f.tube.outer_radius_mm * mm,
        r=f.tube.inner_radius_mm * mm,
        L=f.tube.length_mm * mm,
        N=f.tube.segments,
        l=f.flexure.length_mm * mm,
        w=f.flexure.width_um * um,
        w_c=f.flexure.cut_width_um * um,
        psi=f.flexure.cut_angle_deg * deg,
        material=f.material.name,
        E=f.material.youngs_modulus_GPa * 1e9,
        nu=f.material.poisson_ratio,
        sigma_y=f.material.yield_strength_MPa * 1e6,
        density=f.material.density_kg_m3,
        magnets=Magnets(
            count=m.count,
            dipole_moment=m.dipole_moment_Am2,
            mass=m.mass_g * 1e-3,
            outer_radius=m.outer_diameter_mm * mm / 2,
            inner_radius=m.inner_diameter_mm * mm / 2,
            thickness=m.thickness_mm * mm,
        ),
        camera_diameter=f.camera.diameter_mm * mm,
        camera_fov=f.camera.fov_deg * deg,
        fibre_core_radius=f.fibre.core_radius_um * um,
        fibre_core_angles=tuple(a * deg for a in f.fibre.outer_core_angles_deg),
        fibre_stations=tuple(s * mm for s in f.fibre.station_arc_mm),
    )


def check_buildable(d: Design, source: str | Path) -> None:
    """Reject designs that cannot be made, naming the offending field and the fix."""
    pitch = d.L / (2 * d.N)  # axial room for one flexure pair and its cut
    problems = [
        (d.r >= d.R, "tube.inner_radius_mm must be smaller than tube.outer_radius_mm"),
        (d.w_c >= d.l, "flexure.cut_width_um must be smaller than flexure.length_mm"),
        (
            d.l + d.w_c > pitch,
            f"2·segments flexure pairs of length+cut {1e3 * (d.l + d.w_c):.3f} mm do not fit in "
            f"tube.length_mm {1e3 * d.L:g} — lengthen the tube or use fewer segments",
        ),
        (d.w >= 2 * d.r, "flexure.width_um must be smaller than the bore (2·inner_radius)"),
        (
            d.magnets.inner_radius >= d.magnets.outer_radius,
            "magnets.inner_diameter_mm must be smaller than magnets.outer_diameter_mm",
        ),
        (
            d.camera_diameter >= 2 * d.magnets.inner_radius,
            "camera.diameter_mm must fit through the magnets' bore (magnets.inner_diameter_mm)",
        ),
        (
            d.fibre_core_radius >= d.r,
            "fibre.core_radius_um must be smaller than the tube's inner radius",
        ),
        (
            any(s >= d.L for s in d.fibre_stations)
            or list(d.fibre_stations) != sorted(d.fibre_stations),
            "fibre.station_arc_mm must be increasing and inside the tube length",
        ),
    ]
    for failed, message in problems:
        if failed:
            raise TwinError(f"{source}: {message}")
