"""The viewer's side of a rehearsal: a navigation scenario's loop steered by the `Rehearsal`
controller (by hand, or handed to the autopilot), its targets' reached state from the tip's
truth, and the record of every tick's command for a recording — both fed by the loop's
`on_sample`, from t = 0, however few samples the viewer keeps (`keep_samples`).

`phantom_scenario` makes the navigation scenario `twin view --phantom NAME` rehearses, in
memory; `scenario_toml` writes a scenario back as TOML, which a recording holds."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from twin import tomltext
from twin.errors import TwinError
from twin.loop import Sample, SimLoop
from twin.navigation.autopilot import Autopilot
from twin.navigation.progress import ReachTracker, TargetState, target_positions
from twin.navigation.rehearsal import Mode, Rehearsal, Steering
from twin.navigation.replay import Recorder, Recording
from twin.phantoms.library import load_phantom, shipped
from twin.scenario.schema import Navigation, Scenario

MAX_FIELD = 55e-3  # T, one coil pair's most at the centre (paper III-B): the sliders' top
REHEARSAL_S = 600.0  # a phantom's rehearsal runs for up to 10 minutes of sim time
# How the rig holds the tube for each placement of a phantom (as the shipped scenarios do):
# vertical hangs the tube into it from above, every other placement is the feasibility rig.
VERTICAL_RIG = {"manipulator": "combined", "magnets": 2, "configuration": "vertical"}
FEASIBILITY_RIG = {"rig": "feasibility"}
FIELD_MT = {"vertical": 30.0}  # the autopilot's magnitude; 50 mT lifts the sagging tube
LIFTING_FIELD_MT = 50.0
# In a lumen the walls bend the tube as the model does not know: the fibre is trusted more.
FUSION = {
    "position_fbg_mm": 0.5,
    "position_model_disturbance_mm": 2.0,
    "angle_fbg_deg": 1.0,
    "angle_model_disturbance_deg": 2.0,
}


@dataclass(frozen=True)
class RehearsalView:
    """A rehearsal at one snapshot, for the panel (copied on the sim thread)."""

    mode: Mode
    steering: Steering
    target: int  # the index steered for
    targets: tuple[TargetState, ...]
    recorded: int  # ticks recorded so far


class RehearsalRun:
    """A navigation loop's rehearsal: its controller, targets and record."""

    def __init__(self, loop: SimLoop, scenario: Scenario, scenario_toml: str) -> None:
        control = scenario.control
        autopilot = loop.controller
        if not isinstance(control, Navigation) or not isinstance(autopilot, Autopilot):
            raise TwinError(f"scenario '{scenario.name}' is not steered by the autopilot")
        self.scenario = scenario
        self.scenario_toml = scenario_toml
        self.control_period = loop.control_period
        self.controller = Rehearsal(autopilot, MAX_FIELD)
        loop.controller = self.controller
        self.targets = ReachTracker(
            target_positions(autopilot.routes), control.reached_mm * 1e-3, control.reached_hold_s
        )
        self.recorder = Recorder()

    def observe(self, sample: Sample) -> None:
        """The loop's `on_sample`: every tick, on the sim thread."""
        self.targets(sample)
        self.recorder(sample)

    def reset(self) -> None:
        """With the loop's reset: the record and the targets start again."""
        self.targets.reset()
        self.recorder.reset()

    def view(self) -> RehearsalView:
        c = self.controller
        return RehearsalView(c.mode, c.steering, c.target, self.targets.states, len(self.recorder))

    def recording(self) -> Recording:
        return self.recorder.recording(self.scenario, self.scenario_toml, self.control_period)


def scenario_toml(scenario: Scenario) -> str:
    """The scenario as a TOML file holding what it was given (defaults stay implicit), which
    validates back to the same scenario."""
    return tomltext.document(scenario.model_dump(mode="json", exclude_unset=True))


def phantom_scenario(phantom: str, placement: str | None, target: str | None) -> Scenario:
    """A rehearsal of a phantom (a shipped one's name or a folder): its targets in their
    order (`target` first), at `placement` (default: horizontal, else its first)."""
    part = load_phantom(phantom)
    if placement is None:
        placement = (
            "horizontal" if "horizontal" in part.placements else next(iter(part.placements), None)
        )
    if placement is None or placement not in part.placements:
        known = ", ".join(sorted(part.placements)) or "none"
        raise TwinError(f"phantom '{part.name}' has no placement '{placement}' (it has: {known})")
    targets = list(part.targets)
    if target is not None:
        if target not in part.targets:
            known = ", ".join(targets) or "none"
            raise TwinError(f"phantom '{part.name}' has no target '{target}' (it has: {known})")
        targets = [target, *(t for t in targets if t != target)]
    source = {"name": phantom} if phantom in shipped() else {"path": str(Path(phantom).resolve())}
    rig = VERTICAL_RIG if placement == "vertical" else FEASIBILITY_RIG
    return Scenario.model_validate(
        {
            **rig,
            "name": f"rehearsal_{part.name}_{placement}",
            "description": f"rehearsal in the {part.name} phantom ({placement})",
            "fidelity": "planar",
            "duration_s": REHEARSAL_S,
            "rates": {"control_hz": 20.0},
            "control": {
                "kind": "navigation",
                "targets": targets,
                "field_mT": FIELD_MT.get(placement, LIFTING_FIELD_MT),
            },
            "stage": {"start_mm": -45.0},  # the tip rests in front of the entry
            "phantom": [{**source, "placement": placement}],
            "fusion": FUSION,
            "tip_camera": {"rate_hz": 20.0},
        }
    )
