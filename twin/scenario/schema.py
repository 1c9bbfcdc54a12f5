"""The scenario file format (TOML), validated strictly on load.

Units are in the key names (mm, mT, deg, s, Hz, A) because people write these files; each
section converts its own values to SI beside the keys. Strict means: unknown keys, strings or
booleans where numbers belong, NaN or infinity anywhere, values outside physical bounds and
sections the scenario's kind does not use are all refused with the key's name. What can only
be checked against the coils and the tube (fields the coils can make, paths inside the
workspace) is checked when the scenario is built, before anything runs.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy.spatial.transform import Rotation

from twin.controller.programme import Path as TipPath
from twin.controller.programme import line_path, square_path
from twin.datafile import load_data
from twin.design import Design
from twin.errors import NAME_PATTERN, TwinError
from twin.estimator.fusion import Noise
from twin.model.mjcf import STAGE_STROKE
from twin.plant import StageDrive
from twin.scenario.model import ModelParameters
from twin.sensors import FbgConfig, RenderedStereo, RenderedStereoConfig, VisionConfig
from twin.sensors.camera import TipCamera, TipCameraConfig

if TYPE_CHECKING:
    from twin.model.chain import Chain
    from twin.navigation.autopilot import AutopilotSettings
    from twin.phantoms.part import PhantomPart

MAX_DURATION_S = 24 * 3600.0
STAGE_HALF_STROKE_MM = STAGE_STROKE / 2 * 1e3
Positive = Annotated[float, Field(gt=0)]
Scale = Annotated[float, Field(gt=0, le=10)]
Rate = Annotated[float, Field(gt=0, le=10_000)]  # the physics rate bounds it on build
Gain = Annotated[float, Field(ge=0, le=1)]  # N·m/(rad·s) or N·m/(rad·s²): 1 is absurd already
Field_mT = Annotated[float, Field(gt=0, le=1000)]  # the coils bound it on build
Length_mm = Annotated[float, Field(ge=-1000, le=1000)]
Seconds = Annotated[float, Field(ge=0, le=MAX_DURATION_S)]
# A seating error of the magnet stack along the tube (+ beyond the tip); more is a redesign
MagnetOffset_mm = Annotated[float, Field(ge=-5, le=5)]
Tilt_deg = Annotated[float, Field(ge=-90, le=90)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class _TipPath(_Strict):
    """A path of lateral tip offsets in the plane across the tube's base axis (y, z)."""

    shape: Literal["square", "line"]
    # lines only: the line's direction in the base frame's (y, z), from y towards z
    line_angle_deg: Annotated[float, Field(ge=-90, le=90)] = 0.0
    amplitude_mm: Annotated[float, Field(gt=0, le=100)]
    period_s: Annotated[float, Field(gt=0, le=MAX_DURATION_S)]
    settle_s: Seconds = 3.0  # hold the first point before tracing

    def path(self) -> TipPath:
        amplitude = self.amplitude_mm * 1e-3
        if self.shape == "square":
            return square_path(amplitude, self.period_s)
        return line_path(amplitude, self.period_s, math.radians(self.line_angle_deg))

    def centre(self) -> np.ndarray:
        return np.zeros(2)

    def extremes(self) -> np.ndarray:
        """(k, 2) m: the points of the path farthest out (its corners or ends), with its centre."""
        d = self.amplitude_mm * 1e-3
        if self.shape == "square":
            corners = d * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)
        else:
            angle = math.radians(self.line_angle_deg)
            corners = d * np.array([[math.cos(angle), math.sin(angle)]]) * [[1], [-1]]
        return corners + self.centre()


class Trajectory(_TipPath):
    """Open loop: a tip trajectory traced by pointing a field of constant magnitude B_max
    along the wanted tip direction."""

    kind: Literal["trajectory"]
    B_max_mT: Field_mT


