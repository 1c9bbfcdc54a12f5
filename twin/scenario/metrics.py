"""The paper's metrics (Table II) from a recorded run: tip error per axis and whole-shape
error Δd (mean over the N segment positions) of the plant — seen as the rig would see it,
with measurement noise if the scenario declares it — against the model.

Tip errors are resolved in the manipulator's base frame, as the paper's are (Fig. 3: x along
the tube at its base, y and z across it), whatever the configuration."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from twin.estimator.angles import tip_angles
from twin.loop import Estimate, Health, Sample
from twin.model.mjcf import mount_rotation
from twin.navigation.metrics import missed_targets, navigation_metrics, scenario_routes
from twin.scenario.schema import ClosedLoop, Navigation, Scenario
from twin.sensors.vision import VISION

MM = 1e3


def analysed(samples: Sequence[Sample], scenario: Scenario) -> Sequence[Sample]:
    """The samples the metrics cover: a trajectory's settling hold is left out."""
    start = getattr(scenario.control, "settle_s", 0.0)
    return [s for s in samples if s.truth.time >= start]


def model_of(sample: Sample) -> Estimate:
    """The quasi-static model's own estimate (in closed loop the estimate is the fusion)."""
    return sample.estimate.sources.get("model", sample.estimate)


def _stats(values: np.ndarray, scale: float) -> dict[str, float]:
    if len(values) == 0:
        return {"mean": float("nan"), "std": float("nan")}
    return {"mean": float(values.mean() * scale), "std": float(values.std() * scale)}


def closed_loop_metrics(samples: Sequence[Sample], scenario: Scenario) -> dict[str, Any]:
    """Tracking errors against the target, and each estimate's error against the truth."""
    rotation = mount_rotation(scenario.configuration)
    truth = np.array([s.truth.tip_position for s in samples])
    aims = [s.command.target for s in samples if s.command.target is not None]
    assert len(aims) == len(samples), "every closed-loop command carries its target"
    wanted = np.array([t.position for t in aims])
    fused = np.array([s.estimate.tip_position for s in samples])
    seen = [s.readings.latest(VISION) for s in samples]
    vision = np.array([v.tip_position for v in seen if v is not None])
    wanted_seen = wanted[[v is not None for v in seen]]
    angle_wanted = np.array([t.angles for t in aims])
    angle_fused = np.array([tip_angles(s.estimate.tip_rotation, rotation) for s in samples])
    angle_truth = np.array([tip_angles(s.truth.tip_rotation, rotation) for s in samples])
    return {
        "tracking_error_mm": {
            "desired_vs_estimate": _stats(_distance(wanted, fused), MM),
            "desired_vs_truth": _stats(_distance(wanted, truth), MM),
            "desired_vs_vision": _stats(_distance(wanted_seen, vision), MM),
        },
        "tracking_error_deg": {
            "desired_vs_estimate": _stats(_distance(angle_wanted, angle_fused), 180 / np.pi),
            "desired_vs_truth": _stats(_distance(angle_wanted, angle_truth), 180 / np.pi),
        },
        "estimate_error_mm": estimate_errors(samples),
    }


def estimate_errors(samples: Sequence[Sample]) -> dict[str, dict[str, float]]:
    """Each estimate's tip error against the truth: the model's, the FBG's, the fusion's and
    the vision's (the rig's ground truth), where the run has them."""
    truth = np.array([s.truth.tip_position for s in samples])
    fused = np.array([s.estimate.tip_position for s in samples])
    seen = [s.readings.latest(VISION) for s in samples]
    vision = np.array([v.tip_position for v in seen if v is not None]).reshape(-1, 3)
    truth_seen = truth[[v is not None for v in seen]]
    with_fbg = [s for s in samples if "fbg" in s.estimate.sources]
    fbg = np.array([s.estimate.sources["fbg"].tip_position for s in with_fbg]).reshape(-1, 3)
    truth_fbg = np.array([s.truth.tip_position for s in with_fbg]).reshape(-1, 3)
    model = np.array([model_of(s).tip_position for s in samples])
    return {
        "model": _stats(_distance(model, truth), MM),
        "fbg": _stats(_distance(fbg, truth_fbg), MM),
        "fusion": _stats(_distance(fused, truth), MM),
        "vision": _stats(_distance(vision, truth_seen), MM),
    }


