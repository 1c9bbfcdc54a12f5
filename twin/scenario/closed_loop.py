"""Closed-loop scenarios (paper IV-B, Fig. 6): FBG + vision sensors, the fibre calibrated on
open-loop shapes, model + FBG fused, PI on the tip orientation, currents by the inverse map."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from twin.controller.pi import Gains, OrientationPI
from twin.controller.programme import FieldSchedule
from twin.controller.targets import plan_targets
from twin.estimator.angles import tip_axis
from twin.estimator.model import ModelEstimator
from twin.loop import SimLoop, period_steps
from twin.quasistatic import QuasiStaticModel, uniform_field
from twin.scenario.checks import check_closed_loop_fields, check_path_in_workspace
from twin.scenario.fused import (
    control_period_of,
    fibre_sensor,
    fused_estimator,
    fused_loop,
    reconstruction_of,
)
from twin.scenario.parts import Parts
from twin.scenario.schema import ClosedLoop, Scenario
from twin.sensors import (
    FBG,
    VISION,
    Calibration,
    FbgSensor,
    RenderedStereo,
    ShapeReconstruction,
    StereoVision,
    calibrate,
)

CALIBRATION_HOLD = 2.5  # s per open-loop calibration shape: about 4 time constants
CALIBRATION_TILTS_DEG = (15.0, 30.0)  # field directions from the base axis ...
CALIBRATION_AZIMUTHS = 6  # ... at this many azimuths each
CALIBRATION_RATE_HZ = 10.0


def build_closed_loop(parts: Parts, scenario: Scenario) -> SimLoop:
    c = scenario.control
    assert isinstance(c, ClosedLoop)
    s = scenario.sensors
    base, rotation = parts.mount(scenario)
    dt = parts.plant.timestep
    control_period = control_period_of(parts, scenario)
    for key in ("fbg_rate_hz", "vision_rate_hz"):
        period_steps(getattr(s, key), dt, f"sensors.{key}")
    fbg = fibre_sensor(parts, scenario)
    # the rendered rig is in the scene already (build_parts); the ideal stand-in reads the state
    rendered = [c for c in parts.cameras if isinstance(c, RenderedStereo)]
    vision: StereoVision | RenderedStereo = (
        rendered[0]
        if rendered
        else StereoVision(parts.plant.chain, s.vision_config(scenario.mismatch.seed + 1))
    )
    reconstruction = reconstruction_of(parts, scenario)

    def model() -> QuasiStaticModel:
        return parts.quasi_static(scenario)

    tip = model().solve(uniform_field(np.zeros(3))).magnet_positions[0]
    check_path_in_workspace(c, parts.coils, rotation)
    check_closed_loop_fields(c, parts.field_map, tip, parts.limits)

    if s.calibrate_fbg:
        calibration = calibrate_fibre(
            parts, model(), fbg, vision, reconstruction, c.plan_field_mT * 1e-3
        )
        reconstruction = replace(reconstruction, calibration=calibration)

    estimator = fused_estimator(parts, scenario, reconstruction)
    targets = plan_targets(
        c.path(),
        c.period_s,
        c.settle_s,
        c.centre(),
        model(),
        base,
        rotation,
        c.plan_field_mT * 1e-3,
    )
    controller = OrientationPI(
        targets,
        Gains(c.kp_Nm_per_rad_s, c.ki_Nm_per_rad_s2),
        dt=control_period,
        dipole=parts.nominal.magnet_count
        * parts.nominal.dipole_moment
        * parts.model_parameters.moment_scale,
        hold_field=c.hold_field_mT * 1e-3,
        max_field=c.max_field_mT * 1e-3,
        base_rotation=rotation,
        field_model=parts.field_map,
        limits=parts.limits,
    )
    cameras = [c for c in parts.cameras if c is not vision]
    return fused_loop(parts, scenario, estimator, controller, fbg, (vision, *cameras))


def calibrate_fibre(
    parts: Parts,
    model: QuasiStaticModel,
    fbg: FbgSensor,
    vision: StereoVision | RenderedStereo,
    reconstruction: ShapeReconstruction,
    field: float,
) -> Calibration:
    """Register the fibre to vision on open-loop shapes, as the paper did before closing the
    loop (IV-B-1): the sim loop holds a set of fields, and each settled FBG sample is paired
    with the vision fit of the same instant. The rendered rig renders those instants alone
    (from their recorded qpos), not every frame of the 30 s hold."""
    fields = []
    for tilt in CALIBRATION_TILTS_DEG:
        for k in range(CALIBRATION_AZIMUTHS):
            azimuth = 2 * math.pi * k / CALIBRATION_AZIMUTHS
            angles = math.radians(tilt) * np.array([math.cos(azimuth), math.sin(azimuth)])
            fields.append(field * tip_axis(angles, reconstruction.base_rotation))
    hold = CALIBRATION_HOLD
    rows = [[t, *b] for k, b in enumerate(fields) for t in (k * hold, (k + 1) * hold - 1e-6)]
    schedule = FieldSchedule(np.array(rows), parts.field_map, parts.limits)
    rendered = isinstance(vision, RenderedStereo)
    loop = SimLoop(
        parts.plant,
        ModelEstimator(model, parts.field_map),
        schedule,
        CALIBRATION_RATE_HZ,
        (fbg,) if rendered else (fbg, vision),
    )
    if isinstance(vision, RenderedStereo):
        vision.initialize(parts.plant.model, parts.plant.data)
    loop.run(len(fields) * hold)
    settled = [
        loop.samples[round((k + 1) * hold * CALIBRATION_RATE_HZ) - 1] for k in range(len(fields))
    ]
    pairs = []
    for s in settled:
        fbg_sample = s.readings.latest(FBG)
        if isinstance(vision, RenderedStereo):
            vision_sample = vision.render(s.truth.qpos, s.truth.time)
        else:
            vision_sample = s.readings.latest(VISION)
        # Neither sensor drops samples during calibration: both are there at every tick.
        assert fbg_sample is not None and vision_sample is not None
        pairs.append((fbg_sample, vision_sample))
    return calibrate(reconstruction, pairs)