class Schedule(_Strict):
    """Open loop: an explicit schedule, linearly interpolated; rows are [t_s, x, y, z]."""

    kind: Literal["field", "currents"]  # field rows in mT at the tip, current rows in A
    points: Annotated[
        list[
            Annotated[
                list[Annotated[float, Field(ge=-1000, le=1000)]],
                Field(min_length=4, max_length=4),
            ]
        ],
        Field(min_length=1, max_length=100_000),
    ]

    @model_validator(mode="after")
    def _times_increase(self) -> Schedule:
        times = [row[0] for row in self.points]
        if times != sorted(times) or times[0] < 0:
            raise ValueError("schedule times must start at ≥ 0 and increase")
        return self

    def rows(self) -> np.ndarray:
        """(n, 4) in SI: seconds, then T or A."""
        rows = np.array(self.points, dtype=float)
        if self.kind == "field":
            rows[:, 1:] *= 1e-3
        return rows


class ClosedLoop(_TipPath):
    """Closed loop (paper IV-B): PI on the tip orientation with fused model + FBG feedback,
    tracing a path of tip positions (mapped to orientations through the model)."""

    kind: Literal["closed_loop"]
    centre_mm: Annotated[list[Length_mm], Field(min_length=2, max_length=2)] = [0.0, 0.0]
    settle_s: Seconds = 5.0
    plan_field_mT: Field_mT = 30.0  # uniform field used to map positions to orientations
    kp_Nm_per_rad_s: Annotated[float, Field(gt=0, le=1)]
    ki_Nm_per_rad_s2: Gain
    hold_field_mT: Annotated[float, Field(ge=0, le=1000)] = 10.0
    max_field_mT: Field_mT = 50.0

    @model_validator(mode="after")
    def _hold_within_max(self) -> ClosedLoop:
        if self.hold_field_mT > self.max_field_mT:
            raise ValueError("hold_field_mT must not exceed max_field_mT")
        return self

    def centre(self) -> np.ndarray:
        return np.array(self.centre_mm) * 1e-3


class Navigation(_Strict):
    """Navigation rehearsal (paper IV-C, Fig. 9): the tube on the stage steered through a
    phantom to its targets in turn, by the autopilot (`twin.navigation.autopilot`) or by
    replaying a recorded rehearsal (`replay`: a file `twin view` recorded)."""

    kind: Literal["navigation"]
    # the [[phantom]] the targets belong to (its name or path); default: the scene's only one
    phantom: Annotated[str, Field(min_length=1, max_length=4096)] | None = None
    targets: Annotated[
        list[Annotated[str, Field(min_length=1, max_length=100)]],
        Field(min_length=1, max_length=20),
    ]
    replay: Annotated[str, Field(min_length=1, max_length=4096)] | None = None
    # what counts as reached (the metrics; tighter than CathSim's 4 mm and stEVE's 5 mm)
    reached_mm: Annotated[float, Field(gt=0, le=20)] = 2.0
    reached_hold_s: Annotated[float, Field(ge=0, le=60)] = 0.5
    # the autopilot
    field_mT: Field_mT = 30.0
    look_ahead_mm: Annotated[float, Field(gt=0, le=50)] = 6.0
    aim_direct_mm: Annotated[float, Field(ge=0, le=100)] = 12.0
    steer_gain_per_s: Annotated[float, Field(gt=0, le=100)] = 1.5
    steer_rate_deg_per_s: Annotated[float, Field(gt=0, le=1000)] = 60.0
    max_tilt_deg: Annotated[float, Field(gt=0, le=85)] = 75.0
    max_correction_deg: Annotated[float, Field(gt=0, le=85)] = 30.0
    speed_mm_per_s: Annotated[float, Field(gt=0, le=100)] = 5.0
    slow_angle_deg: Annotated[float, Field(gt=0, le=90)] = 25.0
    back_off_mm: Annotated[float, Field(gt=0, le=50)] = 3.0
    # the autopilot's own test of a target reached, on its estimate
    reach_mm: Annotated[float, Field(gt=0, le=20)] = 1.5
    hold_s: Annotated[float, Field(ge=0, le=60)] = 0.6

    def autopilot(self, force_limit: float, stroke: tuple[float, float]) -> AutopilotSettings:
        from twin.navigation.autopilot import AutopilotSettings

        return AutopilotSettings(
            field=self.field_mT * 1e-3,
            look_ahead=self.look_ahead_mm * 1e-3,
            aim_direct=self.aim_direct_mm * 1e-3,
            gain=self.steer_gain_per_s,
            max_rate=math.radians(self.steer_rate_deg_per_s),
            max_tilt=math.radians(self.max_tilt_deg),
            max_correction=math.radians(self.max_correction_deg),
            speed=self.speed_mm_per_s * 1e-3,
            slow_angle=math.radians(self.slow_angle_deg),
            force_limit=force_limit,
            back_off=self.back_off_mm * 1e-3,
            reach=self.reach_mm * 1e-3,
            hold=self.hold_s,
            stroke=stroke,
        )


