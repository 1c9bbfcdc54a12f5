"""The scenario file format (TOML). Unknown keys and wrong types are rejected on load.

Units are in the key names (mm, mT, deg, s, Hz, A) because people write these files; the
builder converts them to SI.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from twin.datafile import load_data

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Scale = Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Trajectory(_Strict):
    """Open loop: a tip trajectory in the plane across the tube's base axis, traced by
    pointing a field of constant magnitude B_max along the wanted tip direction."""

    kind: Literal["trajectory"]
    shape: Literal["square", "line"]
    slope: float = 0.0  # lines only: z = slope·y in the base frame's (y, z); inf is vertical
    B_max_mT: Positive
    amplitude_mm: Positive
    period_s: Positive
    settle_s: Annotated[float, Field(ge=0)] = 3.0  # hold the first point before tracing


class Schedule(_Strict):
    """Open loop: an explicit schedule, linearly interpolated; rows are [t_s, x, y, z]."""

    kind: Literal["field", "currents"]  # field rows in mT at the tip, current rows in A
    points: Annotated[
        list[Annotated[list[float], Field(min_length=4, max_length=4)]], Field(min_length=1)
    ]

    @model_validator(mode="after")
    def _times_increase(self) -> Schedule:
        times = [row[0] for row in self.points]
        if any(not math.isfinite(v) for row in self.points for v in row):
            raise ValueError("schedule points must be finite numbers")
        if times != sorted(times) or times[0] < 0:
            raise ValueError("schedule times must start at ≥ 0 and increase")
        return self


class ClosedLoop(_Strict):
    """Closed loop (paper IV-B): PI on the tip orientation with fused model + FBG feedback,
    tracing a path of tip positions (mapped to orientations through the model)."""

    kind: Literal["closed_loop"]
    shape: Literal["square", "line"]
    slope: float = 0.0
    amplitude_mm: Positive
    centre_mm: Annotated[list[float], Field(min_length=2, max_length=2)] = [0.0, 0.0]
    period_s: Positive
    settle_s: Annotated[float, Field(ge=0)] = 5.0
    plan_field_mT: Positive = 30.0  # uniform field used to map positions to orientations
    kp_Nm_per_rad_s: Positive
    ki_Nm_per_rad_s2: Annotated[float, Field(ge=0)]
    hold_field_mT: Annotated[float, Field(ge=0)] = 10.0
    max_field_mT: Positive = 50.0


class Sensors(_Strict):
    """The FBG fibre and the stereo-vision ground truth (defaults are the twin's assumptions:
    the paper gives no interrogator noise, rates or camera noise)."""

    fbg_rate_hz: Positive = 100.0
    fbg_noise_pm: Annotated[float, Field(ge=0, le=1000)] = 1.0
    fbg_twist_deg: float = 0.0  # roll of the fibre in the channel at the base
    fbg_twist_rate_deg_per_mm: float = 0.0
    fbg_curvature_transfer: Annotated[float, Field(gt=0, le=2)] = 1.0
    temperature_drift_K_per_s: float = 0.0
    fbg_dropouts_s: list[Annotated[list[float], Field(min_length=2, max_length=2)]] = []
    calibrate_fbg: bool = True  # register the fibre to vision on open-loop shapes first
    vision_rate_hz: Positive = 30.0
    vision_noise_mm: Annotated[float, Field(ge=0, le=10)] = 0.5


class Fusion(_Strict):
    """Standard deviations of the Kalman estimators (see twin/estimator/fusion.py); the
    process terms are per √s, so they hold at any control rate."""

    position_model_increment_mm: Positive = 0.5
    position_model_disturbance_mm: Positive = 0.2
    position_model_mm: Positive = 0.1
    position_fbg_mm: Positive = 2.0
    angle_model_increment_deg: Positive = 0.5
    angle_model_disturbance_deg: Positive = 0.2
    angle_model_deg: Positive = 0.1
    angle_fbg_deg: Positive = 3.0
    on_divergence: Literal["stop", "continue"] = "stop"


class Rates(_Strict):
    control_hz: Positive = 20.0


class Mismatch(_Strict):
    """Plant/model mismatch (all off by default): the plant is built with these, the model
    keeps the nominal design — the paper's errors come from such differences."""

    stiffness_scale: Scale = 1.0
    moment_scale: Scale = 1.0
    mass_scale: Scale = 1.0
    base_tilt_deg: Annotated[float, Field(ge=-90, le=90)] = 0.0
    plant_field: Literal["fitted", "truth"] = "fitted"  # truth: Biot–Savart in the plant
    measurement_noise_mm: Annotated[float, Field(ge=0, le=10)] = 0.0
    seed: int = 0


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


class Scenario(_Strict):
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    manipulator: str = "long"  # a shipped design name or a design file
    fidelity: Literal["spherical", "planar"] = "spherical"
    configuration: Literal["vertical", "horizontal", "horizontal45"]
    magnets: Annotated[int, Field(ge=1, le=10)]
    duration_s: Positive
    control: Trajectory | Schedule | ClosedLoop = Field(discriminator="kind")
    rates: Rates = Rates()
    mismatch: Mismatch = Mismatch()
    sensors: Sensors = Sensors()
    fusion: Fusion = Fusion()
    tolerances: Tolerances = Tolerances()
    outputs: Outputs = Outputs()
    paper: dict[str, float] = Field(default_factory=dict)  # the paper's figures, for reports


def load_scenario(path: str | Path) -> Scenario:
    return load_data(Path(path), Scenario, "scenario")[0]
