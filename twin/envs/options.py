"""What `twin.envs.load` accepts, validated as strictly as a scenario file, and the navigation
scenario it builds from them: the env runs the same scenario a headless run would.

Units are in the option names, as in scenario files (mm, mT, deg, s, Hz); `Options` turns
them into SI beside the names.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from twin.errors import TwinError, validation_message
from twin.model.mjcf import ModelOptions
from twin.scenario.schema import STAGE_HALF_STROKE_MM, Scenario

WHERE = "twin.envs.load"

# In a lumen the walls bend the tube as the model does not know, so the fibre is trusted
# more than in free space: the shipped navigation scenarios' [fusion], which the autopilot
# reaches every target with.
LUMEN_FUSION = {
    "position_fbg_mm": 0.5,
    "position_model_disturbance_mm": 2.0,
    "angle_fbg_deg": 1.0,
    "angle_model_disturbance_deg": 2.0,
}
# The autopilot's field in the shipped scenarios: lying horizontal the tube sags ~34 mm
# under its weight and 30 mT cannot lift it into the entry.
AUTOPILOT_FIELD_MT = {"horizontal": 50.0, "vertical": 30.0}


# The scenario keys options set as they are, by dotted key: `navigation_scenario` fills them
# from here, and `load` names an error in one of them by the option the caller passed.
OPTION_OF_KEY = {
    "duration_s": "time_limit_s",
    "rates.control_hz": "control_hz",
    "control.reached_mm": "reached_mm",
    "control.reached_hold_s": "reached_hold_s",
    "stage.start_mm": "stage_start_mm",
    "stage.max_speed_mm_per_s": "max_stage_speed_mm_per_s",
    "contact.force_limit_N": "force_limit_N",
}


class Options(BaseModel):
    """`twin.envs.load`'s keyword options (defaults: the shipped navigation scenarios')."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    # "horizontal": the paper's feasibility rig (combined tube, 2 magnets, horizontal in
    # PaCMag) with the phantom at its horizontal placement; "vertical": the tube hanging into
    # the phantom at its vertical placement (Fig. 9 a)
    placement: Literal["horizontal", "vertical"] = "horizontal"
    fidelity: Literal["planar", "spherical"] = "planar"
    control_hz: Annotated[float, Field(gt=0, le=1000)] = 20.0
    time_limit_s: Annotated[float, Field(gt=0, le=3600)] = 30.0
    images: bool = False  # the tip camera's frame as the `image` observation
    image_px: Annotated[int, Field(ge=16, le=480, multiple_of=2)] = 64  # square frame
    seed: Annotated[int, Field(ge=0, lt=2**32)] = 0  # the sensors' noise streams
    stage_start_mm: Annotated[
        float, Field(ge=-STAGE_HALF_STROKE_MM, le=STAGE_HALF_STROKE_MM)
    ] = -45.0
    # the action's bounds. The field: what the coils make at the tip in every direction
    # (one pair at its 20 A limit makes ~55 mT there, as the scenarios' 50 mT reach); they
    # make up to ~√3 times that along a diagonal, and saturate past it
    max_field_mT: Annotated[float, Field(gt=0, le=100)] = 50.0
    max_steer_rate_deg_per_s: Annotated[float, Field(gt=0, le=360)] = 60.0
    max_stage_speed_mm_per_s: Annotated[float, Field(gt=0, le=100)] = 10.0
    max_tilt_deg: Annotated[float, Field(gt=0, le=85)] = 75.0
    # success: the truth's tip within reached_mm of the target for reached_hold_s
    reached_mm: Annotated[float, Field(gt=0, le=20)] = 2.0
    reached_hold_s: Annotated[float, Field(ge=0, le=60)] = 0.5
    force_limit_N: Annotated[float, Field(gt=0, le=100)] = 0.5
    # reward = progress_reward · Δ(progress along the route, 0..1)
    #        − force_penalty_per_N_s · max(0, F − force_limit) · dt  + success_bonus once
    progress_reward: Annotated[float, Field(ge=0, le=1e6)] = 1.0
    force_penalty_per_N_s: Annotated[float, Field(ge=0, le=1e6)] = 0.2
    success_bonus: Annotated[float, Field(ge=0, le=1e6)] = 1.0
    # the autopilot policy's field (`AutopilotPolicy`); default: the shipped scenarios'
    autopilot_field_mT: Annotated[float, Field(gt=0, le=200)] | None = None

    @model_validator(mode="after")
    def _rates_fit(self) -> Options:
        physics_hz = 1 / ModelOptions().timestep
        if self.control_hz > physics_hz:
            raise ValueError(
                f"control_hz = {self.control_hz:g} Hz is above the physics rate "
                f"({physics_hz:g} Hz) — choose a lower rate"
            )
        steps = physics_hz / self.control_hz
        if abs(steps - round(steps)) > 1e-4 * steps:
            # a scenario's rate runs at the nearest whole step and its report says so; an
            # agent has no report, and its control_timestep would silently differ
            near = sorted({max(1, math.floor(steps)), math.ceil(steps)})
            rates = " or ".join(f"{physics_hz / n:.6g} Hz ({n} steps)" for n in near)
            raise ValueError(
                f"control_hz = {self.control_hz:g} Hz is not a whole number of "
                f"{1e3 / physics_hz:g} ms physics steps — use {rates}"
            )
        if self.autopilot_field_mT is not None and self.autopilot_field_mT > self.max_field_mT:
            # the actions are clipped to max_field_mT: the autopilot would steer with less
            raise ValueError(
                f"autopilot_field_mT = {self.autopilot_field_mT:g} is above max_field_mT = "
                f"{self.max_field_mT:g}, the action's bound — lower it or raise max_field_mT"
            )
        period = self.control_period
        periods = self.time_limit_s / period
        if periods < 1:
            raise ValueError(
                f"time_limit_s ({self.time_limit_s:g}) is shorter than one control period "
                f"(1 / control_hz = {1 / self.control_hz:g} s)"
            )
        if abs(periods - round(periods)) > 1e-6 * periods:
            # dm_control would run to the next whole period past it: the episode outlasts it
            whole = sorted({math.floor(periods) * period, math.ceil(periods) * period})
            raise ValueError(
                f"time_limit_s = {self.time_limit_s:g} s is not a whole number of "
                f"{period:g} s control periods — use {' or '.join(f'{t:.6g}' for t in whole)}"
            )
        return self

    @property
    def control_period(self) -> float:
        """s: the whole number of physics steps nearest 1 / control_hz (checked to be it)."""
        timestep = ModelOptions().timestep
        return max(1, round(1 / (self.control_hz * timestep))) * timestep

    @property
    def episode_periods(self) -> int:
        """Control periods in an episode (checked to be whole)."""
        return round(self.time_limit_s / self.control_period)

    @property
    def max_field(self) -> float:
        return self.max_field_mT * 1e-3

    @property
    def max_steer_rate(self) -> float:
        return math.radians(self.max_steer_rate_deg_per_s)

    @property
    def max_stage_speed(self) -> float:
        return self.max_stage_speed_mm_per_s * 1e-3

    @property
    def max_tilt(self) -> float:
        return math.radians(self.max_tilt_deg)