class Sensors(_Strict):
    """The FBG fibre and the stereo-vision ground truth (defaults are the twin's assumptions:
    the paper gives no interrogator noise, rates or camera noise)."""

    fbg_rate_hz: Rate = 100.0
    fbg_noise_pm: Annotated[float, Field(ge=0, le=1000)] = 1.0
    fbg_twist_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0  # roll in the channel at the base
    fbg_twist_rate_deg_per_mm: Annotated[float, Field(ge=-10, le=10)] = 0.0
    fbg_curvature_transfer: Annotated[float, Field(gt=0, le=2)] = 1.0
    temperature_drift_K_per_s: Annotated[float, Field(ge=-10, le=10)] = 0.0
    fbg_dropouts_s: Annotated[
        list[Annotated[list[Seconds], Field(min_length=2, max_length=2)]], Field(max_length=1000)
    ] = []
    calibrate_fbg: bool = True  # register the fibre to vision on open-loop shapes first
    # "rendered": the rig's two cameras, segmented and triangulated (twin.sensors.stereo);
    # "ideal": the stand-in reading the true centreline plus noise (twin.sensors.vision)
    vision: Literal["rendered", "ideal"] = "rendered"
    vision_rate_hz: Rate = 30.0
    # ideal: 1σ per axis of each point; rendered: 1σ of each image-centreline sample
    vision_noise_mm: Annotated[float, Field(ge=0, le=10)] = 0.5

    @model_validator(mode="after")
    def _windows_open_then_close(self) -> Sensors:
        if any(start >= end for start, end in self.fbg_dropouts_s):
            raise ValueError("each dropout window [start, end] needs start < end")
        return self

    def fbg_config(self, seed: int) -> FbgConfig:
        return FbgConfig(
            rate_hz=self.fbg_rate_hz,
            noise=self.fbg_noise_pm * 1e-12,
            twist_offset=math.radians(self.fbg_twist_deg),
            twist_rate=math.radians(self.fbg_twist_rate_deg_per_mm) * 1e3,
            curvature_transfer=self.fbg_curvature_transfer,
            temperature_drift=self.temperature_drift_K_per_s,
            seed=seed,
        )

    def vision_config(self, seed: int) -> VisionConfig:
        return VisionConfig(
            rate_hz=self.vision_rate_hz, noise=self.vision_noise_mm * 1e-3, seed=seed
        )

    def rendered_vision(self, chain: Chain, scenario: Scenario) -> tuple[RenderedStereo, ...]:
        """The rendered stereo rig, if the scenario closes the loop and asks for it: it is a
        part of the scene, so it is built with the scene (its seed: `vision_config`'s)."""
        if self.vision != "rendered" or not isinstance(scenario.control, ClosedLoop):
            return ()
        config = RenderedStereoConfig(
            rate_hz=self.vision_rate_hz,
            noise=self.vision_noise_mm * 1e-3,
            seed=scenario.mismatch.seed + 1,
        )
        return (RenderedStereo(chain, scenario.configuration, config),)


