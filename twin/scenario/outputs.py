"""What a run writes: metrics.json, timeseries.csv, plots (Fig. 5 style) and report.md."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure  # no pyplot: no global state, safe off the main thread

from twin.design import load_design
from twin.estimator.angles import tip_angles
from twin.loop import Estimate, Sample, Target
from twin.model.mjcf import mount_rotation
from twin.navigation.figures import report_lines
from twin.plant.plant import PAST_STOP
from twin.scenario.metrics import MM, analysed, errors, model_of
from twin.scenario.schema import Scenario
from twin.sensors.vision import VISION, VisionShape

# One colour per estimate in every figure, so the time series and the tip paths read alike.
TRACE_COLOURS = {"desired": "k", "truth": "C0", "fusion": "C1", "model": "C2", "fbg": "C3"}

COLUMNS = [
    "t_s",
    *(f"I{k}_A" for k in (1, 2, 3)),
    *(f"B_wanted_{a}_mT" for a in "xyz"),
    *(f"B_tip_{a}_mT" for a in "xyz"),
    *(f"plant_tip_{a}_mm" for a in "xyz"),
    *(f"model_tip_{a}_mm" for a in "xyz"),
    *(f"plant_tip_theta_{a}_deg" for a in "yz"),
    *(f"model_tip_theta_{a}_deg" for a in "yz"),
    "shape_error_mm",
    "stop_ratio",
    "saturated",
    "stage_mm",
    "wall_force_N",
    # what the controller acted on (the fusion in closed loop, else the model's), each
    # sensor's own tip (nan on a tick without one) and the controller's target (nan without)
    *(f"estimate_tip_{a}_mm" for a in "xyz"),
    *(f"fbg_tip_{a}_mm" for a in "xyz"),
    *(f"vision_tip_{a}_mm" for a in "xyz"),
    *(f"desired_tip_{a}_mm" for a in "xyz"),
    "analysed",  # 1 where the metrics count the row: a trajectory's settling hold is not
]
NO_POINT = np.full(3, np.nan)


def write_timeseries(path: Path, samples: Sequence[Sample], scenario: Scenario) -> None:
    """One row per control tick. Positions are in PaCMag's frame; tip angles are θ_y, θ_z in
    the base frame (paper IV-B-3), as the report's Δx, Δy, Δz are."""
    shape = errors(samples, scenario)[1] if samples else np.empty(0)
    counted = {id(s) for s in analysed(samples, scenario)}
    rotation = mount_rotation(scenario.configuration)
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(COLUMNS)
    for s, dd in zip(samples, shape, strict=True):
        writer.writerow(
            [
                f"{s.truth.time:.4f}",
                *(f"{v:.6g}" for v in s.command.currents),
                *(f"{v * MM:.6g}" for v in s.command.field),
                *(f"{v * MM:.6g}" for v in s.truth.field_at_tip),
                *(f"{v * MM:.6g}" for v in s.truth.tip_position),
                *(f"{v * MM:.6g}" for v in model_of(s).tip_position),
                *(f"{v:.6g}" for v in np.degrees(tip_angles(s.truth.tip_rotation, rotation))),
                *(f"{v:.6g}" for v in np.degrees(tip_angles(model_of(s).tip_rotation, rotation))),
                f"{dd * MM:.6g}",
                f"{s.truth.stop_ratio:.5f}",
                int(s.command.saturated),
                f"{s.truth.stage_position * MM:.6g}",
                f"{s.truth.wall_force:.6g}",
                *(f"{v * MM:.6g}" for v in s.estimate.tip_position),
                *(f"{v * MM:.6g}" for v in _tip_of(s.estimate.sources.get("fbg"))),
                *(f"{v * MM:.6g}" for v in _tip_of(s.readings.latest(VISION))),
                *(f"{v * MM:.6g}" for v in _tip_of(s.command.target)),
                int(id(s) in counted),
            ]
        )
    path.write_text(buffer.getvalue())


