"""`twin run --all`: the twin's metrics beside the paper's Table II."""

from __future__ import annotations

from twin.scenario.run import Result


def _cell(mean: float, std: float, digits: int = 2) -> str:
    return f"{mean:.{digits}f} ({std:.{digits}f})"


def table_two(results: list[Result]) -> str:
    static = [r for r in results if not {"tracking_error_mm", "navigation"} & set(r.metrics)]
    caveat = (
        " These scenarios give the plant the model's own parameters (no mismatch), so the "
        "twin's columns measure how closely MuJoCo's dynamic chain settles onto the paper's "
        "quasi-static equilibrium: a consistency check of the twin, not a reproduction of the "
        "rig's errors (the closed-loop scenarios below carry a rig-like mismatch)."
        if all(r.scenario.without_mismatch for r in static)
        else ""
    )
    lines = [
        "# The twin beside the paper: static experiments (Table II)",
        "",
        "Twin: plant (MuJoCo) vs quasi-static model, mean (std) in mm. Paper: its model vs "
        "stereo vision on the rig." + caveat,
        "",
        "| scenario | configuration | B_max (mT) | Δx twin | Δy twin | Δz twin | Δd twin "
        "| Δx paper | Δy paper | Δz paper | Δd paper | health |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in static:
        tip, shape = r.metrics["tip_error_mm"], r.metrics["shape_error_mm"]
        paper = r.scenario.paper
        b_max = getattr(r.scenario.control, "B_max_mT", float("nan"))
        lines.append(
            f"| {r.scenario.name} | {r.scenario.configuration} | {b_max:g} | "
            + " | ".join(_cell(tip[a]["mean"], tip[a]["std"], 3) for a in "xyz")
            + f" | {_cell(shape['mean'], shape['std'], 3)} | "
            + " | ".join(
                _cell(paper[k], paper[f"{k}_std"]) if k in paper else "—"
                for k in ("dx", "dy", "dz", "dd")
            )
            + f" | {'ok' if r.metrics['health']['ok'] else 'TROUBLE'} |"
        )
    closed = [r for r in results if "tracking_error_mm" in r.metrics]
    if closed:
        lines += ["", *closed_loop_table(closed)]
    navigated = [r for r in results if "navigation" in r.metrics]
    if navigated:
        lines += ["", *navigation_table(navigated)]
    return "\n".join(lines) + "\n"


def navigation_table(results: list[Result]) -> list[str]:
    """The feasibility study (IV-C, Fig. 9): what each navigation run reached."""
    lines = [
        "## Navigation: the feasibility study (IV-C, Fig. 9)",
        "",
        "| scenario | targets reached (at s) | path (mm) | wall force max / mean (N) | health |",
        "|---|---|---|---|---|",
    ]
    for r in results:
        nav, health = r.metrics["navigation"], r.metrics["health"]
        reached = ", ".join(
            f"{t['name']} ({t['time_s']:.1f})" if t["reached"] else f"{t['name']} (missed)"
            for t in nav["targets"]
        )
        force = nav["wall_force_N"]
        state = "ok" if health["ok"] else "; ".join(health["problems"])
        lines.append(
            f"| {r.scenario.name} | {reached} | {nav['path_length_mm']:.0f} | "
            f"{force['max']:.3f} / {force['mean']:.3f} | {state} |"
        )
    return lines


def closed_loop_table(results: list[Result]) -> list[str]:
    """The closed-loop figures of IV-B-4 beside the twin's (means)."""
    lines = [
        "## Closed loop: the twin beside the paper (IV-B-4)",
        "",
        "| scenario | desired vs fused (mm) twin / paper | desired vs vision (mm) twin / paper "
        "| desired vs fused (°) twin / paper | estimate error model / FBG / fusion (mm) | health |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        m, paper = r.metrics, r.scenario.paper
        track, deg, est = m["tracking_error_mm"], m["tracking_error_deg"], m["estimate_error_mm"]
        pairs = [
            (track["desired_vs_estimate"], "desired_vs_fused_mm"),
            (track["desired_vs_vision"], "desired_vs_vision_mm"),
            (deg["desired_vs_estimate"], "desired_vs_fused_deg"),
        ]
        cells = [f"{stats['mean']:.2f} / {paper.get(key, '—')}" for stats, key in pairs]
        sources = " / ".join(f"{est[k]['mean']:.2f}" for k in ("model", "fbg", "fusion"))
        health = "ok" if m["health"]["ok"] else "TROUBLE"
        lines.append(f"| {r.scenario.name} | {' | '.join(cells)} | {sources} | {health} |")
    return lines