class Fusion(_Strict):
    """Standard deviations of the Kalman estimators (see twin/estimator/fusion.py); the
    process terms are per √s, so they hold at any control rate."""

    position_model_increment_mm: Annotated[float, Field(gt=0, le=100)] = 0.5
    position_model_disturbance_mm: Annotated[float, Field(gt=0, le=100)] = 0.2
    position_model_mm: Annotated[float, Field(gt=0, le=100)] = 0.1
    position_fbg_mm: Annotated[float, Field(gt=0, le=100)] = 2.0
    angle_model_increment_deg: Annotated[float, Field(gt=0, le=90)] = 0.5
    angle_model_disturbance_deg: Annotated[float, Field(gt=0, le=90)] = 0.2
    angle_model_deg: Annotated[float, Field(gt=0, le=90)] = 0.1
    angle_fbg_deg: Annotated[float, Field(gt=0, le=90)] = 3.0
    on_divergence: Literal["stop", "continue"] = "stop"

    def position_noise(self) -> Noise:
        return Noise(
            self.position_model_increment_mm * 1e-3,
            self.position_model_disturbance_mm * 1e-3,
            self.position_model_mm * 1e-3,
            self.position_fbg_mm * 1e-3,
        )

    def angle_noise(self) -> Noise:
        return Noise(
            math.radians(self.angle_model_increment_deg),
            math.radians(self.angle_model_disturbance_deg),
            math.radians(self.angle_model_deg),
            math.radians(self.angle_fbg_deg),
        )


class Rates(_Strict):
    control_hz: Rate = 20.0


class Mismatch(_Strict):
    """Plant/model mismatch (all off by default): the plant is built with these, the model
    keeps the nominal design — the paper's errors come from such differences."""

    stiffness_scale: Scale = 1.0
    moment_scale: Scale = 1.0
    mass_scale: Scale = 1.0
    base_tilt_deg: Tilt_deg = 0.0
    magnet_offset_mm: MagnetOffset_mm = 0.0
    plant_field: Literal["fitted", "truth"] = "fitted"  # truth: Biot–Savart in the plant
    measurement_noise_mm: Annotated[float, Field(ge=0, le=10)] = 0.0
    seed: Annotated[int, Field(ge=0, lt=2**32)] = 0

    def plant_design(self, design: Design) -> Design:
        """The plant's design: stiffness through E (Eq. 6 is linear in it), mass through
        density."""
        return replace(
            design.with_stiffness_scale(self.stiffness_scale),
            density=design.density * self.mass_scale,
            magnets=replace(design.magnets, mass=design.magnets.mass * self.mass_scale),
        )


class ModelSection(_Strict):
    """The twin's own model of the rig (estimator, planner, controller) relative to the design;
    `twin calibrate` writes this section. `[mismatch]` says how the simulated rig departs from
    the design; this says what the twin believes about it (defaults: the design as drawn)."""

    stiffness_scale: Scale = 1.0
    moment_scale: Scale = 1.0
    base_tilt_deg: Tilt_deg = 0.0
    magnet_offset_mm: MagnetOffset_mm = 0.0
    # the fibre's roll in its channel at the base, as the shape reconstruction takes it
    # (a closed loop's `sensors.calibrate_fbg` registers the fibre afresh instead)
    fibre_twist_deg: Annotated[float, Field(ge=-180, le=180)] = 0.0

    def parameters(self) -> ModelParameters:
        return ModelParameters(
            self.stiffness_scale,
            self.moment_scale,
            math.radians(self.base_tilt_deg),
            self.magnet_offset_mm * 1e-3,
            math.radians(self.fibre_twist_deg),
        )


class StageSection(_Strict):
    """The linear insertion stage at the tube's base (paper Fig. 9): a slide along the tube
    axis with 100 mm of stroke, position 0 the tube's nominal base, + inserting."""

    start_mm: Annotated[float, Field(ge=-STAGE_HALF_STROKE_MM, le=STAGE_HALF_STROKE_MM)] = 0.0
    max_speed_mm_per_s: Annotated[float, Field(gt=0, le=100)] = 10.0
    # open loop: [t_s, position_mm] rows, linearly interpolated, held after the last
    schedule: Annotated[
        list[
            Annotated[
                list[Annotated[float, Field(ge=-MAX_DURATION_S, le=MAX_DURATION_S)]],
                Field(min_length=2, max_length=2),
            ]
        ],
        Field(max_length=100_000),
    ] = []

    @model_validator(mode="after")
    def _schedule_on_the_stroke(self) -> StageSection:
        times = [t for t, _ in self.schedule]
        if times != sorted(times) or (times and times[0] < 0):
            raise ValueError("schedule times must start at ≥ 0 and increase")
        for _, position in self.schedule:
            if abs(position) > STAGE_HALF_STROKE_MM:
                raise ValueError(
                    f"schedule position {position:g} mm is off the stage's ±"
                    f"{STAGE_HALF_STROKE_MM:g} mm stroke"
                )
        return self

    def drive(self) -> StageDrive:
        return StageDrive(max_speed=self.max_speed_mm_per_s * 1e-3, start=self.start_mm * 1e-3)

    def rows(self) -> np.ndarray:
        """(n, 2) in SI: seconds, metres."""
        return np.array(self.schedule, dtype=float).reshape(-1, 2) * [1.0, 1e-3]


