"""The paper's metrics (Table II) from a recorded run: tip error per axis and whole-shape
error Δd (mean over the N segment positions) of the plant — seen as the rig would see it,
with measurement noise if the scenario declares it — against the model.

Tip errors are resolved in the manipulator's base frame, as the paper's are (Fig. 3: x along
the tube at its base, y and z across it), whatever the configuration."""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.loop import Health, Sample
from twin.model.mjcf import mount_rotation
from twin.scenario.schema import Scenario, Trajectory

MM = 1e3


def analysed(samples: list[Sample], scenario: Scenario) -> list[Sample]:
    """The samples the metrics cover: a trajectory's settling hold is left out."""
    start = scenario.control.settle_s if isinstance(scenario.control, Trajectory) else 0.0
    return [s for s in samples if s.truth.time >= start]


def errors(samples: list[Sample], scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: |plant - model| tip error per base-frame axis (m), and Δd (m)."""
    rng = np.random.default_rng(scenario.mismatch.seed)
    noise = scenario.mismatch.measurement_noise_mm / MM
    tip_plant = np.array([s.truth.tip_position for s in samples])
    seg_plant = np.array([s.truth.segment_positions for s in samples])
    tip_plant = tip_plant + rng.normal(0, noise, tip_plant.shape)
    seg_plant = seg_plant + rng.normal(0, noise, seg_plant.shape)
    tip_model = np.array([s.estimate.tip_position for s in samples])
    seg_model = np.array([s.estimate.segment_positions for s in samples])
    tip_error = (tip_plant - tip_model) @ mount_rotation(scenario.configuration)
    return np.abs(tip_error), np.linalg.norm(seg_plant - seg_model, axis=2).mean(1)


def compute_metrics(samples: list[Sample], health: Health, scenario: Scenario) -> dict[str, Any]:
    kept = analysed(samples, scenario)
    if not kept:
        tip, shape = np.full((1, 3), np.nan), np.full(1, np.nan)
    else:
        tip, shape = errors(kept, scenario)
    summary = health.as_dict()
    return {
        "scenario": scenario.name,
        "samples": len(kept),
        "tip_error_mm": {
            axis: {"mean": float(tip[:, k].mean() * MM), "std": float(tip[:, k].std() * MM)}
            for k, axis in enumerate("xyz")
        },
        "shape_error_mm": {"mean": float(shape.mean() * MM), "std": float(shape.std() * MM)},
        "real_time_factor": summary["real_time_factor"],
        "health": summary,
    }


def tolerance_failures(metrics: dict[str, Any], scenario: Scenario) -> list[str]:
    """One line per declared tolerance the run exceeded."""
    t = scenario.tolerances
    tip = max(metrics["tip_error_mm"][a]["mean"] for a in "xyz")
    checks = [
        ("tip_error_mm", tip, t.tip_error_mm),
        ("shape_error_mm", metrics["shape_error_mm"]["mean"], t.shape_error_mm),
        ("saturated_fraction", metrics["health"]["saturated_fraction"], t.saturated_fraction),
        ("past_stop_fraction", metrics["health"]["past_stop_fraction"], t.past_stop_fraction),
    ]
    return [
        f"{name} = {value:.4g} exceeds its tolerance {limit:g}"
        for name, value, limit in checks
        if limit is not None and not value <= limit
    ]
