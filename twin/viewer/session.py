"""What the viewer runs: a loop built by `build_loop`, from a scenario file or, for free
steering, from a scenario made in memory whose programme is swapped for the manual controller."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.controller.manual import ManualController
from twin.controller.pi import OrientationPI
from twin.controller.programme import TrajectoryProgramme, arc_angle
from twin.design import Design, load_design
from twin.loop import SimLoop
from twin.model.mjcf import Configuration, mount_rotation
from twin.paths import SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.schema import Scenario, Schedule, load_scenario

FREE_STEERING = "free steering"
FREE_MANIPULATOR = "long"
FREE_CONFIGURATION: Configuration = "vertical"
FREE_FIELD_MT = 20.0  # along the tube's base axis: the straight tube, held by the field
# The paper's magnet stacks: 2 for the vertical experiments, 3 to lift the horizontal tube.
FREE_MAGNETS = {"vertical": 2, "horizontal": 3, "horizontal45": 3}
FREE_DURATION_S = 1e9  # free steering runs until it is stopped; build_loop needs a duration
DESIRED_POINTS = 200


@dataclass(frozen=True)
class Session:
    scenario: Scenario
    loop: SimLoop
    design: Design
    manual: ManualController | None  # free steering only: the field the GUI sets
    desired: np.ndarray | None  # (n, 3) the wanted tip path, when the scenario traces one

    @property
    def control_period(self) -> float:
        return 1.0 / self.scenario.rates.control_hz


def free_steering(manipulator: str, configuration: Configuration) -> Session:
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
    programme = loop.controller  # the FieldSchedule build_loop made: its map and limits
    manual = ManualController(programme.field_model, programme.limits, field_mT * 1e-3)
    loop.controller = manual
    return Session(scenario, loop, load_design(manipulator), manual, None)


def from_scenario(scenario: Scenario) -> Session:
    loop = build_loop(scenario)
    programme = loop.controller
    desired = None
    if isinstance(programme, TrajectoryProgramme):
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