class PhantomSection(_Strict):
    """A phantom in the scene: a shipped one by name or a folder by path (`twin phantom
    import`), at one of its recorded placements or at a pose in PaCMag's frame."""

    name: Annotated[str, Field(min_length=1, max_length=100)] | None = None
    path: Annotated[str, Field(min_length=1, max_length=4096)] | None = None
    placement: Annotated[str, Field(min_length=1, max_length=100)] | None = None
    position_mm: Annotated[list[Length_mm], Field(min_length=3, max_length=3)] | None = None
    # extrinsic rotations about PaCMag's x, then y, then z
    orientation_deg: Annotated[
        list[Annotated[float, Field(ge=-360, le=360)]], Field(min_length=3, max_length=3)
    ] = [0.0, 0.0, 0.0]

    @model_validator(mode="after")
    def _one_source_one_pose(self) -> PhantomSection:
        if (self.name is None) == (self.path is None):
            raise ValueError("give exactly one of name (a shipped phantom) or path (a folder)")
        if (self.placement is None) == (self.position_mm is None):
            raise ValueError("give exactly one of placement or position_mm (+ orientation_deg)")
        return self

    @property
    def label(self) -> str:
        return self.name or str(self.path)

    def part(self) -> PhantomPart:
        from twin.phantoms.library import load_phantom
        from twin.phantoms.part import PhantomPart, placed

        phantom = load_phantom(self.name or Path(str(self.path)))
        if self.placement is not None:
            if self.placement not in phantom.placements:
                known = ", ".join(sorted(phantom.placements)) or "none"
                raise TwinError(
                    f"phantom '{self.label}' has no placement '{self.placement}' (it has: {known})"
                )
            return placed(phantom, self.placement)
        assert self.position_mm is not None
        rotation = Rotation.from_euler("xyz", self.orientation_deg, degrees=True).as_matrix()
        return PhantomPart(phantom, np.array(self.position_mm) * 1e-3, rotation)


class TipCameraSection(_Strict):
    """The tip camera (paper IV-C, Fig. 9): rendered at its rate; a headless run writes its
    video and a strip of frames at chosen instants into the report."""

    width: Annotated[int, Field(ge=16, le=1920, multiple_of=2)] = 200  # pixels (even: H.264)
    height: Annotated[int, Field(ge=16, le=1080, multiple_of=2)] = 200
    rate_hz: Rate = 30.0
    strip_at_s: Annotated[list[Seconds], Field(max_length=12)] = []  # default: 6, evenly
    video: bool = True  # tip_camera.mp4

    def sensor(self) -> TipCamera:
        return TipCamera(TipCameraConfig(self.width, self.height, self.rate_hz))


class Contact(_Strict):
    """Limits on the tube's contact with phantom walls, reported in every run with a phantom."""

    force_limit_N: Annotated[float, Field(gt=0, le=100)] = 0.5
    penetration_limit_mm: Annotated[float, Field(gt=0, le=10)] = 0.5


class Tolerances(_Strict):
    """Pass/fail limits on the run's metrics; a run that exceeds one exits non-zero."""

    tip_error_mm: Positive | None = None  # max over x, y, z of the mean tip error
    shape_error_mm: Positive | None = None  # mean Δd
    saturated_fraction: Annotated[float, Field(ge=0, le=1)] | None = None
    past_stop_fraction: Annotated[float, Field(ge=0, le=1)] | None = None
    tracking_error_mm: Positive | None = None  # closed loop: mean desired-vs-truth distance
    tracking_error_deg: Positive | None = None  # closed loop: mean desired-vs-truth angle


