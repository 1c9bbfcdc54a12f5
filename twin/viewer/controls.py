"""The GUI panel and the field gizmo: what a person sets, and the status and plots they read.

SI inside; the panel speaks mm, degrees, mT and A. GUI state is shared by every browser tab
(viser's server-level GUI), so all tabs steer the same sim.

Callbacks distinguish a person's change (the event names a client) from the server's own
updates of the same widgets (no client): only a person's change of a dropdown rebuilds the
loop. The gizmo sets the sliders, and a slider change turns the gizmo unless the gizmo's own
callback made it, so a drag is never fought by its own echo.
"""

from __future__ import annotations

import math
import threading
from typing import TYPE_CHECKING, Any

import numpy as np
import viser
import viser.transforms as vtf

from twin.model.assets import SHIPPED_DESIGNS
from twin.model.mjcf import Configuration, mount_rotation
from twin.plant.plant import ON_STOP
from twin.scenario.metrics import errors
from twin.scenario.schema import Scenario
from twin.sensors.camera import TIP_CAMERA
from twin.viewer import geometry as g
from twin.viewer.affinity import threads_on_every_cpu
from twin.viewer.camera import tip_camera
from twin.viewer.rehearsal_panel import RehearsalPanel
from twin.viewer.session import (
    FREE_FIELD_MT,
    FREE_STEERING,
    Session,
    free_steering,
    from_scenario,
)
from twin.viewer.widgets import in_range, plot, plotted, set_value

if TYPE_CHECKING:
    from twin.viewer.app import Snapshot, Viewer

SPEEDS: dict[str, float | None] = {"0.25×": 0.25, "1×": 1.0, "4×": 4.0, "max": None}
CONFIGURATION_LABELS: dict[str, Configuration] = {
    "vertical": "vertical",
    "horizontal": "horizontal",
    "horizontal 45°": "horizontal45",
}
MAX_FIELD_MT = 55.0  # one pair's most at the centre (paper III-B)
HANDLE_POSITION = (0.05, 0.035, -0.03)  # low and right in the first view, clear of the tube
HANDLE_SCALE = 0.03
TIP_CAMERA_SIZE = (120, 160)  # the placeholder's, until a tip camera's first frame
NO_TIP_CAMERA = (
    "no tip camera in this session: a scenario with [tip_camera] shows its live image here"
    " (free steering has none: its render would cost the sim most of its speed flat out)"
)
NO_METRICS = "Run a scenario to its end to see its metrics."
LEGEND = "\n\n".join(
    [
        "**tube**: grey, amber at 70 % of a flexure's stop, red on it; magnets dark red",
        "**blue sheath**: the quasi-static model's shape",
        "**black line**: the FBG fibre's shape · **yellow line**: the fused shape (closed"
        " loop); each hides inside the tube where it agrees with it to ~1 mm",
        "**magenta**: the tip's trace · **orange**: the desired path · **cyan**: B at the tip",
        "**the rest** (mount, stage, phantoms) is the compiled model's own geoms; what"
        " collides (a phantom's hulls, the tube's pale blue capsules, one for two links)"
        " shows with *show colliders*",
    ]
)


def field_rotation(configuration: Configuration, tilt: float, azimuth: float) -> np.ndarray:
    """World rotation whose x axis is the field: tilted `tilt` rad off the tube's base axis,
    towards `azimuth` rad about it from the base frame's y (R_base · Rx(azimuth) · Rz(tilt))."""
    rx = vtf.SO3.from_x_radians(azimuth).as_matrix()
    rz = vtf.SO3.from_z_radians(tilt).as_matrix()
    return mount_rotation(configuration) @ rx @ rz


def field_angles(configuration: Configuration, direction: np.ndarray) -> tuple[float, float]:
    """(tilt, azimuth) in rad of a world direction, inverse of `field_rotation`'s x axis."""
    d = mount_rotation(configuration).T @ direction
    return math.acos(float(np.clip(d[0], -1.0, 1.0))), math.atan2(d[2], d[1])


