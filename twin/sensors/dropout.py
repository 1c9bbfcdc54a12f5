"""Sensor dropouts: a sensor that delivers nothing during given time windows."""

from __future__ import annotations

from typing import Generic

import mujoco

from twin.loop import R, Sensor
from twin.plant import PlantState


class Dropout(Generic[R]):
    """`sensor`, silent (None) while the time is in one of `windows` [start, end) s."""

    def __init__(self, sensor: Sensor[R], windows: list[tuple[float, float]]) -> None:
        self.sensor = sensor
        self.channel = sensor.channel
        self.rate_hz = sensor.rate_hz
        self.windows = windows

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        self.sensor.edit_spec(spec)

    def initialize(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.sensor.initialize(model, data)

    def reset(self) -> None:
        self.sensor.reset()

    def measure(self, truth: PlantState) -> R | None:
        if self._silent(truth.time):
            return None
        return self.sensor.measure(truth)

    def skip(self, time: float) -> None:
        if not self._silent(time):
            self.sensor.skip(time)

    def _silent(self, time: float) -> bool:
        return any(start <= time < end for start, end in self.windows)