class Outputs(_Strict):
    plots: bool = True


CLOSED_LOOP_ONLY = {"sensors", "fusion"}
CLOSED_LOOP_TOLERANCES = {"tracking_error_mm", "tracking_error_deg"}


# Rig configurations a scenario can name instead of spelling them out.
RIGS: dict[str, dict[str, object]] = {
    # the paper's feasibility study (IV-C, Fig. 9): long + short tubes joined (100 mm), two
    # ring magnets, horizontal in PaCMag, pushed by a linear stage
    "feasibility": {
        "manipulator": "combined",
        "magnets": 2,
        "configuration": "horizontal",
        "stage": {},
    },
}


class Scenario(_Strict):
    # a shipped rig configuration: it fills in the keys it names (see RIGS)
    rig: Literal["feasibility"] | None = None
    # one plain path component: it names the scenario's output folder
    name: Annotated[str, Field(pattern=NAME_PATTERN, max_length=100)]
    description: Annotated[str, Field(max_length=2000)] = ""
    manipulator: Annotated[str, Field(min_length=1, max_length=4096)] = "long"
    fidelity: Literal["spherical", "planar"] = "spherical"
    configuration: Literal["vertical", "horizontal", "horizontal45"]
    magnets: Annotated[int, Field(ge=1, le=10)]
    duration_s: Annotated[float, Field(gt=0, le=MAX_DURATION_S)]
    control: Trajectory | Schedule | ClosedLoop | Navigation = Field(discriminator="kind")
    rates: Rates = Rates()
    mismatch: Mismatch = Mismatch()
    model: ModelSection = ModelSection()
    sensors: Sensors = Sensors()
    fusion: Fusion = Fusion()
    stage: StageSection | None = None
    phantom: Annotated[list[PhantomSection], Field(max_length=10)] = []
    contact: Contact = Contact()
    tip_camera: TipCameraSection | None = None
    tolerances: Tolerances = Tolerances()
    outputs: Outputs = Outputs()
    # the paper's figures, for reports
    paper: Annotated[dict[str, Annotated[float, Field(ge=-1e6, le=1e6)]], Field(max_length=100)] = (
        Field(default_factory=dict)
    )

    @model_validator(mode="before")
    @classmethod
    def _fill_in_the_rig(cls, data: object) -> object:
        if not isinstance(data, dict) or not isinstance(data.get("rig"), str):
            return data
        rig = RIGS.get(data["rig"])
        if rig is None:
            return data  # the field's own validation names the valid rigs
        filled = dict(data)
        for key, value in rig.items():
            if isinstance(value, dict):
                given = filled.get(key, {})
                filled[key] = {**value, **given} if isinstance(given, dict) else given
            elif key in filled and filled[key] != value:
                raise ValueError(
                    f"rig '{data['rig']}' sets {key} = {value!r} — remove {key} from the file"
                )
            else:
                filled[key] = value
        return filled

    @property
    def without_mismatch(self) -> bool:
        """The plant built with the model's own parameters: its errors check MuJoCo's chain
        against the quasi-static model, they do not reproduce a rig's."""
        return self.mismatch == Mismatch()

    @property
    def closes_the_loop(self) -> bool:
        """Closed loops and navigation: the model fused with the FBG fibre. Open loops read
        no fibre and use none of the closed loop's sections."""
        return isinstance(self.control, ClosedLoop | Navigation)

    @model_validator(mode="after")
    def _sections_fit_the_kind(self) -> Scenario:
        if not self.closes_the_loop:
            for section in sorted(CLOSED_LOOP_ONLY & self.model_fields_set):
                raise ValueError(f"[{section}] is only used by closed-loop scenarios — remove it")
            for key in sorted(CLOSED_LOOP_TOLERANCES & self.tolerances.model_fields_set):
                raise ValueError(f"tolerances.{key} is only used in closed loop — remove it")
            if self.model.fibre_twist_deg != 0:
                raise ValueError(
                    "model.fibre_twist_deg: an open-loop scenario reads no fibre — remove it"
                )
        if self.duration_s * self.rates.control_hz < 1:
            raise ValueError(
                f"duration_s ({self.duration_s:g}) is shorter than one control period "
                f"(1 / rates.control_hz = {1 / self.rates.control_hz:g} s)"
            )
        if "contact" in self.model_fields_set and not self.phantom:
            raise ValueError("[contact] limits the walls of a phantom — add a [[phantom]]")
        settle = getattr(self.control, "settle_s", 0.0)
        if self.duration_s <= settle:
            raise ValueError(
                f"duration_s ({self.duration_s:g}) must be longer than control.settle_s "
                f"({settle:g}): nothing after the settling hold would be measured"
            )
        if isinstance(self.control, Navigation):
            self._fits_navigation(self.control)
        if self.tip_camera is not None:
            for instant in self.tip_camera.strip_at_s:
                if instant > self.duration_s:
                    raise ValueError(
                        f"tip_camera.strip_at_s: {instant:g} s is after the run "
                        f"({self.duration_s:g} s)"
                    )
        for start, end in self.sensors.fbg_dropouts_s:
            if end > self.duration_s:
                raise ValueError(
                    f"sensors.fbg_dropouts_s window [{start:g}, {end:g}] ends after the run "
                    f"({self.duration_s:g} s)"
                )
        return self

    def _fits_navigation(self, control: Navigation) -> None:
        if self.stage is None:
            raise ValueError("a navigation scenario pushes the tube with the stage — add [stage]")
        labels = [p.label for p in self.phantom]
        if not labels:
            raise ValueError(
                "a navigation scenario needs the phantom it navigates — add a [[phantom]]"
            )
        if control.phantom is None and len(labels) > 1:
            raise ValueError(
                f"control.phantom must name which phantom the targets are in ({', '.join(labels)})"
            )
        if control.phantom is not None and control.phantom not in labels:
            raise ValueError(
                f"control.phantom = '{control.phantom}' is not a [[phantom]] of the scenario "
                f"({', '.join(labels)})"
            )
        if self.sensors.calibrate_fbg and "calibrate_fbg" in self.sensors.model_fields_set:
            raise ValueError(
                "sensors.calibrate_fbg: navigation has no vision to register the fibre to "
                "(the phantom hides the tube) — remove it"
            )
        if self.stage.schedule:
            raise ValueError(
                "stage.schedule: in navigation the autopilot moves the stage — remove it"
            )
        if len(set(control.targets)) < len(control.targets):
            again = next(t for k, t in enumerate(control.targets) if t in control.targets[:k])
            raise ValueError(
                f"control.targets names '{again}' twice: each target is reached once, in the "
                "order given — list it once"
            )

    def navigated(self) -> PhantomSection:
        """The [[phantom]] a navigation scenario's targets are in."""
        assert isinstance(self.control, Navigation)
        wanted = self.control.phantom
        return next(p for p in self.phantom if wanted is None or p.label == wanted)