def _tip_of(source: Estimate | VisionShape | Target | None) -> np.ndarray:
    if source is None:
        return NO_POINT
    return source.position if isinstance(source, Target) else source.tip_position


def plot_tip(path: Path, samples: Sequence[Sample], scenario: Scenario) -> None:
    """Tip x, y, z of plant and model over time, and Δd (the paper's Fig. 5)."""
    kept = analysed(samples, scenario)
    t = np.array([s.truth.time for s in kept])
    plant = np.array([s.truth.tip_position for s in kept]) * MM
    model = np.array([model_of(s).tip_position for s in kept]) * MM
    _, shape = errors(kept, scenario)
    fig = Figure(figsize=(7, 8))
    axes = fig.subplots(4, 1, sharex=True)
    for k, axis in enumerate("xyz"):
        axes[k].plot(t, plant[:, k], label="plant (MuJoCo)")
        axes[k].plot(t, model[:, k], "--", label="quasi-static model")
        axes[k].set_ylabel(f"tip {axis} (mm)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[3].plot(t, shape * MM, color="k")
    axes[3].set_ylabel("Δd (mm)")
    axes[3].set_xlabel("time (s)")
    fig.suptitle(f"{scenario.name} (PaCMag frame)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_shape(path: Path, samples: Sequence[Sample]) -> None:
    """3D snapshots of plant and model shapes at a few instants."""
    fig = Figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    picks = np.linspace(0, len(samples) - 1, 5).astype(int)
    for n, i in enumerate(picks):
        s = samples[i]
        for shape, style, who in (
            (s.truth.segment_positions, "-", "plant"),
            (model_of(s).segment_positions, "--", "model"),
        ):
            xyz = shape * MM
            ax.plot(*xyz.T, style, color=f"C{n}", label=f"{who} t={s.truth.time:.1f}s")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    # Equal scales on all three axes, as the paper's shape figures: with each axis fitted to
    # its own data a few millimetres of bending across 60 mm of tube look like a hook.
    ax.set_box_aspect(None, zoom=0.9)  # room for the z label
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write_report(
    path: Path, metrics: dict[str, Any], scenario: Scenario, failures: list[str]
) -> None:
    tip, shape, health = metrics["tip_error_mm"], metrics["shape_error_mm"], metrics["health"]
    paper = scenario.paper
    lines = [
        f"# {scenario.name}",
        "",
        scenario.description,
        "",
        f"{scenario.manipulator} tube, {FIDELITIES[scenario.fidelity]}, "
        f"{scenario.configuration}, {scenario.magnets} magnets, {scenario.duration_s:g} s; "
        "stages ran at "
        + ", ".join(f"{name} {hz:.4g} Hz" for name, hz in health["rates_hz"].items())
        + f" (control asked {scenario.rates.control_hz:g} Hz; rates are whole physics steps).",
        "",
        "| error, plant vs model (mm) | Δx | Δy | Δz | Δd |",
        "|---|---|---|---|---|",
        "| twin, mean (std) | "
        + " | ".join(f"{tip[a]['mean']:.3f} ({tip[a]['std']:.3f})" for a in "xyz")
        + f" | {shape['mean']:.3f} ({shape['std']:.3f}) |",
    ]
    if "dx" in paper:
        lines.append(
            "| paper (Table II, model vs vision) | "
            + " | ".join(_paper_cell(paper, k) for k in ("dx", "dy", "dz", "dd"))
            + " |"
        )
        if scenario.without_mismatch:
            lines += [
                "",
                "The plant has the model's own parameters here (no `[mismatch]`): the twin's "
                "row checks MuJoCo's chain against the quasi-static model; the paper's is its "
                "model against the rig.",
            ]
    lines += [
        "",
        f"Δx, Δy, Δz in the base frame (x along the tube at rest); {metrics['samples']} of "
        f"{health['samples']} control ticks counted"
        + (
            f" (from t = {scenario.control.settle_s:g} s: the settling hold is left out)"
            if hasattr(scenario.control, "settle_s")
            else ""
        )
        + ". `timeseries.csv` has every tick, positions in PaCMag's frame, `analysed` = 1 on "
        "the ticks counted.",
    ]
    if "tracking_error_mm" in metrics:
        lines += ["", *_closed_loop_rows(metrics, scenario.paper)]
    if "navigation" in metrics:
        lines += ["", *report_lines(metrics), "", *_estimate_rows(metrics)]
    if "wall_contact" in metrics:
        wall = metrics["wall_contact"]
        force = wall["force_N"]
        lines += [
            "",
            f"Wall contact ({wall['representation']}): force at the control ticks max "
            f"{force['max']:.3f} N, mean {force['mean']:.3f} N, above {wall['force_limit_N']:g} "
            f"N on {100 * force['above_limit_fraction']:.1f} % of ticks; deepest penetration on "
            f"any physics step {wall['max_penetration_mm']:.3f} mm (limit "
            f"{wall['penetration_limit_mm']:g} mm). "
            "The walls push from a contact margin before the surfaces meet, so a force comes "
            "with no penetration.",
        ]
    lines += [
        "",
        f"Real-time factor {metrics['real_time_factor']:.1f}.",
        "",
        *health_lines(health),
        "",
        "Tolerances: " + _tolerances_said(scenario, failures),
        "",
    ]
    if scenario.outputs.plots:
        lines += ["![tip](tip.png)", "", "![shape](shape.png)", ""]
        if "tracking_error_mm" in metrics:
            lines += ["![closed loop](closed_loop.png)", "", "![tip paths](tip_paths.png)", ""]
        if "navigation" in metrics:
            lines += ["![field and stage](navigation.png)", "", "![tip path](path_3d.png)", ""]
    if scenario.tip_camera is not None:
        lines += [
            "Tip camera ([video](tip_camera.mp4)); a frame is black where no wall lies in "
            "its view (out of a lumen's open end, or outside the phantom):",
            "",
            "![tip camera](tip_camera_strip.png)",
            "",
        ]
    path.write_text("\n".join(lines))


FIDELITIES = {
    "spherical": "spherical fidelity (three hinges a flexure)",
    "planar": "planar fidelity (each flexure's primary hinge alone; the tube still bends in 3D)",
}


def _paper_cell(paper: dict[str, float], key: str) -> str:
    if key not in paper:
        return "—"
    spread = f" ({paper[key + '_std']:g})" if key + "_std" in paper else ""
    return f"{paper[key]:g}{spread}"


def health_lines(health: dict[str, Any]) -> list[str]:
    """The run's health as a reader wants it: the verdict and its reasons first, then the
    counts behind it (metrics.json holds them all)."""
    verdict = "ok" if health["ok"] else "NOT OK: " + "; ".join(health["problems"])
    counts = [
        f"saturated {100 * health['saturated_fraction']:.1f} %",
        f"unconverged model {100 * health['unconverged_fraction']:.1f} %",
        f"diverged filter {100 * health['diverged_fraction']:.1f} %",
        *(f"{k} dropped {100 * v:.1f} %" for k, v in health["dropout_fraction"].items()),
        f"with a flexure on its stop {100 * health['on_stop_fraction']:.1f} %, past it "
        f"{100 * health['past_stop_fraction']:.1f} %, landing on it "
        f"{100 * health['stop_arrival_fraction']:.1f} % (beyond {PAST_STOP:g}× the stop for a "
        f"single step; worst {health['worst_stop_ratio']:.3f}×)",
        f"MuJoCo warnings {sum(health['mujoco_warnings'].values())}",
    ]
    return [f"Health: {verdict}.", "", "Of the control ticks: " + ", ".join(counts) + "."]


def _closed_loop_rows(metrics: dict[str, Any], paper: dict[str, float]) -> list[str]:
    """The closed-loop figures beside the paper's (IV-B-4 and the open-loop calibration)."""
    track, deg, est = (
        metrics["tracking_error_mm"],
        metrics["tracking_error_deg"],
        metrics["estimate_error_mm"],
    )
    rows = [
        ("desired vs fused estimate (mm)", track["desired_vs_estimate"], "desired_vs_fused_mm"),
        ("desired vs vision (mm)", track["desired_vs_vision"], "desired_vs_vision_mm"),
        ("desired vs truth (mm)", track["desired_vs_truth"], ""),
        ("desired vs fused estimate (°)", deg["desired_vs_estimate"], "desired_vs_fused_deg"),
        ("desired vs truth (°)", deg["desired_vs_truth"], ""),
        ("model vs truth (mm)", est["model"], "open_loop_model_mm"),
        ("FBG vs truth (mm)", est["fbg"], "open_loop_fbg_mm"),
        ("fusion vs truth (mm)", est["fusion"], ""),
        ("vision vs truth (mm)", est["vision"], ""),
    ]
    lines = ["| closed loop, mean (std) | twin | paper |", "|---|---|---|"]
    for label, stats, key in rows:
        theirs = f"{paper[key]:g}" if key in paper else "—"
        lines.append(f"| {label} | {stats['mean']:.2f} ({stats['std']:.2f}) | {theirs} |")
    lines.append("")
    lines.append(
        "The paper's model and FBG errors are from its open-loop calibration (IV-B-1) against "
        "vision; the twin's are against the exact truth during the closed-loop run. Where "
        "the twin tracks closer than the rig, the gap is what the scenario's mismatch and "
        "sensor noise leave out of the rig."
    )
    return lines


def _estimate_rows(metrics: dict[str, Any]) -> list[str]:
    """What the rig would have believed during a rehearsal: each estimate's tip and shape
    (mean distance of the segment ends) against the plant's."""
    tip, shape = metrics["estimate_error_mm"], metrics["estimate_shape_error_mm"]
    if not tip:
        return []
    lines = ["| estimate vs truth, mean (std) | tip (mm) | shape (mm) |", "|---|---|---|"]
    for label, key in (("model", "model"), ("FBG", "fbg"), ("fusion", "fusion")):
        t, d = tip[key], shape[key]
        lines.append(
            f"| {label} | {t['mean']:.2f} ({t['std']:.2f}) | {d['mean']:.2f} ({d['std']:.2f}) |"
        )
    return lines


def write_metrics(path: Path, metrics: dict[str, Any]) -> None:
    """As JSON, which has no NaN: a figure with nothing behind it (the vision error of a run
    without vision) is null, so any JSON reader can read the file."""
    path.write_text(json.dumps(_nulled(metrics), indent=2, allow_nan=False) + "\n")


def _nulled(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _nulled(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_nulled(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def plot_closed_loop(path: Path, samples: Sequence[Sample], scenario: Scenario) -> None:
    """The paper's Fig. 8: tip y, z and θ_y, θ_z of desired, model, FBG, fusion and truth,
    and the magnetic torque on the tip, in the base frame."""
    rotation = mount_rotation(scenario.configuration)
    base = samples[0].truth.link_positions[0]
    t = np.array([s.truth.time for s in samples])
    aims = [s.command.target for s in samples if s.command.target is not None]
    assert len(aims) == len(samples), "every closed-loop command carries its target"

    def lateral(points: np.ndarray) -> np.ndarray:
        return (points - base) @ rotation[:, 1:] * MM

    series = {
        "desired": (
            [a.position for a in aims],
            [a.angles for a in aims],
        ),
        "truth": (
            [s.truth.tip_position for s in samples],
            [tip_angles(s.truth.tip_rotation, rotation) for s in samples],
        ),
        "fusion": (
            [s.estimate.tip_position for s in samples],
            [tip_angles(s.estimate.tip_rotation, rotation) for s in samples],
        ),
        "model": (
            [model_of(s).tip_position for s in samples],
            [tip_angles(model_of(s).tip_rotation, rotation) for s in samples],
        ),
    }
    fbg = [s for s in samples if "fbg" in s.estimate.sources]
    fig = Figure(figsize=(8, 9))
    axes = fig.subplots(5, 1, sharex=True)
    for name, (positions, angles) in series.items():
        style = "--" if name == "desired" else "-"
        yz, th = lateral(np.array(positions)), np.degrees(np.array(angles))
        for k in range(2):
            axes[k].plot(t, yz[:, k], style, color=TRACE_COLOURS[name], label=name, lw=1)
            axes[2 + k].plot(t, th[:, k], style, color=TRACE_COLOURS[name], label=name, lw=1)
    if fbg:
        tf = [s.truth.time for s in fbg]
        yz = lateral(np.array([s.estimate.sources["fbg"].tip_position for s in fbg]))
        th = np.degrees([tip_angles(s.estimate.sources["fbg"].tip_rotation, rotation) for s in fbg])
        for k in range(2):
            axes[k].plot(tf, yz[:, k], ".", ms=1, color=TRACE_COLOURS["fbg"], label="FBG")
            axes[2 + k].plot(tf, th[:, k], ".", ms=1, color=TRACE_COLOURS["fbg"], label="FBG")
    # The true torque on the tip, so the plant's true moment: the design's dipole per magnet
    # times the magnets, times the mismatch's moment_scale (the controller believes the
    # nominal moment; the plant, and so this trace, carries the scaled one).
    magnets = load_design(scenario.manipulator).magnets
    dipole = scenario.magnets * magnets.dipole_moment * scenario.mismatch.moment_scale  # A·m²
    torque = (
        np.array(
            [np.cross(dipole * s.truth.tip_rotation[:, 0], s.truth.field_at_tip) for s in samples]
        )
        @ rotation[:, 1:]
    )
    axes[4].plot(t, torque * 1e3, lw=1)
    axes[4].legend(["τ_y", "τ_z"], fontsize=7)
    for ax, label in zip(
        axes, ["y (mm)", "z (mm)", "θ_y (°)", "θ_z (°)", "true τ (mN·m)"], strict=True
    ):
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7, ncol=5, loc="upper right")
    axes[4].set_xlabel("time (s)")
    fig.suptitle(f"{scenario.name} (base frame)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_tip_paths(path: Path, samples: Sequence[Sample], scenario: Scenario) -> None:
    """The paper's Fig. 7(b): tip paths across the base axis seen by the calibrated FBG, the
    model, the fusion and the truth, with the desired path."""
    rotation = mount_rotation(scenario.configuration)
    base = samples[0].truth.link_positions[0]

    def lateral(points: list[np.ndarray]) -> np.ndarray:
        return (np.array(points) - base) @ rotation[:, 1:] * MM

    aims = [s.command.target for s in samples if s.command.target is not None]
    assert len(aims) == len(samples), "every closed-loop command carries its target"
    fbg = [s.estimate.sources["fbg"].tip_position for s in samples if "fbg" in s.estimate.sources]
    traces = [
        ("desired", [a.position for a in aims], "--"),
        ("truth", [s.truth.tip_position for s in samples], "-"),
        ("model", [model_of(s).tip_position for s in samples], "-"),
        ("fusion", [s.estimate.tip_position for s in samples], "-"),
    ]
    fig = Figure(figsize=(6, 6))
    ax = fig.subplots()
    if fbg:
        yz = lateral(fbg)
        ax.plot(yz[:, 0], yz[:, 1], ".", ms=1, color=TRACE_COLOURS["fbg"], label="FBG (calibrated)")
    for name, points, style in traces:
        yz = lateral(points)
        ax.plot(yz[:, 0], yz[:, 1], style, color=TRACE_COLOURS[name], lw=1, label=name)
    ax.set_xlabel("tip y, base frame (mm)")
    ax.set_ylabel("tip z, base frame (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario.name}: tip paths")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _tolerances_said(scenario: Scenario, failures: list[str]) -> str:
    declared = [k for k, v in scenario.tolerances.model_dump().items() if v is not None]
    if failures:
        return "; ".join(failures)
    return f"all met ({', '.join(declared)})" if declared else "none declared"
