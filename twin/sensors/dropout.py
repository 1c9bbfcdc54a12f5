"""Sensor dropouts: a sensor that delivers nothing during given time windows."""

from __future__ import annotations

from twin.loop import Sensor
from twin.plant import PlantState


class Dropout:
    def __init__(self, sensor: Sensor, windows: list[tuple[float, float]]) -> None:
        self.sensor = sensor
        self.name = sensor.name
        self.rate_hz = sensor.rate_hz
        self.windows = windows

    def reset(self) -> None:
        self.sensor.reset()

    def measure(self, truth: PlantState) -> object:
        if any(start <= truth.time < end for start, end in self.windows):
            return None
        return self.sensor.measure(truth)