def load_scenario(path: str | Path) -> Scenario:
    try:
        return load_data(Path(path), Scenario, "scenario")[0]
    except TwinError:
        if _is_a_design(Path(path)):  # it read as a scenario missing its keys
            raise TwinError(
                f"{path} is a design file (its [tube], [flexure]), not a scenario — a "
                f'scenario names it: manipulator = "{path}"'
            ) from None
        raise


def _is_a_design(path: Path) -> bool:
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, ValueError, RecursionError):
        return False
    return {"tube", "flexure"} <= table.keys() and "configuration" not in table


def fingerprint(scenario: Scenario) -> str:
    """A hash of what a scenario makes the plant do: its validated content less what only
    names or reports it (and less the recording it may name). A recording is replayed, and a
    sweep's run resumed, only on the scenario with this fingerprint."""
    from twin.design import load_design
    from twin.phantoms.library import geometry_of

    content = scenario.model_dump(mode="json", exclude={"name", "description", "outputs"})
    content["control"].pop("replay", None)
    # what it names by path is part of it: a design file or a phantom folder written anew
    # since (a narrower lumen replayed 21.6 mm off its recording with a healthy report)
    content["design"] = asdict(load_design(scenario.manipulator))
    content["phantom_geometry"] = [geometry_of(p.name or str(p.path)) for p in scenario.phantom]
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()
