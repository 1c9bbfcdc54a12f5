"""The rehearsal's panel: pick the phantom and the target, steer the field (θ_y, θ_z, |B|) and
the stage by sliders or keys, hand over to the autopilot and take back, save the recording;
the wall force against its limit, the targets' reached state in the scene, and live plots of
B, θ and the stage p against time (paper Fig. 9).

Degrees, mT and mm here; SI in the `Rehearsal` controller, which holds the steering: a
person's slider change (the event names a client) or key sets it there; the sliders show it
back at each refresh while it moves without them (the autopilot steers, the stage runs at a
speed) — a refresh's own update names no client and sets nothing."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from twin.errors import TwinError
from twin.navigation.autopilot import direction_angles
from twin.navigation.rehearsal import Steering
from twin.navigation.steering import LEAD_LIMIT
from twin.phantoms.library import shipped
from twin.scenario.schema import STAGE_HALF_STROKE_MM, Navigation
from twin.viewer.rehearsal import MAX_FIELD, RehearsalView, phantom_scenario
from twin.viewer.widgets import plot, plotted, set_value

if TYPE_CHECKING:
    from twin.viewer.app import Snapshot, Viewer
    from twin.viewer.controls import Controls
    from twin.viewer.session import Session

ANGLE_STEP = math.radians(2.0)
FIELD_STEP = 2e-3  # T
STAGE_STEP = 1e-3  # m
SPEED_STEP = 1e-3  # m/s
MAX_SPEED_MM_S = 10.0
PENDING = (200, 200, 200)
STEERED_FOR = (255, 150, 30)
REACHED = (40, 200, 70)
TARGET_OPACITY = 0.6
FORCE_OK, FORCE_ABOVE = "#2f8f3f", "#d9534f"
TO_AUTOPILOT = "hand over to the autopilot (P)"
TO_PERSON = "take back the steering (P)"
DEFAULT_RECORDING = "rehearsal.json"


@dataclass(frozen=True)
class Key:
    key: str  # viser's hotkey name
    label: str
    nudge: dict[str, Any]  # `Rehearsal.nudge`'s arguments; empty: special


KEYS = (
    Key("I", "field θ_y +2°", {"angles": (ANGLE_STEP, 0.0)}),
    Key("K", "field θ_y −2°", {"angles": (-ANGLE_STEP, 0.0)}),
    Key("L", "field θ_z +2°", {"angles": (0.0, ANGLE_STEP)}),
    Key("J", "field θ_z −2°", {"angles": (0.0, -ANGLE_STEP)}),
    Key("O", "field |B| +2 mT", {"field": FIELD_STEP}),
    Key("U", "field |B| −2 mT", {"field": -FIELD_STEP}),
    Key("T", "stage +1 mm (insert)", {"stage": STAGE_STEP}),
    Key("G", "stage −1 mm (retract)", {"stage": -STAGE_STEP}),
    Key("R", "stage speed +1 mm/s", {"stage_speed": SPEED_STEP}),
    Key("F", "stage speed −1 mm/s", {"stage_speed": -SPEED_STEP}),
    Key("X", "stop the stage (speed 0)", {}),
    Key("P", "hand over to the autopilot / take back", {}),
)
KEY_HELP = (
    "**keys** (click the 3D view first; not while typing in a field; W A S D Q E and the"
    " arrows move the view): "
    + " · ".join(f"**{k.key}** {k.label}" for k in KEYS)
    + ". Steering keys act while you steer, not the autopilot."
)


class RehearsalPanel:
    def __init__(self, viewer: Viewer, controls: Controls) -> None:
        self.viewer = viewer
        self.controls = controls
        server = viewer.server
        gui = server.gui
        self._generation = -1
        # what the sliders show (or were set to): the controller's steering is shown again
        # whenever it differs, as after a reset, an autopilot tick or a running stage
        self._shown: Steering | None = None
        # each target: a sphere of the reach's radius, coloured by its state, and a label
        # over everything (the phantom's wall hides the sphere)
        self._targets: list[viser.IcosphereHandle] = []
        self._labels: list[viser.LabelHandle] = []
        self._colours: list[tuple[int, int, int]] = []
        with gui.add_folder("Rehearsal") as self.folder:
            self.phantom = gui.add_dropdown("phantom", ("-",))
            self.target = gui.add_dropdown("target", ("-",))
            self.pilot = gui.add_button(TO_AUTOPILOT)
            self.mode = gui.add_markdown("")
            lead = math.degrees(LEAD_LIMIT)
            self.theta_y = _centred_slider(gui, "field θ_y (deg)", lead)
            self.theta_z = _centred_slider(gui, "field θ_z (deg)", lead)
            self.magnitude = gui.add_slider(
                "field |B| (mT)", min=0.0, max=MAX_FIELD * 1e3, step=0.5, initial_value=30.0
            )
            self.stage = _centred_slider(gui, "stage p (mm)", STAGE_HALF_STROKE_MM)
            self.speed = _centred_slider(gui, "stage speed (mm/s)", MAX_SPEED_MM_S)
            self.force = gui.add_html("")
            self.progress = gui.add_markdown("")
            gui.add_markdown(KEY_HELP)
            self.recording_path = gui.add_text("recording file", DEFAULT_RECORDING)
            self.save = gui.add_button("save recording")
            self.saved = gui.add_markdown("")
        with gui.add_folder("Rehearsal plots") as self.plots:
            self.field_plot = plot(gui, "field B (mT)", ("Bx", "By", "Bz"))
            self.angle_plot = plot(gui, "field direction θ (deg)", ("θ_y", "θ_z"))
            self.stage_plot = plot(gui, "stage p (mm)", ("p",))
            self.force_plot = plot(gui, "wall force (N)", ("force", "limit"))
        self._keys = [
            (key, gui.add_command(key.label, hotkey=key.key, description="rehearsal"))  # type: ignore[arg-type]
            for key in KEYS
        ]
        self._connect()

    # What a person does.

    def _connect(self) -> None:
        @self.phantom.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self.select_phantom(self.phantom.value)

        @self.target.on_update
        def _(event: viser.GuiEvent) -> None:
            r = self.viewer.session.rehearsal
            if event.client is not None and r is not None:
                names = r.targets.names
                if self.target.value in names:
                    self.viewer.aim_at(names.index(self.target.value))

        @self.pilot.on_click
        def _(_: viser.GuiEvent) -> None:
            self.toggle_pilot()

        @self.theta_y.on_update
        @self.theta_z.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self._steer(
                    angles=(math.radians(self.theta_y.value), math.radians(self.theta_z.value))
                )

        @self.magnitude.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self._steer(field=self.magnitude.value * 1e-3)

        @self.stage.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:  # a set point: the stage stops running
                self._steer(stage=self.stage.value * 1e-3, stage_speed=0.0)

        @self.speed.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self._steer(stage_speed=self.speed.value * 1e-3)

        @self.save.on_click
        def _(_: viser.GuiEvent) -> None:
            self.save_recording(Path(self.recording_path.value))

        for key, command in self._keys:
            command.on_trigger(self._presser(key.key))

    def _presser(self, name: str) -> Callable[[viser.CommandEvent], None]:
        def pressed(_: viser.CommandEvent) -> None:
            self.press(name)

        return pressed

    def press(self, name: str) -> None:
        """What key `name` does (the page's hotkeys land here)."""
        r = self.viewer.session.rehearsal
        if r is None:
            return
        key = next(k for k in KEYS if k.key == name)
        if key.key == "P":
            self.toggle_pilot()
        elif r.controller.mode == "manual":
            if key.key == "X":
                r.controller.steer(stage_speed=0.0)
            else:
                r.controller.nudge(**key.nudge)
            self.show_steering(r.controller.steering)

    def toggle_pilot(self) -> None:
        r = self.viewer.session.rehearsal
        if r is None:
            return
        if r.controller.mode == "manual":
            self.viewer.hand_over()
        else:
            self.viewer.take_back()
            self.show_steering(r.controller.steering)  # the autopilot's last, to go on from
        self._show_mode(r.controller.mode)

    def select_phantom(self, name: str) -> None:
        """Rehearse another phantom: its scenario, loaded as a scenario is (paused)."""
        s = self.viewer.session
        placement = s.scenario.navigated().placement if s.rehearsal is not None else None
        scenario = phantom_scenario(name, placement, None)
        self.controls.add_scenario(scenario)
        self.controls.select(scenario.name)

    def save_recording(self, path: Path) -> None:
        try:
            ticks = self.viewer.save_recording(path)
        except TwinError as error:
            self.saved.content = f"**not saved**: {error}"
            return
        period = self.viewer.session.control_period
        self.saved.content = (
            f"saved {ticks} ticks (0-{(ticks - 1) * period:.2f} s) to `{path}` — replay it"
            f" headless: `twin run --replay {path}`"
        )

    def _steer(self, **changes: Any) -> None:
        r = self.viewer.session.rehearsal
        if r is not None and r.controller.mode == "manual":
            before = r.controller.steering
            r.controller.steer(**changes)
            after = r.controller.steering
            # nothing taken (not a number, or already at its bound): show the steering back
            self._shown = after if after != before else None

    # What a person sees (the GUI thread, at GUI_HZ).

    def show_steering(self, s: Steering) -> None:
        self._shown = s
        set_value(self.theta_y, round(math.degrees(s.angles[0]), 1))
        set_value(self.theta_z, round(math.degrees(s.angles[1]), 1))
        set_value(self.magnitude, round(s.field * 1e3, 1))
        set_value(self.stage, round(s.stage * 1e3, 1))
        set_value(self.speed, round(s.stage_speed * 1e3, 1))

    def refresh(self, snap: Snapshot) -> None:
        view = snap.rehearsal
        for folder in (self.folder, self.plots):
            folder.visible = view is not None
        for _, command in self._keys:  # the keys (and the command palette) rehearse only
            if command.disabled != (view is None):
                command.disabled = view is None
        if view is None:
            self._clear_targets()
            return
        if snap.generation != self._generation:
            self._generation = snap.generation
            self._session_loaded(snap.session, view)
        manual = view.mode == "manual"
        for slider in (self.theta_y, self.theta_z, self.magnitude, self.stage, self.speed):
            slider.disabled = not manual
        if not manual or view.steering != self._shown:
            self.show_steering(view.steering)
        self._show_mode(view.mode)
        self._show_targets(view)
        limit = snap.session.scenario.contact.force_limit_N
        self.force.content = force_html(snap.truth.wall_force, limit)
        self._plot(snap, limit)

    def _session_loaded(self, session: Session, view: RehearsalView) -> None:
        scenario = session.scenario
        label = scenario.navigated().label
        self.phantom.options = tuple(dict.fromkeys((*shipped(), label)))
        set_value(self.phantom, label)
        self.target.options = tuple(t.name for t in view.targets) or ("-",)
        self.show_steering(view.steering)
        self.saved.content = ""
        self._clear_targets()
        assert isinstance(scenario.control, Navigation)
        radius = scenario.control.reached_mm * 1e-3
        server = self.viewer.server
        self._targets = [
            server.scene.add_icosphere(
                f"/targets/{k}", radius, PENDING, position=t.position, opacity=TARGET_OPACITY
            )
            for k, t in enumerate(view.targets)
        ]
        self._labels = [
            server.scene.add_label(
                f"/targets/{k}/label", target_label(t.name, PENDING), anchor="bottom-center"
            )
            for k, t in enumerate(view.targets)
        ]
        self._colours = [PENDING] * len(self._targets)

    def _clear_targets(self) -> None:
        for handle in (*self._labels, *self._targets):  # a label is a sphere's child
            handle.remove()
        self._targets, self._labels, self._colours = [], [], []

    def _show_mode(self, mode: str) -> None:
        label = TO_AUTOPILOT if mode == "manual" else TO_PERSON
        if self.pilot.label != label:
            self.pilot.label = label
        self.mode.content = (
            "**steering by hand**" if mode == "manual" else "**the autopilot steers**"
        )

    def _show_targets(self, view: RehearsalView) -> None:
        names = [t.name for t in view.targets]
        if view.target < len(names) and self.target.value != names[view.target]:
            set_value(self.target, names[view.target])
        lines = []
        for k, (t, handle) in enumerate(zip(view.targets, self._targets, strict=False)):
            colour = REACHED if t.reached else STEERED_FOR if k == view.target else PENDING
            if self._colours[k] != colour:
                handle.color = colour
                self._labels[k].text = target_label(t.name, colour)
                self._colours[k] = colour
            state = f"reached at {t.time:.2f} s" if t.time is not None else "not reached"
            closest = "—" if math.isinf(t.closest) else f"{t.closest * 1e3:.1f} mm"
            lines.append(f"target **{t.name}**: {state} (closest {closest})")
        self.progress.content = "\n\n".join(lines)

    def _plot(self, snap: Snapshot, limit: float) -> None:
        recorded = plotted(snap)
        if len(recorded) < 2:
            return
        rehearsal = snap.session.rehearsal
        assert rehearsal is not None
        rotation = rehearsal.controller.autopilot.base_rotation
        t = np.array([s.truth.time for s in recorded])
        field = np.array([s.command.field for s in recorded])
        angles = np.degrees(field_angles(field, rotation))
        stage = np.array([s.truth.stage_position for s in recorded]) * 1e3
        force = np.array([s.truth.wall_force for s in recorded])
        self.field_plot.data = (t, *(field.T * 1e3))
        self.angle_plot.data = (t, *angles.T)
        self.stage_plot.data = (t, stage)
        self.force_plot.data = (t, force, np.full_like(t, limit))


def field_angles(fields: np.ndarray, base_rotation: np.ndarray) -> np.ndarray:
    """(n, 2) (θ_y, θ_z) rad of each field's direction (0 for no field: the ramp's start)."""
    out = np.zeros((len(fields), 2))
    for k, b in enumerate(fields):
        if np.linalg.norm(b) > 0:
            out[k] = direction_angles(b, base_rotation)
    return out


def target_label(name: str, colour: tuple[int, int, int]) -> str:
    """A target's label in the scene: its name and state."""
    state = {REACHED: "✔ reached", STEERED_FOR: "▶ steered for"}.get(colour, "○")
    return f"{name} {state}"


def force_html(force: float, limit: float) -> str:
    """The wall force against its limit: red above it."""
    above = force > limit
    colour = FORCE_ABOVE if above else FORCE_OK
    note = "ABOVE the limit" if above else "within the limit"
    return (
        f'<div class="twin-wall-force" data-above="{str(above).lower()}" '
        f'style="color:{colour};font-weight:600;padding:2px 0">'
        f"wall force {force:.3f} N · limit {limit:.2f} N · {note}</div>"
    )


def _centred_slider(gui: viser.GuiApi, label: str, half: float) -> viser.GuiSliderHandle[float]:
    """A slider over ±`half`, in steps of 0.5, at 0."""
    return gui.add_slider(label, min=-half, max=half, step=0.5, initial_value=0.0)
