"""Reading a lab's tip and shape measurements for `twin calibrate` (CSV, mm / A / mT).

Layout: a header row, then one row per held field. Columns, in any order:
  tip_x_mm, tip_y_mm, tip_z_mm        the measured tip (arc L), in PaCMag's frame
  I1_A, I2_A, I3_A                     the coil currents — or, instead,
  Bx_mT, By_mT, Bz_mT                  the field at the measured tip (converted to currents
                                       through the inverse field map, as a field schedule is)
  seg<i>_x_mm, seg<i>_y_mm, seg<i>_z_mm  optional: segment i's end point (i = 1..N, arc i·L/N,
                                       the points the paper's Δd averages), for any subset of i
  fbg<k>_core<c>_nm                    optional: the fibre's reading in the same pose, every
                                       grating's wavelength (station k = 1..K from the base,
                                       core c = 0 the centre, then the design's outer cores);
                                       needed to fit the fibre's twist
Lines starting with '#' are comments. Every way a file can be wrong is one TwinError line
naming the row or column and the fix; the checks of "units that cannot be right" compare
positions with the workspace and the tube's reach, currents with the coils' limits, and
wavelengths with each station's band.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.datafile import check_repeats, check_spread, read_number_table
from twin.errors import TwinError
from twin.field import CoilSystem, FieldSource, beyond_limits, currents_for_field
from twin.model.chain import Chain
from twin.sensors import Fibre
from twin.sensors.fbg import BRAGG_SPACING

TIP = ("tip_x_mm", "tip_y_mm", "tip_z_mm")
CURRENTS = ("I1_A", "I2_A", "I3_A")
FIELDS = ("Bx_mT", "By_mT", "Bz_mT")
SEGMENT = re.compile(r"^seg([1-9][0-9]*)_([xyz])_mm$")
GRATING = re.compile(r"^fbg([1-9][0-9]*)_core([0-9]+)_nm$")
MAX_ROWS = 10_000
# A measured point may lie this far beyond the tube's reach from its base: the measurement's
# noise and the mount's tilt move it, a wrong unit (m, cm, inches) moves it by far more.
REACH_SLACK = 0.05  # of the arc length
REACH_MARGIN = 2e-3  # m


@dataclass(frozen=True)
class Measurements:
    """One row per held field, in SI."""

    source: Path
    sha256: str
    given: str  # "currents" or "fields": which columns the file gave
    currents: np.ndarray  # (n, 3) A (from the fields through the inverse map where given)
    tips: np.ndarray  # (n, 3) m
    segments: np.ndarray  # (k,) 0-based indices of the segments with measured end points
    shapes: np.ndarray  # (n, k, 3) m
    wavelengths: np.ndarray | None  # (n, K, C) m, the fibre's gratings, if the file has them
    lines: tuple[int, ...]  # each row's line in the file

    @property
    def rows(self) -> int:
        return len(self.tips)


def read_measurements(
    path: Path,
    chain: Chain,
    fibre: Fibre,
    base: np.ndarray,
    coils: CoilSystem,
    field_map: FieldSource,
) -> Measurements:
    """The file at `path`, checked against the tube (`chain`, its base at `base`), its fibre
    and the coils."""
    n_segments = len(chain.segment_arcs())
    read, (given, measured_segments, has_gratings) = read_number_table(
        path,
        "measurements",
        16 << 20,
        MAX_ROWS,
        "held field",
        lambda header: _columns(path, header, n_segments, fibre),
    )
    data, pick = read.data, read.columns
    tips = pick(TIP) * 1e-3
    segments = np.array(sorted(measured_segments), dtype=int)
    shapes = np.empty((len(read.values), len(segments), 3))
    for k, i in enumerate(segments):
        shapes[:, k] = pick(tuple(f"seg{i + 1}_{a}_mm" for a in "xyz")) * 1e-3
    arcs = chain.segment_arcs()
    lines = read.lines
    _check_reach(path, lines, tips, chain.length, base, coils, "tip")
    check_spread(path, tips, "measured tips")
    check_repeats(path, read.values, lines, "values")
    for k, i in enumerate(segments):
        _check_reach(path, lines, shapes[:, k], arcs[i], base, coils, f"segment {i + 1}'s end")
    if given == "currents":
        currents = pick(CURRENTS)
        _check_currents(path, lines, currents, coils)
    else:
        currents = _currents_for_fields(path, lines, pick(FIELDS) * 1e-3, tips, coils, field_map)
    if len(currents) > 1 and not np.ptp(currents, axis=0).any():
        raise TwinError(
            f"{path}: every row holds the same currents ({', '.join(f'{a:g}' for a in currents[0])}"
            " A) — a fit needs fields that differ in magnitude and direction"
        )
    wavelengths = None
    if has_gratings:
        shape = (len(tips), len(fibre.stations), 1 + len(fibre.core_angles))
        wavelengths = 1e-9 * pick(grating_columns(fibre)).reshape(shape)
        _check_bands(path, lines, wavelengths, fibre)
    return Measurements(
        Path(path),
        hashlib.sha256(data).hexdigest(),
        given,
        currents,
        tips,
        segments,
        shapes,
        wavelengths,
        lines,
    )


def grating_columns(fibre: Fibre) -> tuple[str, ...]:
    """The fibre's columns, station by station, each station's cores in order."""
    cores = 1 + len(fibre.core_angles)
    return tuple(f"fbg{k + 1}_core{c}_nm" for k in range(len(fibre.stations)) for c in range(cores))


def _columns(
    path: Path, header: list[str], n_segments: int, fibre: Fibre
) -> tuple[str, set[int], bool]:
    """Which columns the header names; anything unknown, repeated or incomplete is refused."""
    seen: set[str] = set()
    segments: dict[int, set[str]] = {}
    gratings = grating_columns(fibre)
    for name in header:
        if name in seen:
            raise TwinError(f"{path}: column {name} appears twice — keep one")
        seen.add(name)
        match = SEGMENT.match(name)
        if GRATING.match(name) and name not in gratings:
            raise TwinError(
                f"{path}: column {name} names no grating of the fibre, which has "
                f"{len(fibre.stations)} stations of {1 + len(fibre.core_angles)} cores — use "
                f"{gratings[0]} to {gratings[-1]}"
            )
        if match:
            index = int(match.group(1))
            if index > n_segments:
                raise TwinError(
                    f"{path}: column {name} names segment {index}, but the tube has "
                    f"{n_segments} — number the segments 1 to {n_segments} from the base"
                )
            segments.setdefault(index - 1, set()).add(match.group(2))
        elif name not in (*TIP, *CURRENTS, *FIELDS, *gratings):
            raise TwinError(
                f"{path}: unknown column '{name}' — use {', '.join(TIP)}, then "
                f"{', '.join(CURRENTS)} or {', '.join(FIELDS)}, and optionally seg<i>_x_mm, "
                "seg<i>_y_mm, seg<i>_z_mm and fbg<k>_core<c>_nm"
            )
    missing = [name for name in TIP if name not in seen]
    if missing:
        raise TwinError(f"{path}: missing column {missing[0]} — the measured tip is needed")
    has_currents, has_fields = (any(n in seen for n in group) for group in (CURRENTS, FIELDS))
    if has_currents == has_fields:
        which = "both" if has_currents else "neither"
        raise TwinError(
            f"{path} gives {which} of the currents ({', '.join(CURRENTS)}) and the fields "
            f"({', '.join(FIELDS)}) — give exactly one set"
        )
    group = CURRENTS if has_currents else FIELDS
    missing = [name for name in group if name not in seen]
    if missing:
        raise TwinError(f"{path}: missing column {missing[0]} — give all three of {group}")
    for index, axes in segments.items():
        if axes != {"x", "y", "z"}:
            absent = sorted({"x", "y", "z"} - axes)[0]
            raise TwinError(
                f"{path}: missing column seg{index + 1}_{absent}_mm — a shape point needs x, y, z"
            )
    has_gratings = any(name in seen for name in gratings)
    unread = [name for name in gratings if name not in seen]
    if has_gratings and unread:
        raise TwinError(
            f"{path}: missing column {unread[0]} — the fibre's reading needs every grating "
            f"({gratings[0]} to {gratings[-1]})"
        )
    return ("currents" if has_currents else "fields"), set(segments), has_gratings


def _check_reach(
    path: Path,
    lines: tuple[int, ...],
    points: np.ndarray,
    arc: float,
    base: np.ndarray,
    coils: CoilSystem,
    what: str,
) -> None:
    # The tip works inside the workspace; the tube's base half may lie outside it.
    outside = ~coils.contains(points) if what == "tip" else np.zeros(len(points), bool)
    if outside.any():
        row = int(np.argmax(outside))
        raise TwinError(
            f"{path} row {lines[row]}: the {what} at {_mm(points[row])} mm is outside the "
            f"{coils.name} workspace — positions must be in mm in {coils.name}'s frame"
        )
    distance = np.linalg.norm(points - base, axis=1)
    reach = arc * (1 + REACH_SLACK) + REACH_MARGIN
    if (distance > reach).any():
        row = int(np.argmax(distance > reach))
        raise TwinError(
            f"{path} row {lines[row]}: the {what} at {_mm(points[row])} mm is "
            f"{1e3 * distance[row]:.1f} mm from the tube's base at {_mm(base)} mm, beyond its "
            f"{1e3 * arc:.1f} mm of tube — check the units (mm) and the frame (PaCMag's)"
        )


def _check_bands(path: Path, lines: tuple[int, ...], wavelengths: np.ndarray, fibre: Fibre) -> None:
    """Each station's gratings reflect in its own band (WDM): a wavelength outside it is in
    another unit or belongs to another station."""
    centres = np.asarray(fibre.bragg_wavelengths)[None, :, None]
    outside = np.abs(wavelengths - centres) > BRAGG_SPACING / 2
    if outside.any():
        row, station, core = (int(i) for i in np.argwhere(outside)[0])
        low, high = (1e9 * (centres[0, station, 0] + s * BRAGG_SPACING / 2) for s in (-1, 1))
        raise TwinError(
            f"{path} row {lines[row]}: fbg{station + 1}_core{core}_nm = "
            f"{1e9 * wavelengths[row, station, core]:g} is outside station {station + 1}'s band "
            f"({low:g}–{high:g} nm) — wavelengths must be in nm, stations numbered from the base"
        )


def _check_currents(
    path: Path, lines: tuple[int, ...], currents: np.ndarray, coils: CoilSystem
) -> None:
    limits = coils.current_limits
    beyond = beyond_limits(currents, limits)
    if beyond is not None:
        row, pair = beyond
        raise TwinError(
            f"{path} row {lines[row]}: {currents[row, pair]:g} A on pair {pair + 1} exceeds its "
            f"{limits[pair]:g} A limit — currents must be in A"
        )


def _currents_for_fields(
    path: Path,
    lines: tuple[int, ...],
    fields: np.ndarray,
    tips: np.ndarray,
    coils: CoilSystem,
    field_map: FieldSource,
) -> np.ndarray:
    """The currents that make each row's field at its measured tip (the inverse field map)."""
    currents = np.empty_like(fields)
    for row, (B, tip) in enumerate(zip(fields, tips, strict=True)):
        result = currents_for_field(field_map, B, tip, coils.current_limits)
        if result.saturated:
            raise TwinError(
                f"{path} row {lines[row]}: |B| = {1e3 * np.linalg.norm(B):.1f} mT at the tip "
                f"needs {1 / result.scale:.2g}× the coils' current limits — fields must be in mT"
            )
        currents[row] = result.currents
    return currents


def _mm(point: np.ndarray) -> str:
    # .1f up to metres; a value past them (1e300 mm) is a typo, written short
    return (
        "(" + ", ".join(f"{1e3 * v:.1f}" if abs(v) < 1e3 else f"{1e3 * v:.3g}" for v in point) + ")"
    )
