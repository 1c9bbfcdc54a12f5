"""A notched-tube design as data.

Design files carry their units in their key names (mm, µm, deg, GPa, MPa, g) because people
edit them; `load_design` converts them once into the SI dataclass `Design` that the rest of
the package uses.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

from twin.datafile import load_data
from twin.errors import TwinError
from twin.paths import DESIGNS

# Physical bounds wide enough for any tube anyone would make, tight enough that no product
# of them in Eqs. 1-6 overflows or underflows a float. Strict: numbers only (an integer
# literal stands for a float), never a string or a boolean, never NaN or infinity.
Millimetres = Annotated[float, Field(ge=0.01, le=1000, allow_inf_nan=False)]  # 10 µm to 1 m
Micrometres = Annotated[float, Field(ge=0.1, le=100_000, allow_inf_nan=False)]
Angle = Annotated[float, Field(gt=0, lt=180, allow_inf_nan=False)]
Modulus = Annotated[float, Field(ge=0.001, le=2000, allow_inf_nan=False)]  # GPa, gels to diamond
Strength = Annotated[float, Field(ge=0.1, le=100_000, allow_inf_nan=False)]  # MPa
Density = Annotated[float, Field(ge=1, le=100_000, allow_inf_nan=False)]  # kg/m³
Moment = Annotated[float, Field(gt=0, le=100, allow_inf_nan=False)]  # A·m² per magnet
Grams = Annotated[float, Field(gt=0, le=10_000, allow_inf_nan=False)]
CoreAngle = Annotated[float, Field(ge=-360, le=360, allow_inf_nan=False)]
Name = Annotated[str, Field(min_length=1, max_length=200)]
MIN_STATION_GAP = 0.1e-3  # m between FBG stations
MU_0 = 4e-7 * math.pi  # T·m/A
# The strongest permanent magnets made (NdFeB N55) have a remanence of ~1.5 T: a magnet's
# moment is at most B_r/μ0 times its volume.
MAX_REMANENCE = 1.55  # T
# Permanent magnets weigh from ~4 900 kg/m³ (ferrite) to ~8 400 (SmCo; NdFeB ~7 500).
MAGNET_DENSITY = (3000.0, 12000.0)  # kg/m³
MIN_CORE_SEPARATION_DEG = 1.0  # between outer-core directions


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _Tube(_Strict):
    outer_radius_mm: Millimetres
    inner_radius_mm: Millimetres
    length_mm: Millimetres
    segments: Annotated[int, Field(ge=1, le=1000)]


class _Flexure(_Strict):
    length_mm: Millimetres
    width_um: Micrometres
    cut_width_um: Micrometres
    cut_angle_deg: Angle


class _Material(_Strict):
    name: Name
    youngs_modulus_GPa: Modulus
    poisson_ratio: Annotated[float, Field(gt=0, lt=0.5, allow_inf_nan=False)]
    yield_strength_MPa: Strength
    density_kg_m3: Density


class _Magnets(_Strict):
    count: Annotated[int, Field(ge=1, le=100)]
    dipole_moment_Am2: Moment
    mass_g: Grams
    outer_diameter_mm: Millimetres
    inner_diameter_mm: Millimetres
    thickness_mm: Millimetres


class _Camera(_Strict):
    diameter_mm: Millimetres
    fov_deg: Angle


class _Fibre(_Strict):
    core_radius_um: Micrometres
    outer_core_angles_deg: Annotated[
        list[CoreAngle],
        Field(min_length=2, max_length=32),
    ]
    station_arc_mm: Annotated[list[Millimetres], Field(min_length=2, max_length=1000)]


class _DesignFile(_Strict):
    name: Name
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

    def with_stiffness_scale(self, scale: float) -> Design:
        """The tube `scale` times as stiff: through E, since every Eq. 6 stiffness (G too)
        is linear in it. The plant's mismatch and the calibrated model both scale it so."""
        return replace(self, E=self.E * scale)


