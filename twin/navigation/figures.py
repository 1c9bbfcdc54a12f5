"""A navigation run's figures, as the paper's Fig. 9: the field B and its direction θ_y, θ_z
and the stage position p against time; the tip's path inside the phantom in 3D; and the
report's section with each target's outcome."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from twin.loop import Sample
from twin.model.mjcf import mount_rotation
from twin.navigation.autopilot import direction_angles
from twin.navigation.route import Route
from twin.scenario.schema import Scenario

MM = 1e3


def plot_field_and_stage(path: Path, samples: Sequence[Sample], scenario: Scenario) -> None:
    """B_x, B_y, B_z (mT); the field's direction θ_y, θ_z (°) in the base frame; p (mm)."""
    rotation = mount_rotation(scenario.configuration)
    t = np.array([s.truth.time for s in samples])
    field = np.array([s.truth.field_at_tip for s in samples]) * MM
    angles = np.array(
        [
            np.degrees(direction_angles(b, rotation)) if np.linalg.norm(b) > 0 else (0.0, 0.0)
            for b in field
        ]
    )
    stage = np.array([s.truth.stage_position for s in samples]) * MM
    figure = Figure(figsize=(7, 6.5))
    axes = figure.subplots(3, 1, sharex=True)
    for k, axis in enumerate("xyz"):
        axes[0].plot(t, field[:, k], label=f"B_{axis}")
    axes[0].set_ylabel("field at tip (mT)")
    for k, axis in enumerate("yz"):
        axes[1].plot(t, angles[:, k], label=f"θ_{axis}")
    axes[1].set_ylabel("field direction (°)")
    axes[2].plot(t, stage, label="p")
    axes[2].set_ylabel("stage p (mm)")
    axes[2].set_xlabel("t (s)")
    for ax in axes:
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    figure.suptitle(f"{scenario.name}: field and stage (cf. paper Fig. 9)")
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def plot_path_3d(
    path: Path, samples: Sequence[Sample], routes: Sequence[Route], centreline: np.ndarray
) -> None:
    """The tip's path among the phantom's centreline samples and the targets (mm, world)."""
    tips = np.array([s.truth.tip_position for s in samples]).reshape(-1, 3) * MM
    figure = Figure(figsize=(6.5, 5.5))
    ax = figure.add_subplot(projection="3d")
    lumen = centreline * MM
    ax.scatter(*lumen.T, s=2, c="0.6", label="centreline")
    ax.plot(*tips.T, c="tab:blue", lw=1.2, label="tip (truth)")
    for route in routes:
        ax.scatter(*(route.end * MM), s=40, marker="*", label=route.target)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    span = np.ptp(np.vstack([lumen, tips]), axis=0).max() / 2
    middle = (np.vstack([lumen, tips]).max(0) + np.vstack([lumen, tips]).min(0)) / 2
    ax.set_xlim(middle[0] - span, middle[0] + span)
    ax.set_ylim(middle[1] - span, middle[1] + span)
    ax.set_zlim(middle[2] - span, middle[2] + span)
    ax.legend(fontsize=7, loc="upper left")
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    path.write_bytes(buffer.getvalue())


def strip_instants(metrics: dict[str, Any]) -> list[float]:
    """The instants each target was reached, for the tip-camera strip (Fig. 9's views)."""
    return [t["time_s"] for t in metrics["navigation"]["targets"] if t["reached"]]


def report_lines(metrics: dict[str, Any]) -> list[str]:
    nav = metrics["navigation"]
    force = nav["wall_force_N"]
    lines = [
        f"Navigation ({nav.get('driver', 'autopilot')}): "
        f"{100 * nav['success_rate']:.0f} % of targets reached "
        f"(within {nav['reached_mm']:g} mm for {nav['reached_hold_s']:g} s); path "
        f"{nav['path_length_mm']:.1f} mm, progress along the routes {nav['path_ratio']:.2f}, "
        f"stage travel {nav['stage_travel_mm']:.1f} mm; wall force at the control ticks: max "
        f"{force['max']:.3f} N, mean {force['mean']:.3f} N, above the limit on "
        f"{100 * force['above_limit_fraction']:.1f} % of ticks ({nav['collider']}).",
        "",
        "| target | reached | at (s) | closest (mm) |",
        "|---|---|---|---|",
    ]
    for t in nav["targets"]:
        when = f"{t['time_s']:.2f}" if t["reached"] else "—"
        lines.append(
            f"| {t['name']} | {'yes' if t['reached'] else 'no'} | {when} | {t['closest_mm']:.2f} |"
        )
    return lines
