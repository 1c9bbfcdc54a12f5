"""The design report: numbers for `twin design`, in the units people read (mm, deg, MPa, g)."""

from __future__ import annotations

import math
from typing import Any

from twin.design.mechanics import FOS_WARNING, mechanics
from twin.design.tube import Design, load_design

NOT_COMPUTED = "not computed: the paper takes it from earlier work [21] without a formula"
# What the paper gives for its designs: Table I and Section II-B (one flexure geometry for
# both tubes; 2·M_i^max = 5.8e-5 N·m over a flexure pair), the reach from its conclusion.
_FLEXURE_FIGURES = {
    "sigma_max_MPa": 48.3,
    "factor_of_safety": 7.13,
    "buckling_load_N": 15.52,
    "M_i_max_Nm": 2.9e-5,
}
PAPER = {
    name: {**_FLEXURE_FIGURES, "max_deflection_deg": reach}
    for name, reach in (("long", 40.0), ("short", 17.0), ("combined", 57.0))
}


def design_report(d: Design) -> dict[str, Any]:
    m = mechanics(d)
    warnings = []
    if m.factor_of_safety < FOS_WARNING:
        warnings.append(
            f"factor of safety {m.factor_of_safety:.2f} is below {FOS_WARNING}: the flexures "
            "may yield at their motion limit — lengthen the flexures or narrow the cut"
        )
    return {
        "design": d.name,
        "length_mm": d.L * 1e3,
        "segments": d.N,
        "stiffness_of": "one flexure pair (two plates in parallel)",
        "stiffness_Nm_per_rad": {
            "primary": m.K_primary,
            "auxiliary": m.K_auxiliary,
            "torsion": m.K_torsion,
        },
        "second_moment_m4": {"primary": m.I_primary, "auxiliary": m.I_auxiliary},
        "theta_i_max_deg": math.degrees(m.theta_i_max),
        "theta_max_one_series_deg": math.degrees(m.theta_max_series),
        "max_deflection_deg": math.degrees(m.max_deflection),
        "M_i_max_Nm": m.M_i_max,
        "sigma_max_MPa": m.sigma_max * 1e-6,
        "factor_of_safety": m.factor_of_safety,
        "buckling_load_N": m.buckling_load,
        "mass_g": (m.tube_mass + m.magnets_mass) * 1e3,
        "tube_mass_g": m.tube_mass * 1e3,
        "magnets_mass_g": m.magnets_mass * 1e3,
        "magnet_count": d.magnets.count,
        "load_capacity_bending_N": None,  # numbers or null in --json: why in not_computed
        "load_capacity_extension_N": None,
        "not_computed": {
            "load_capacity_bending_N": NOT_COMPUTED,
            "load_capacity_extension_N": NOT_COMPUTED,
        },
        "assumptions": [
            "θ_i^max: rotation about the flexure centre on the tube axis; the outer wall at the "
            "cut edge (|OA| = sqrt(R² + (l/2)²)) closes the cut width w_c (Fig. 1d)",
            "max deflection: both series bend together, √2·N·θ_i^max",
            "P_cr (Eq. 5) counts both plates of a flexure pair (2I), as Table I does",
            "mass: each cut removes a w_c-wide slot of the wall except the two flexure plates",
            f"torsion (Eq. 6): G = E / (2(1 + ν)) with the design's ν = {d.nu:g}; the paper "
            "gives no ν",
            "torsion (Eq. 6): J = I_y + I_z, the polar moment, as the paper has it; a thin "
            "plate's torsion constant w·t³/3 is far smaller (the tip magnets feel no torque "
            "about the tube axis, so the twin's shapes hardly depend on it)",
        ],
        "paper": _paper_figures(d),
        "warnings": warnings,
    }


def _paper_figures(d: Design) -> dict[str, float]:
    """The paper's figures, for a shipped design of the paper left as it is: a copy edited
    under the same name is another design."""
    if d.name not in PAPER or d != load_design(d.name):
        return {}
    return PAPER[d.name]


def format_report(report: dict[str, Any]) -> str:
    k, paper = report["stiffness_Nm_per_rad"], report["paper"]

    def beside(key: str) -> str:
        return f"   (paper {paper[key]:g})" if key in paper else ""

    lines = [
        f"design {report['design']}: L = {report['length_mm']:g} mm, N = {report['segments']}",
        f"  stiffness (Eq. 6)      primary {k['primary']:.4g}  auxiliary {k['auxiliary']:.4g}"
        f"  torsion {k['torsion']:.4g} N·m/rad, of {report['stiffness_of']}",
        f"  θ_i^max (Fig. 1d)      {report['theta_i_max_deg']:.4f}°",
        f"  θ^max one series (1)   {report['theta_max_one_series_deg']:.2f}°",
        f"  max deflection         {report['max_deflection_deg']:.2f}°"
        + beside("max_deflection_deg"),
        f"  M_i^max (Eq. 2)        {report['M_i_max_Nm']:.4g} N·m" + beside("M_i_max_Nm"),
        f"  σ_max (Eq. 3)          {report['sigma_max_MPa']:.2f} MPa" + beside("sigma_max_MPa"),
        f"  factor of safety (4)   {report['factor_of_safety']:.2f}" + beside("factor_of_safety"),
        f"  buckling load (Eq. 5)  {report['buckling_load_N']:.2f} N" + beside("buckling_load_N"),
        f"  mass                   {report['mass_g']:.3f} g (tube {report['tube_mass_g']:.3f} g "
        f"+ {report['magnet_count']} magnets {report['magnets_mass_g']:.3f} g; a scenario "
        "sets its own count)",
        f"  F_bend, F_ext          {NOT_COMPUTED}",
        "  assumptions:",
        *(f"    - {a}" for a in report["assumptions"]),
    ]
    lines += [f"  WARNING: {w}" for w in report["warnings"]]
    return "\n".join(lines)