class Controls:
    def __init__(self, viewer: Viewer, scenarios: dict[str, Scenario]) -> None:
        session = viewer.session
        self.viewer = viewer
        self.scenarios = dict(scenarios)
        if session.manual is None:  # the loaded scenario is in the list, whatever it holds
            self.scenarios[session.scenario.name] = session.scenario
        self._in_handle_callback = threading.local()
        gui = viewer.server.gui
        manipulators = tuple(dict.fromkeys((*SHIPPED_DESIGNS, session.scenario.manipulator)))
        with gui.add_folder("Simulation"):
            self.scenario = gui.add_dropdown(
                "scenario",
                (FREE_STEERING, *self.scenarios),
                initial_value=FREE_STEERING
                if session.manual is not None
                else session.scenario.name,
            )
            self.manipulator = gui.add_dropdown(
                "manipulator", manipulators, initial_value=session.scenario.manipulator
            )
            self.configuration = gui.add_dropdown(
                "configuration",
                tuple(CONFIGURATION_LABELS),
                initial_value=_label(session.scenario.configuration),
            )
            self.run = gui.add_button_group("run", ("play", "pause", "step", "reset"))
            self.speed = gui.add_dropdown(
                "speed", tuple(SPEEDS), initial_value=_speed_label(viewer.speed)
            )
            self.sample = gui.add_slider("recorded sample", min=0, max=1, step=1, initial_value=0)
            self.colliders = gui.add_checkbox("show colliders", initial_value=False)
        # A navigation scenario's (hidden otherwise), high in the panel: it is what a person
        # rehearsing works with.
        self.rehearsal = RehearsalPanel(viewer, self)
        with gui.add_folder("Field at the tip") as self.field_folder:
            self.tilt = gui.add_slider(
                "tilt off base axis (deg)", min=0.0, max=180.0, step=0.5, initial_value=0.0
            )
            self.azimuth = gui.add_slider(
                "azimuth about it (deg)", min=-180.0, max=180.0, step=0.5, initial_value=0.0
            )
            self.magnitude = gui.add_slider(
                "magnitude (mT)", min=0.0, max=MAX_FIELD_MT, step=0.5, initial_value=FREE_FIELD_MT
            )
            # each field slider's last value in range, by label: what a bad entry falls back to
            self._taken = {s.label: s.value for s in (self.tilt, self.azimuth, self.magnitude)}
        with gui.add_folder("Status"):
            self.status = gui.add_markdown("")
        with gui.add_folder("Legend", expand_by_default=False):
            gui.add_markdown(LEGEND)
        with gui.add_folder("Metrics"):
            self.metrics = gui.add_markdown(NO_METRICS)
        with gui.add_folder("Plots"):
            self.tip_plot = plot(gui, "tip position (mm)", ("x", "y", "z"))
            self.error_plot = plot(
                gui, "plant − model error (mm)", ("tip x", "tip y", "tip z", "shape Δd")
            )
            self.current_plot = plot(gui, "coil currents (A)", ("I1", "I2", "I3"))
        with gui.add_folder("Tip camera"):
            # Replaced with each new frame by the sim thread's drawing (`Viewer._show_frame`).
            self.tip_camera = gui.add_image(
                np.full((*TIP_CAMERA_SIZE, 3), 40, np.uint8),
                label=camera_label(session),
                format="jpeg",
            )
        self.handle = viewer.server.scene.add_transform_controls(
            "/field_handle",
            scale=HANDLE_SCALE,
            disable_axes=True,
            disable_sliders=True,
            position=HANDLE_POSITION,
            wxyz=self._handle_wxyz(),
        )
        viewer.server.scene.add_mesh_simple(
            "/field_handle/arrow",
            *g.arrow(HANDLE_SCALE, 1e-3, 6e-3, 2.5e-3),
            color=(40, 200, 230),
        )
        self._connect()

    def add_scenario(self, scenario: Scenario) -> None:
        """A scenario made here (a phantom's rehearsal) joins the scenario list."""
        self.scenarios[scenario.name] = scenario
        self.scenario.options = (FREE_STEERING, *self.scenarios)

    def wanted_field(self, configuration: Configuration) -> np.ndarray:
        """The field (T) the sliders ask for in the given configuration's base frame."""
        return self._field_rotation(configuration)[:, 0] * self._value(self.magnitude) * 1e-3

    def _value(self, slider: viser.GuiSliderHandle[float]) -> float:
        """What the slider last held in range (its box may hold a value being typed)."""
        return self._taken[slider.label]

    def _field_rotation(self, configuration: Configuration) -> np.ndarray:
        tilt, azimuth = self._value(self.tilt), self._value(self.azimuth)
        return field_rotation(configuration, math.radians(tilt), math.radians(azimuth))

    def _configuration(self) -> Configuration:
        return CONFIGURATION_LABELS[self.configuration.value]

    def _handle_wxyz(self) -> np.ndarray:
        return vtf.SO3.from_matrix(self._field_rotation(self._configuration())).wxyz

    def _connect(self) -> None:
        viewer = self.viewer

        @self.scenario.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self.select(self.scenario.value)

        @self.manipulator.on_update
        @self.configuration.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self.select(FREE_STEERING)

        @self.run.on_click
        def _(event: viser.GuiEvent) -> None:
            {
                "play": viewer.play,
                "pause": viewer.pause,
                "step": viewer.step,
                "reset": viewer.reset,
            }[event.target.value]()

        @self.speed.on_update
        def _(_: viser.GuiEvent) -> None:
            viewer.set_speed(SPEEDS[self.speed.value])

        @self.sample.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                viewer.scrub(int(self.sample.value))

        @self.colliders.on_update
        def _(_: viser.GuiEvent) -> None:
            viewer.show_colliders(self.colliders.value)

        @self.tilt.on_update
        @self.azimuth.on_update
        @self.magnitude.on_update
        def _(event: viser.GuiEvent) -> None:
            slider = event.target
            value = in_range(slider, self._taken[slider.label])
            if value != slider.value:  # shown back in range; that update comes here again
                set_value(slider, value)
                return
            self._taken[slider.label] = value
            viewer.set_field(self.wanted_field(self._configuration()))
            if not getattr(self._in_handle_callback, "active", False):
                self.handle.wxyz = self._handle_wxyz()

        @self.handle.on_update
        def _(_: viser.TransformControlsEvent) -> None:
            direction = vtf.SO3(np.asarray(self.handle.wxyz)).as_matrix()[:, 0]
            tilt, azimuth = field_angles(self._configuration(), direction)
            self._in_handle_callback.active = True
            try:
                set_value(self.tilt, round(math.degrees(tilt) * 2) / 2)
                set_value(self.azimuth, round(math.degrees(azimuth) * 2) / 2)
            finally:
                self._in_handle_callback.active = False

    def select(self, name: str) -> None:
        """What the scenario list (or the tube's dropdowns, for free steering) asks for: a
        scenario, loaded paused for play; free steering, rebuilt with the chosen manipulator
        and configuration and the sliders' field, and running."""
        set_value(self.scenario, name)
        if name != FREE_STEERING:
            scenario = self.scenarios[name]
            self.scenario.disabled = True  # building takes seconds (closed loop: calibration)
            try:
                with threads_on_every_cpu():  # software GL's threads, if it starts them now
                    session = from_scenario(scenario)
            finally:
                self.scenario.disabled = False
            set_value(self.manipulator, scenario.manipulator)
            set_value(self.configuration, _label(scenario.configuration))
            self.viewer.load(session, running=False)
            return
        configuration = self._configuration()
        session = free_steering(self.manipulator.value, configuration)
        assert session.manual is not None
        session.manual.wanted = self.wanted_field(configuration)
        self.handle.wxyz = self._handle_wxyz()  # the same field, in the new base frame
        self.viewer.load(session, running=True)

    def refresh(self, snap: Snapshot) -> None:
        """Status, metrics, scrubber and plots from one snapshot (the GUI thread, at GUI_HZ)."""
        self.rehearsal.refresh(snap)
        self.field_folder.visible = snap.rehearsal is None  # a rehearsal steers in its own
        free = snap.session.manual is not None
        for slider in (self.tilt, self.azimuth, self.magnitude):
            slider.disabled = not free
        self.handle.visible = free
        label = camera_label(snap.session)
        if self.tip_camera.label != label:
            self.tip_camera.label = label
        self.status.content = status_text(snap)
        self.metrics.content = metrics_text(snap.metrics) if snap.metrics else NO_METRICS
        self.sample.max = max(snap.count - 1, 1)
        if not snap.scrubbed:
            set_value(self.sample, max(snap.count - 1, 0))
        recorded = plotted(snap)  # free steering: of its window of the record
        if len(recorded) < 2:
            return
        t = np.array([s.truth.time for s in recorded])
        tip = np.array([s.truth.tip_position for s in recorded]) * 1e3
        currents = np.array([s.command.currents for s in recorded])
        tip_error, shape_error = errors(recorded, snap.session.scenario)
        self.tip_plot.data = (t, *tip.T)
        self.error_plot.data = (t, *(tip_error.T * 1e3), shape_error * 1e3)
        self.current_plot.data = (t, *currents.T)


