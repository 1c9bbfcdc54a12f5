"""Run scenarios headless and write their outputs atomically (a failed run leaves nothing)."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

from twin import atomic
from twin.errors import TwinError
from twin.loop import Sample, SimLoop
from twin.navigation.figures import plot_field_and_stage, plot_path_3d, strip_instants
from twin.navigation.metrics import scenario_routes
from twin.navigation.replay import load_recording, named_recording
from twin.scenario.build import build_loop
from twin.scenario.camera_outputs import (
    VideoRecorder,
    default_instants,
    strip_frames,
    strip_png,
)
from twin.scenario.metrics import compute_metrics, tolerance_failures
from twin.scenario.outputs import (
    plot_closed_loop,
    plot_shape,
    plot_tip,
    plot_tip_paths,
    write_metrics,
    write_report,
    write_timeseries,
)
from twin.scenario.schema import Scenario, load_scenario
from twin.sensors.camera import TIP_CAMERA


@dataclass
class Prepared:
    path: Path
    scenario: Scenario
    loop: SimLoop
    replaying: Path | None = None  # the recording that steers it, if one does


@dataclass(frozen=True)
class Result:
    scenario: Scenario
    metrics: dict[str, Any]
    failures: list[str]
    folder: Path


def prepare(path: Path, replay: bool = False) -> Prepared:
    """Load, validate and build: every error a scenario can have is raised here, before any
    run. With `replay`, `path` is a recording: its scenario, steered by its commands."""
    recording = load_recording(path) if replay else None
    if recording is not None:
        scenario = recording.scenario(path)
    else:
        scenario = load_scenario(path)
        check_hold_fits(scenario, path)
        recording = named_recording(scenario, path.parent)
    if recording is not None:  # a rehearsal stopped early replays as long as it was recorded
        scenario = scenario.model_copy(
            update={"duration_s": min(scenario.duration_s, recording.duration)}
        )
    try:
        source = recording.source if recording is not None else None
        return Prepared(path, scenario, build_loop(scenario, recording), source)
    except TwinError as error:  # what only the built parts can check: name the file too
        raise TwinError(f"{path}: {error}") from None


def check_hold_fits(scenario: Scenario, path: Path) -> None:
    """A headless run judged by its targets must be able to reach one. (A dm_env episode
    may be shorter than the hold: its task ends on the time limit instead.)"""
    hold = getattr(scenario.control, "reached_hold_s", 0.0)
    if hold > scenario.duration_s:
        raise TwinError(
            f"{path}: control.reached_hold_s ({hold:g} s) is longer than the run "
            f"({scenario.duration_s:g} s): no target could count as reached"
        )


def run_prepared(p: Prepared, out: Path, progress: bool) -> Result:
    s = p.scenario
    with atomic.directory(out / s.name) as folder, contextlib.ExitStack() as stack:
        observers: list[Callable[[Sample], None]] = []
        if s.tip_camera is not None and s.tip_camera.video:
            fps = p.loop.rates["tip_camera"]
            video = stack.enter_context(VideoRecorder(folder / "tip_camera.mp4", fps))
            p.loop.watch(TIP_CAMERA, video)
        if progress:
            ticks = math.ceil(s.duration_s / p.loop.control_period)
            bar = stack.enter_context(typer.progressbar(length=ticks, label=s.name, file=None))
            observers.append(lambda _: bar.update(1))

        def observe(sample: Sample) -> None:
            for see in observers:
                see(sample)

        p.loop.run(s.duration_s, on_sample=observe)
        stack.close()  # the video is complete before anything reads the folder
        metrics = compute_metrics(p.loop.samples, p.loop.health, s)
        if "navigation" in metrics:
            replaying = p.replaying
            metrics["navigation"]["driver"] = f"replay of {replaying}" if replaying else "autopilot"
        failures = tolerance_failures(metrics, s)
        metrics["tolerance_failures"] = failures
        write_metrics(folder / "metrics.json", metrics)
        write_timeseries(folder / "timeseries.csv", p.loop.samples, s)
        if s.outputs.plots:
            plot_tip(folder / "tip.png", p.loop.samples, s)
            plot_shape(folder / "shape.png", p.loop.samples)
            if "tracking_error_mm" in metrics:
                plot_closed_loop(folder / "closed_loop.png", p.loop.samples, s)
                plot_tip_paths(folder / "tip_paths.png", p.loop.samples, s)
            if "navigation" in metrics:
                plot_field_and_stage(folder / "navigation.png", p.loop.samples, s)
                part = s.navigated().part()
                lumen = part.world(part.phantom.centreline)
                plot_path_3d(folder / "path_3d.png", p.loop.samples, scenario_routes(s), lumen)
        if s.tip_camera is not None and p.loop.samples:
            instants = default_instants(s.tip_camera, s.duration_s)
            if "navigation" in metrics and not s.tip_camera.strip_at_s:
                # as Fig. 9, the views on the way and at each target (the end of a branch
                # opens onto nothing the LED lights: a view there alone is black)
                instants = sorted({*instants, *strip_instants(metrics)})
            frames = strip_frames(s.tip_camera, p.loop.plant.model, p.loop.samples, instants)
            (folder / "tip_camera_strip.png").write_bytes(strip_png(frames))
        write_report(folder / "report.md", metrics, s, failures)
    return Result(s, metrics, failures, out / s.name)