def load_design(name_or_file: str | Path) -> Design:
    """Load a shipped design by name (`long`, `short`, `combined`) or a design file by path."""
    path = Path(name_or_file)
    if not path.suffix and not path.is_file():  # a folder named `long` is not a design file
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
            d.w >= d.t,
            f"flexure.width_um {1e6 * d.w:g} must be thinner than the wall (outer_radius_mm − "
            f"inner_radius_mm = {1e6 * d.t:g} µm): a flexure bends across its thin side, so "
            "it would bend the other way",
        ),
        (
            d.magnets.inner_radius >= d.magnets.outer_radius,
            "magnets.inner_diameter_mm must be smaller than magnets.outer_diameter_mm",
        ),
        *_magnet_problems(d.magnets),
        (
            d.camera_diameter >= 2 * d.magnets.inner_radius,
            "camera.diameter_mm must fit through the magnets' bore (magnets.inner_diameter_mm)",
        ),
        (
            d.fibre_core_radius >= d.r,
            "fibre.core_radius_um must be smaller than the tube's inner radius",
        ),
        (
            any(b - a < MIN_STATION_GAP for a, b in itertools.pairwise(d.fibre_stations)),
            "fibre.station_arc_mm must be strictly increasing, at least "
            f"{1e3 * MIN_STATION_GAP:g} mm apart (coincident stations measure nothing new)",
        ),
        (
            # The FBG's gauge is one segment long (twin.sensors.fbg), centred on its station.
            d.fibre_stations[0] < pitch or d.fibre_stations[-1] > d.L - pitch,
            f"fibre.station_arc_mm must lie at least {1e3 * pitch:.3f} mm (half a segment) "
            f"inside tube.length_mm {1e3 * d.L:g}",
        ),
        (
            _coincident_cores(d.fibre_core_angles),
            "fibre.outer_core_angles_deg must be distinct, at least "
            f"{MIN_CORE_SEPARATION_DEG:g}° apart around the fibre",
        ),
        (
            _collinear_cores(d.fibre_core_angles),
            "fibre.outer_core_angles_deg must not all lie on one diameter: the cores then "
            "cannot tell bending across it — add a core off that line",
        ),
    ]
    for failed, message in problems:
        if failed:
            raise TwinError(f"{source}: {message}")


def _magnet_problems(m: Magnets) -> list[tuple[bool, str]]:
    """A magnet's moment and mass against what its volume can hold (checked only once the
    ring itself is possible)."""
    if m.inner_radius >= m.outer_radius:
        return []
    volume = math.pi * (m.outer_radius**2 - m.inner_radius**2) * m.thickness
    strongest = MAX_REMANENCE / MU_0 * volume
    density = m.mass / volume
    low, high = MAGNET_DENSITY
    return [
        (
            m.dipole_moment > strongest,
            f"magnets.dipole_moment_Am2 {m.dipole_moment:g} is more than a "
            f"{1e9 * volume:.3g} mm³ magnet holds: the strongest NdFeB (B_r ≈ 1.5 T) gives "
            f"at most {strongest:.3g} A·m² — check the moment, or the magnet's size",
        ),
        (
            not low <= density <= high,
            f"magnets.mass_g {1e3 * m.mass:g} in a {1e9 * volume:.3g} mm³ magnet is "
            f"{density:.3g} kg/m³; magnets weigh {low:g}-{high:g} (NdFeB ~7 500) — check the "
            "mass, or the magnet's size",
        ),
    ]


def _separations(angles: tuple[float, ...]) -> list[float]:
    """Angular distance (rad, 0 to π) of every pair of core directions."""
    return [abs(math.remainder(a - b, 2 * math.pi)) for a, b in itertools.combinations(angles, 2)]


def _coincident_cores(angles: tuple[float, ...]) -> bool:
    return min(_separations(angles)) < math.radians(MIN_CORE_SEPARATION_DEG)


def _collinear_cores(angles: tuple[float, ...]) -> bool:
    """All core directions on one line through the centre: the strain fit is singular."""
    tolerance = math.sin(math.radians(MIN_CORE_SEPARATION_DEG))
    return all(abs(math.sin(sep)) < tolerance for sep in _separations(angles))
