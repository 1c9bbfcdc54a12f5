"""Design equations of the notched tube (paper Eqs. 1-6).

Geometric assumption for the motion limit (paper Fig. 1d): the flexure pair rotates about an
axis through the centre of the flexure, O, which lies on the tube axis half a flexure length
from the cut. The outer-wall point A at the cut edge, at distance |OA| = sqrt(R² + (l/2)²)
from O, travels the cut width w_c before it touches the opposite wall at B, so
θ_i^max = 2·asin(w_c / (2|OA|)). The cut angle ψ does not enter under this assumption.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields

from twin.design.tube import Design
from twin.errors import TwinError

FOS_WARNING = 1.5


@dataclass(frozen=True)
class Mechanics:
    I_primary: float  # m⁴, w³t/12, one flexure
    I_auxiliary: float  # m⁴, wt³/12, one flexure
    K_primary: float  # N·m/rad, one flexure pair (two plates in parallel)
    K_auxiliary: float
    K_torsion: float
    theta_i_max: float  # rad, per flexure pair
    theta_max_series: float  # rad, Eq. 1: one series of N pairs
    max_deflection: float  # rad, both series bending together (45° to both planes)
    M_i_max: float  # N·m, Eq. 2, one flexure
    sigma_max: float  # Pa, Eq. 3
    factor_of_safety: float  # Eq. 4
    buckling_load: float  # N, Eq. 5 with both plates of a pair (2I)
    tube_mass: float  # kg, less the cuts
    magnets_mass: float  # kg


def mechanics(d: Design) -> Mechanics:
    """Eqs. 1-6 for a design; a TwinError if its numbers are out of a float's reach.

    Designs loaded from files are bounded so that this never happens; designs built in code
    (scaled, replaced) are checked here, so that no NaN or infinity reaches a report or a model.
    """
    try:
        m = _mechanics(d)
    except (OverflowError, ValueError, ZeroDivisionError) as error:
        raise TwinError(f"design {d.name}: Eqs. 1-6 cannot be evaluated ({error})") from None
    for field, value in zip(fields(m), astuple(m), strict=True):
        if not (math.isfinite(value) and value > 0):
            raise TwinError(
                f"design {d.name}: {field.name} comes out as {value!r} — a value of the design "
                "is out of range"
            )
    return m


def _mechanics(d: Design) -> Mechanics:
    I_p = d.w**3 * d.t / 12  # Eq. 6 text: I_2^y = I_3^z = w³t/12
    I_a = d.w * d.t**3 / 12  # I_2^z = I_3^y = wt³/12
    J = I_p + I_a  # J_i^x = I_i^y + I_i^z
    theta = 2 * math.asin(d.w_c / (2 * math.hypot(d.R, d.l / 2)))
    sigma = d.E * theta * d.w / (2 * d.l)  # Eq. 3
    return Mechanics(
        I_primary=I_p,
        I_auxiliary=I_a,
        K_primary=2 * d.E * I_p / d.l,  # Eq. 6
        K_auxiliary=2 * d.E * I_a / d.l,
        K_torsion=2 * d.G * J / d.l,
        theta_i_max=theta,
        theta_max_series=d.N * theta,  # Eq. 1
        max_deflection=math.sqrt(2) * d.N * theta,
        M_i_max=d.E * I_p / d.l * theta,  # Eq. 2
        sigma_max=sigma,
        factor_of_safety=d.sigma_y / sigma,  # Eq. 4
        buckling_load=math.pi**2 * d.E * (2 * I_p) / d.l**2,  # Eq. 5
        tube_mass=d.density * tube_volume(d),
        magnets_mass=d.magnets.count * d.magnets.mass,
    )


def annulus_area(d: Design) -> float:
    return math.pi * (d.R**2 - d.r**2)


def tube_volume(d: Design) -> float:
    """Tube volume less the cuts: each of the 2N pairs removes a slot of width w_c across
    the wall, except where its two flexure plates (w × t) bridge it."""
    cut = (annulus_area(d) - 2 * d.w * d.t) * d.w_c
    return annulus_area(d) * d.L - 2 * d.N * cut
