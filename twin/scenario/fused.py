"""What the scenarios that close the loop on model + FBG share (closed loop, navigation): the
fibre in the tube, its shape reconstruction from the mounted base, the fused estimator, and
the loop around them at the scenario's rates."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from twin.estimator.fusion import FusionEstimator
from twin.estimator.model import ModelEstimator
from twin.loop import Controller, Sensor, SimLoop, effective_rate
from twin.scenario.model import fibre_reconstruction
from twin.scenario.parts import Parts
from twin.scenario.schema import Scenario
from twin.sensors import FbgSensor, Fibre, ShapeReconstruction
from twin.sensors.dropout import Dropout


def control_period_of(parts: Parts, scenario: Scenario) -> float:
    """s between control ticks, as the loop runs them (whole physics steps)."""
    dt = parts.plant.timestep
    return 1 / effective_rate(scenario.rates.control_hz, dt, "rates.control_hz")


def fibre_sensor(parts: Parts, scenario: Scenario) -> FbgSensor:
    """The FBG fibre in the plant's tube (its noise seeded by the scenario's)."""
    config = scenario.sensors.fbg_config(scenario.mismatch.seed)
    return FbgSensor(parts.plant.chain, Fibre.from_design(parts.design), config)


def reconstruction_of(parts: Parts, scenario: Scenario) -> ShapeReconstruction:
    """The fibre's shape from the base where the tube is believed mounted (the stage's
    zero), with the fibre's roll as the twin believes it ([model] fibre_twist_deg)."""
    fibre = Fibre.from_design(parts.design)
    return fibre_reconstruction(
        fibre, parts.nominal.length, scenario.configuration, parts.model_parameters
    )


def fused_estimator(
    parts: Parts, scenario: Scenario, reconstruction: ShapeReconstruction
) -> FusionEstimator:
    """The quasi-static model as the twin believes the rig, fused with the fibre."""
    f = scenario.fusion
    return FusionEstimator(
        ModelEstimator(parts.quasi_static(scenario), parts.field_map),
        reconstruction,
        parts.nominal.segment_arcs(),
        parts.mount(scenario)[1],
        f.position_noise(),
        f.angle_noise(),
        dt=control_period_of(parts, scenario),
    )


def fused_loop(
    parts: Parts,
    scenario: Scenario,
    estimator: FusionEstimator,
    controller: Controller,
    fbg: FbgSensor,
    others: Sequence[Sensor[Any]],
    keep_samples: int | None = None,
) -> SimLoop:
    """The loop: the fibre (with the scenario's dropouts) and the other sensors."""
    windows = [(start, end) for start, end in scenario.sensors.fbg_dropouts_s]
    sensors = (Dropout(fbg, windows) if windows else fbg, *others)
    return SimLoop(
        parts.plant,
        estimator,
        controller,
        scenario.rates.control_hz,
        sensors,
        stop_on_divergence=scenario.fusion.on_divergence == "stop",
        keep_samples=keep_samples,
        walls=parts.walls,
        stop_safety=parts.stop_safety,
    )
