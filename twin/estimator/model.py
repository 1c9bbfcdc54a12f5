"""The quasi-static model as an estimator: the pose the paper's model predicts for the
currents being applied, through the field map the controller also uses."""

from __future__ import annotations

import numpy as np

from twin.field import FieldSource
from twin.loop import Estimate, Readings
from twin.quasistatic import Equilibrium, QuasiStaticModel


class ModelEstimator:
    name = "model"

    def __init__(self, model: QuasiStaticModel, field_map: FieldSource) -> None:
        self.model = model
        self.field_map = field_map
        self.last: Equilibrium | None = None

    def reset(self) -> None:
        self.model.reset()
        self.last = None

    def update(self, time: float, measurements: Readings, currents: np.ndarray) -> Estimate:
        self.last = self.model.solve(lambda p: self.field_map.field_and_gradient(p, currents))
        return Estimate(
            time=time,
            tip_position=self.last.tip_position,
            tip_rotation=self.last.tip_rotation,
            segment_positions=self.last.segment_positions,
            magnet_positions=self.last.magnet_positions,
            converged=self.last.converged,
        )