def shape_estimate_errors(samples: Sequence[Sample]) -> dict[str, dict[str, float]]:
    """Each estimate's shape error against the truth: the mean distance of its segment ends
    from the plant's, per sample (the shapes the viewer draws over the tube)."""

    def of(estimates: list[Estimate], truth: list[Sample]) -> dict[str, float]:
        got = np.array([e.segment_positions for e in estimates]).reshape(-1, *shape)
        want = np.array([s.truth.segment_positions for s in truth]).reshape(-1, *shape)
        return _stats(np.linalg.norm(got - want, axis=2).mean(axis=1), MM)

    shape = samples[0].truth.segment_positions.shape
    with_fbg = [s for s in samples if "fbg" in s.estimate.sources]
    return {
        "model": of([model_of(s) for s in samples], list(samples)),
        "fbg": of([s.estimate.sources["fbg"] for s in with_fbg], with_fbg),
        "fusion": of([s.estimate for s in samples], list(samples)),
    }


def _distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a - b, axis=1)


def errors(samples: Sequence[Sample], scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: |plant - model| tip error per base-frame axis (m), and Δd (m)."""
    rng = np.random.default_rng(scenario.mismatch.seed)
    noise = scenario.mismatch.measurement_noise_mm / MM
    tip_plant = np.array([s.truth.tip_position for s in samples])
    seg_plant = np.array([s.truth.segment_positions for s in samples])
    tip_plant = tip_plant + rng.normal(0, noise, tip_plant.shape)
    seg_plant = seg_plant + rng.normal(0, noise, seg_plant.shape)
    tip_model = np.array([model_of(s).tip_position for s in samples])
    seg_model = np.array([model_of(s).segment_positions for s in samples])
    tip_error = (tip_plant - tip_model) @ mount_rotation(scenario.configuration)
    return np.abs(tip_error), np.linalg.norm(seg_plant - seg_model, axis=2).mean(1)


def compute_metrics(
    samples: Sequence[Sample], health: Health, scenario: Scenario
) -> dict[str, Any]:
    kept = analysed(samples, scenario)
    if not kept:
        tip, shape = np.full((1, 3), np.nan), np.full(1, np.nan)
    else:
        tip, shape = errors(kept, scenario)
    summary = health.as_dict()
    extra: dict[str, Any] = {}
    if isinstance(scenario.control, Navigation):
        routes = scenario_routes(scenario)
        extra["navigation"] = navigation_metrics(samples, health, scenario, routes)
        extra["estimate_error_mm"] = estimate_errors(kept) if kept else {}
        extra["estimate_shape_error_mm"] = shape_estimate_errors(kept) if kept else {}
    elif kept and isinstance(scenario.control, ClosedLoop):
        extra = closed_loop_metrics(kept, scenario)
    if health.walls.representation:
        extra["wall_contact"] = wall_contact_metrics(samples, health)
    return extra | {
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


def wall_contact_metrics(samples: Sequence[Sample], health: Health) -> dict[str, Any]:
    """The walls' net force on the tube at each control tick and the deepest penetration on
    any physics step, with the collider representation they came from."""
    walls = health.walls
    force = np.array([s.truth.wall_force for s in samples] or [0.0])
    return {
        "representation": walls.representation,
        "force_N": {
            "max": float(force.max()),
            "mean": float(force.mean()),
            "above_limit_fraction": float((force > walls.force_limit).mean()),
        },
        "force_limit_N": walls.force_limit,
        "max_penetration_mm": health.worst_wall_depth * MM,
        "penetration_limit_mm": walls.depth_limit * MM,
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
    failures = missed_targets(metrics) if "navigation" in metrics else []
    if "tracking_error_mm" in metrics:
        checks += [
            (
                "tracking_error_mm",
                metrics["tracking_error_mm"]["desired_vs_truth"]["mean"],
                t.tracking_error_mm,
            ),
            (
                "tracking_error_deg",
                metrics["tracking_error_deg"]["desired_vs_truth"]["mean"],
                t.tracking_error_deg,
            ),
        ]
    return failures + [
        f"{name} = {value:.4g} exceeds its tolerance {limit:g}"
        for name, value, limit in checks
        if limit is not None and not value <= limit
    ]
