"""Closed loop (paper IV-B): fusion beats its sources, PI tracks, trouble is reported."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.paths import SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.schema import load_scenario

CLOSED = sorted(SCENARIOS.glob("closed_*.toml"))


def test_there_are_rig_like_scenarios_at_both_rates() -> None:
    rates = {load_scenario(p).rates.control_hz for p in CLOSED}
    shapes = {load_scenario(p).control.shape for p in CLOSED}
    assert 6.5 in rates and max(rates) >= 100 and shapes == {"square", "line"}


@pytest.mark.parametrize("path", CLOSED, ids=[p.stem for p in CLOSED])
def test_fusion_beats_both_of_its_sources(all_runs: Path, path: Path) -> None:
    metrics = json.loads((all_runs / path.stem / "metrics.json").read_text())
    error = {k: v["mean"] for k, v in metrics["estimate_error_mm"].items()}
    assert error["fusion"] < error["model"] and error["fusion"] < error["fbg"], error
    for plot in ("closed_loop.png", "tip_paths.png"):
        assert (all_runs / path.stem / plot).stat().st_size > 10_000


@pytest.mark.parametrize("path", CLOSED[:1], ids=[p.stem for p in CLOSED[:1]])
def test_the_headline_errors_recompute_from_the_time_series(all_runs: Path, path: Path) -> None:
    """timeseries.csv holds what the metrics are made of: every estimate's tip, the target,
    and which ticks the metrics count (the settling hold is not)."""
    metrics = json.loads((all_runs / path.stem / "metrics.json").read_text())
    with (all_runs / path.stem / "timeseries.csv").open() as handle:
        rows = [r for r in csv.DictReader(handle) if r["analysed"] == "1"]
    assert len(rows) == metrics["samples"] < metrics["health"]["samples"]

    def tip(who: str) -> np.ndarray:
        return np.array([[float(r[f"{who}_tip_{a}_mm"]) for a in "xyz"] for r in rows])

    def mean_gap(a: np.ndarray, b: np.ndarray) -> float:
        gap = np.linalg.norm(a - b, axis=1)
        return float(gap[np.isfinite(gap)].mean())

    track, est = metrics["tracking_error_mm"], metrics["estimate_error_mm"]
    assert mean_gap(tip("desired"), tip("estimate")) == pytest.approx(
        track["desired_vs_estimate"]["mean"], abs=1e-3
    )
    assert mean_gap(tip("desired"), tip("plant")) == pytest.approx(
        track["desired_vs_truth"]["mean"], abs=1e-3
    )
    for who in ("model", "fbg"):
        assert mean_gap(tip(who), tip("plant")) == pytest.approx(est[who]["mean"], abs=1e-3)


def without_mismatch(path: Path, tmp_path: Path) -> Path:
    """The shipped scenario with its [mismatch] and [sensors] sections dropped: an exact
    plant, a 1 pm fibre, and no tolerances."""
    text = path.read_text()
    for section in ("mismatch", "sensors", "paper"):
        text = re.sub(rf"\n\[{section}\][^\[]*", "\n", text)
    out = tmp_path / path.name
    out.write_text(text)
    return out


@pytest.mark.parametrize(("shape", "limit_mm"), [("line", 1.0), ("square", 2.0)])
def test_pi_tracks_at_100_hz_without_mismatch(tmp_path: Path, shape: str, limit_mm: float) -> None:
    path = without_mismatch(SCENARIOS / f"closed_{shape}_rig_100Hz.toml", tmp_path)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "twin.cli",
            "run",
            str(path),
            "--out",
            str(tmp_path),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    metrics = json.loads((tmp_path / path.stem / "metrics.json").read_text())
    assert metrics["tracking_error_mm"]["desired_vs_truth"]["mean"] <= limit_mm
    assert metrics["health"]["ok"]


def short_closed_loop(tmp_path: Path, extra: str) -> Path:
    path = without_mismatch(SCENARIOS / "closed_line_rig_100Hz.toml", tmp_path)
    text = path.read_text().replace("duration_s = 45", "duration_s = 8")
    path.write_text(text + "\n" + extra)
    return path


def test_a_saturating_request_is_reported_and_the_run_goes_on(tmp_path: Path) -> None:
    path = short_closed_loop(tmp_path, "")
    path.write_text(
        path.read_text().replace(
            "settle_s = 5", "settle_s = 5\nmax_field_mT = 8\nhold_field_mT = 4"
        )
    )
    loop = build_loop(load_scenario(path))
    assert loop.run(8.0)
    health = loop.health.as_dict()
    assert health["saturated_fraction"] > 0.2 and not health["stopped_early"]
    assert any(s.command.saturated for s in loop.samples)
    # a run that did not get the field it asked for is not a healthy one
    assert not health["ok"] and any(p.startswith("saturated on ") for p in health["problems"])


def test_a_sensor_dropout_is_reported_and_bridged_by_the_model(tmp_path: Path) -> None:
    path = short_closed_loop(tmp_path, "[sensors]\nfbg_dropouts_s = [[6, 7]]\n")
    loop = build_loop(load_scenario(path))
    assert loop.run(8.0)
    assert loop.health.as_dict()["dropout_fraction"]["fbg"] == pytest.approx(1 / 8, abs=0.01)
    during = [s for s in loop.samples if 6 <= s.truth.time < 7]
    assert all("fbg" not in s.estimate.sources and s.estimate.finite for s in during)
    error = max(np.linalg.norm(s.estimate.tip_position - s.truth.tip_position) for s in during)
    assert error < 2e-3  # the model's increments carry the estimate through the gap


@pytest.mark.parametrize("on_divergence", ["stop", "continue"])
def test_a_diverging_filter_stops_or_restarts_as_declared(
    tmp_path: Path, on_divergence: str
) -> None:
    path = short_closed_loop(tmp_path, f'[fusion]\non_divergence = "{on_divergence}"\n')
    loop = build_loop(load_scenario(path))

    def poison(sample) -> None:
        if abs(sample.truth.time - 6.0) < 1e-9:
            loop.estimator.position.filter.P[:] = np.inf  # a non-finite covariance

    finished = loop.run(8.0, on_sample=poison)
    health = loop.health.as_dict()
    assert health["diverged_fraction"] > 0
    if on_divergence == "stop":
        assert not health["ok"]
        assert not finished and "diverged at t = 6.0" in health["stopped_early"]
        assert loop.samples[-1].truth.time == pytest.approx(6.0)
    else:
        assert finished and loop.samples[-1].truth.time > 7.9
        assert all(s.estimate.finite for s in loop.samples)


def test_a_believed_base_tilt_is_the_frame_of_the_fibre_the_fusion_and_the_controller() -> None:
    """`[model] base_tilt_deg` (what `twin calibrate` fits) tilts the model's base; the fibre's
    reconstruction, the fusion's angles and the PI's targets then share that frame. With the
    plant's own 0.5° believed, a perfect fibre's tip is nearer the truth than with none."""
    shipped = load_scenario(SCENARIOS / "closed_line_rig_100Hz.toml")
    perfect = shipped.sensors.model_copy(
        update={
            "vision": "ideal",
            "fbg_noise_pm": 0.0,
            "fbg_twist_deg": 0.0,
            "fbg_twist_rate_deg_per_mm": 0.0,
            "fbg_curvature_transfer": 1.0,
            "temperature_drift_K_per_s": 0.0,
            "calibrate_fbg": False,
        }
    )
    errors = {}
    for tilt in (0.0, shipped.mismatch.base_tilt_deg):
        model = shipped.model.model_copy(update={"base_tilt_deg": tilt})
        loop = build_loop(shipped.model_copy(update={"sensors": perfect, "model": model}))
        believed = loop.estimator.model.model.kin.base_rotation
        assert np.array_equal(loop.estimator.reconstruction.base_rotation, believed)
        assert np.array_equal(loop.estimator.base_rotation, believed)
        assert np.array_equal(loop.controller.base_rotation, believed)
        loop.run(0.3)
        last = loop.samples[-1]
        fbg = last.estimate.sources["fbg"].tip_position
        errors[tilt] = np.linalg.norm(fbg - last.truth.tip_position)
    # measured: 0.48 mm believing the tilt, 0.54 mm not (the rest is the fibre's 4 gratings)
    assert errors[shipped.mismatch.base_tilt_deg] < errors[0.0] - 30e-6, errors
