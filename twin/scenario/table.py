"""`twin run --all`: the twin's metrics beside the paper's Table II."""

from __future__ import annotations

from twin.scenario.run import Result


def _cell(mean: float, std: float) -> str:
    return f"{mean:.2f} ({std:.2f})"


def table_two(results: list[Result]) -> str:
    lines = [
        "# Static experiments: the twin beside the paper's Table II",
        "",
        "Twin: plant (MuJoCo) vs quasi-static model. Paper: model vs stereo vision. "
        "Mean (std) in mm.",
        "",
        "| scenario | configuration | B_max (mT) | Δx twin | Δy twin | Δz twin | Δd twin "
        "| Δx paper | Δy paper | Δz paper | Δd paper | health |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        tip, shape = r.metrics["tip_error_mm"], r.metrics["shape_error_mm"]
        paper = r.scenario.paper
        b_max = getattr(r.scenario.control, "B_max_mT", float("nan"))
        lines.append(
            f"| {r.scenario.name} | {r.scenario.configuration} | {b_max:g} | "
            + " | ".join(_cell(tip[a]["mean"], tip[a]["std"]) for a in "xyz")
            + f" | {_cell(shape['mean'], shape['std'])} | "
            + " | ".join(
                _cell(paper[k], paper[f"{k}_std"]) if k in paper else "—"
                for k in ("dx", "dy", "dz", "dd")
            )
            + f" | {'ok' if r.metrics['health']['ok'] else 'TROUBLE'} |"
        )
    return "\n".join(lines) + "\n"
