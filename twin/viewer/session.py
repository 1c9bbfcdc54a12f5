"""What the viewer runs: a loop built by `build_loop`, from a scenario file or, for free
steering, from a scenario made in memory whose programme is swapped for the manual controller."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.controller.manual import ManualController
from twin.controller.pi import OrientationPI
from twin.controller.programme import TrajectoryProgramme, arc_angle
from twin.design import Design, load_design
from twin.field import load_calibration, load_coils
from twin.loop import Sample, SimLoop
from twin.model.mjcf import Configuration, mount_rotation
from twin.navigation.replay import named_recording
from twin.paths import SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.schema import (
    MAX_DURATION_S,
    Navigation,
    Scenario,
    Schedule,
    Trajectory,
    load_scenario,
)
from twin.viewer.camera import release_gl_context
from twin.viewer.rehearsal import RehearsalRun, scenario_toml

FREE_STEERING = "free steering"
FREE_MANIPULATOR = "long"
FREE_CONFIGURATION: Configuration = "vertical"
FREE_FIELD_MT = 20.0  # along the tube's base axis: the straight tube, held by the field
# The paper's magnet stacks: 2 for the vertical experiments, 3 to lift the horizontal tube.
FREE_MAGNETS = {"vertical": 2, "horizontal": 3, "horizontal45": 3}
# Free steering runs until it is stopped, and the viewer never ends it (only a scenario stops
# at its end); build_loop needs a duration all the same: the schema's longest.
FREE_DURATION_S = MAX_DURATION_S
# Free steering records only its latest samples, for the plots, the trace and scrubbing: all of
# them grew the process by ~1 GB an hour. Two minutes at the control rate (2400 samples).
FREE_WINDOW_S = 120.0
DESIRED_POINTS = 200


@dataclass(frozen=True)
class Session:
    scenario: Scenario
    loop: SimLoop
    design: Design
    manual: ManualController | None  # free steering only: the field the GUI sets
    desired: np.ndarray | None  # (n, 3) the wanted tip path, when the scenario traces one
    rehearsal: RehearsalRun | None = None  # a navigation scenario: steered in the browser

    @property
    def control_period(self) -> float:
        return self.loop.control_period

    @property
    def on_sample(self) -> Callable[[Sample], None] | None:
        """What the loop's `run` tells of every tick (the rehearsal's record)."""
        return None if self.rehearsal is None else self.rehearsal.observe


def free_steering(manipulator: str, configuration: Configuration) -> Session:
    """The manual controller on the chosen tube, with no tip camera: rendered inside the
    ticks at 30 Hz of sim time, it would cost the sim most of its speed flat out (~10 ms a
    frame in software GL: 92 % in the navigation scene, `twin bench camera`); a scenario with
    `[tip_camera]` shows it."""
    axis = mount_rotation(configuration)[:, 0]
    field_mT = FREE_FIELD_MT * axis
    scenario = Scenario(
        name="free_steering",
        description="free steering from the viewer",
        manipulator=manipulator,
        configuration=configuration,
        magnets=FREE_MAGNETS[configuration],
        duration_s=FREE_DURATION_S,
        control=Schedule(kind="field", points=[[0.0, *field_mT.tolist()]]),
    )
    loop = build_loop(scenario)
    # The field map and current limits every scenario's controller gets (see build_parts).
    manual = ManualController(load_calibration(), load_coils().current_limits, field_mT * 1e-3)
    loop.controller = manual
    loop.keep_samples = free_window(scenario)
    loop.reset()  # the record is made anew, bounded
    return Session(scenario, loop, load_design(manipulator), manual, None)


def free_window(scenario: Scenario) -> int:
    """How many samples free steering keeps: FREE_WINDOW_S at the control rate."""
    return max(round(FREE_WINDOW_S * scenario.rates.control_hz), 2)


def from_scenario(
    scenario: Scenario, source: str | None = None, folder: Path = SCENARIOS
) -> Session:
    """The scenario's loop as `twin run` builds it; the building thread lets go of the tip
    camera's GL context, so that the viewer's sim thread can render with it.

    A navigation scenario is rehearsed: steered by hand or handed to the autopilot, keeping
    the latest FREE_WINDOW_S of samples (its rehearsal records every tick's command); a
    recording holds `source`, the scenario's file, or without one the scenario as TOML. A
    scenario that names a recording (relative to `folder`, its file's) replays it."""
    loop = build_loop(scenario, named_recording(scenario, folder))
    release_gl_context()
    if isinstance(scenario.control, Navigation) and scenario.control.replay is None:
        rehearsal = RehearsalRun(loop, scenario, source or scenario_toml(scenario))
        loop.keep_samples = free_window(scenario)
        loop.reset()  # the record is made anew, bounded
        return Session(scenario, loop, load_design(scenario.manipulator), None, None, rehearsal)
    programme = loop.controller
    desired = None
    if isinstance(programme, TrajectoryProgramme):
        assert isinstance(scenario.control, Trajectory)  # the only control it is built for
        period = scenario.control.period_s
        times = programme.settle + np.linspace(0, period, DESIRED_POINTS)
        desired = np.array([desired_tip(programme, t) for t in times])
    elif isinstance(programme, OrientationPI):
        desired = programme.targets.positions  # one period of the planned tip positions
    return Session(scenario, loop, load_design(scenario.manipulator), None, desired)


def desired_tip(programme: TrajectoryProgramme, t: float) -> np.ndarray:
    """Where the programme wants the tip: the end of its constant-curvature arc (the straight
    tube's tip is the workspace centre, so the base is L back along the axis)."""
    lateral = programme.lateral @ programme.path(max(t - programme.settle, 0.0))
    L = programme.length
    phi = arc_angle(float(np.linalg.norm(lateral)), L)
    axial = L * math.sin(phi) / phi if phi > 0 else L
    return (axial - L) * programme.axis + lateral


def shipped_scenarios() -> dict[str, Scenario]:
    """The scenarios in scenarios/, by name, for the viewer's scenario list."""
    loaded = (load_scenario(path) for path in sorted(SCENARIOS.glob("*.toml")))
    return {scenario.name: scenario for scenario in loaded}
