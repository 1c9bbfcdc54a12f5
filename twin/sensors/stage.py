"""The insertion stage's own sensing: its encoder (the paper's p, Fig. 9) and the force the
tube meets. A rig reads these from the stage, not from the tube's truth.

The force is the net tube–wall force of the scene's contact sensor (`WallContact`): the
stand-in for a load cell between stage and tube, which would see the axial part of it;
PaCMag has no such cell (the paper steered by the tip camera), so the twin says what it
assumes: the magnitude, with the load cell's noise."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.loop import Channel, ReadsTheStateOnly
from twin.plant import PlantState


@dataclass(frozen=True)
class StageReading:
    """One sample of the stage."""

    time: float  # s
    position: float  # m along the tube axis from its nominal base, + inserting
    force: float  # N, |net wall force on the tube| as the load cell reads it (≥ 0)


STAGE: Channel[StageReading] = Channel("stage")


@dataclass(frozen=True)
class StageSensorConfig:
    rate_hz: float = 100.0
    force_noise: float = 0.005  # N, 1σ of the load cell
    seed: int = 0


class StageSensor(ReadsTheStateOnly):
    """The stage's encoder (exact to the plant's slide position: an encoder resolves µm)
    and its load cell."""

    channel = STAGE

    def __init__(self, config: StageSensorConfig = StageSensorConfig()) -> None:
        self.config = config
        self.rate_hz = config.rate_hz
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.config.seed)

    def measure(self, truth: PlantState) -> StageReading:
        force = truth.wall_force + self._noise()
        return StageReading(truth.time, truth.stage_position, max(force, 0.0))

    def skip(self, time: float) -> None:
        self._noise()

    def _noise(self) -> float:
        """N, the load cell's noise in one sample."""
        return self.config.force_noise * float(self._rng.standard_normal())