def camera_label(session: Session) -> str:
    """What the tip camera's image is: the camera's size and rate, or why there is none."""
    camera = tip_camera(session.loop)
    if camera is None:
        return NO_TIP_CAMERA
    rate = session.loop.rates[TIP_CAMERA.name]
    return f"tip camera: {camera.config.width}×{camera.config.height} px at {rate:.3g} Hz"


def status_text(snap: Snapshot) -> str:
    if snap.stopped:
        state = f"**stopped: {snap.stopped}** — reset"
    elif snap.finished:
        state = "**finished**"
    elif snap.scrubbed:
        state = f"**scrubbing** sample {snap.count - 1}"
    else:
        state = "**running**" if snap.running else "**paused**"
    truth, health = snap.truth, snap.health
    ratio = np.abs(truth.primary_angles) / snap.session.loop.plant.chain.flexures[0].limit
    wanted = 1e3 * np.linalg.norm(snap.command.field) if snap.command else 0.0
    at_tip = 1e3 * np.linalg.norm(truth.field_at_tip)
    saturated = "yes" if snap.command is not None and snap.command.saturated else "no"
    warnings = ", ".join(f"{k} ×{v}" for k, v in health["mujoco_warnings"].items()) or "none"
    converged = snap.estimate is None or snap.estimate.converged
    return "\n\n".join(
        [
            f"{state} · sim time {truth.time:.2f} s · real-time factor {snap.real_time_factor:.2f}",
            f"field wanted {wanted:.1f} mT, at the tip {at_tip:.1f} mT · saturated: {saturated}"
            f" ({100 * health['saturated_fraction']:.0f} % of ticks)",
            f"flexures on their stops: {int(np.count_nonzero(ratio >= ON_STOP))} of {len(ratio)}"
            f" (worst {100 * truth.stop_ratio:.0f} % of θ_max)",
            f"MuJoCo warnings: {warnings} · model {'converged' if converged else 'NOT converged'}",
        ]
    )


def metrics_text(metrics: dict[str, Any]) -> str:
    tip = metrics["tip_error_mm"]
    shape = metrics["shape_error_mm"]
    lines = [
        f"**{metrics['scenario']}** · {metrics['samples']} samples",
        "plant − model tip error (mm): "
        + ", ".join(f"{a} {tip[a]['mean']:.3f} ± {tip[a]['std']:.3f}" for a in "xyz"),
        f"shape error Δd (mm): {shape['mean']:.3f} ± {shape['std']:.3f}",
    ]
    if "tracking_error_mm" in metrics:  # closed loop
        tracking = metrics["tracking_error_mm"]["desired_vs_truth"]
        lines.append(f"tracking error (mm): {tracking['mean']:.2f} ± {tracking['std']:.2f}")
    lines.append(f"health ok: {metrics['health']['ok']}")
    return "\n\n".join(lines)


def _speed_label(speed: float | None) -> str:
    return next(k for k, v in SPEEDS.items() if v == speed)


def _label(configuration: Configuration) -> str:
    return next(k for k, v in CONFIGURATION_LABELS.items() if v == configuration)