def parse_options(options: dict[str, Any]) -> Options:
    try:
        return Options.model_validate(options)
    except ValidationError as error:
        raise TwinError(validation_message(error, WHERE)) from None


def navigation_scenario(phantom: str, target: str, options: Options) -> Scenario:
    """The navigation scenario of one target: the phantom (a shipped one by name, or a
    phantom folder by path) at the rig's placement, the stage, the fibre and load cell, and
    the tip camera when images are on."""
    for name, value, kind in (
        ("phantom", phantom, "a shipped phantom's name or a phantom folder"),
        ("target", target, "one of the phantom's target names"),
    ):
        if not isinstance(value, str | Path) or not str(value):
            raise TwinError(f"{WHERE}: {name} must be {kind}, got {value!r}")
    source = {"path": phantom} if Path(phantom).is_dir() else {"name": phantom}
    rig: dict[str, Any] = (
        {"rig": "feasibility"}
        if options.placement == "horizontal"
        else {"manipulator": "combined", "magnets": 2, "configuration": "vertical"}
    )
    data: dict[str, Any] = {
        **rig,
        "name": "env",
        "description": f"dm_env task: {phantom} to {target}",
        "fidelity": options.fidelity,
        "mismatch": {"seed": options.seed},
        "control": {
            "kind": "navigation",
            "targets": [target],
            "field_mT": options.autopilot_field_mT or AUTOPILOT_FIELD_MT[options.placement],
        },
        "stage": {},
        "phantom": [{**source, "placement": options.placement}],
        "fusion": LUMEN_FUSION,
    }
    for key, option in OPTION_OF_KEY.items():
        section, _, name = key.rpartition(".")
        (data.setdefault(section, {}) if section else data)[name] = getattr(options, option)
    if options.images:
        px = options.image_px
        data["tip_camera"] = {
            "width": px,
            "height": px,
            "rate_hz": options.control_hz,
            "video": False,
        }
    try:
        return Scenario.model_validate(data)
    except ValidationError as error:
        raise TwinError(validation_message(error, WHERE)) from None
