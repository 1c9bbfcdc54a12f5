"""The quasi-static model as an estimator: the pose the paper's model predicts for the
currents being applied, through the field map the controller also uses."""

from __future__ import annotations

import numpy as np

from twin.field import FieldSource, FittedField
from twin.loop import Estimate, Readings
from twin.quasistatic import Equilibrium, Field, PolynomialField, QuasiStaticModel
from twin.sensors.stage import STAGE


class ModelEstimator:
    """The model's pose for the currents flowing, with its base where the stage's encoder
    says it is (a scene without a stage has no STAGE reading: the base stays mounted)."""

    name = "model"

    def __init__(self, model: QuasiStaticModel, field_map: FieldSource) -> None:
        self.model = model
        self.field_map = field_map
        self.last: Equilibrium | None = None

    def reset(self) -> None:
        self.model.reset()
        self.last = None

    def update(self, time: float, measurements: Readings, currents: np.ndarray) -> Estimate:
        stage = measurements.latest(STAGE)  # a tube on the stage: its base is where p puts it
        if stage is not None:
            self.model.move_base(stage.position)
        self.last = self.model.solve(solver_field(self.field_map, currents))
        return Estimate(
            time=time,
            tip_position=self.last.tip_position,
            tip_rotation=self.last.tip_rotation,
            segment_positions=self.last.segment_positions,
            magnet_positions=self.last.magnet_positions,
            converged=self.last.converged,
        )


def solver_field(field_map: FieldSource, currents: np.ndarray) -> Field:
    """The field map at these currents as the solver's `Field`: a fitted map as its
    polynomial tables, which the solver evaluates inside its compiled iterate (the same
    arithmetic as `FittedField.field_and_gradient`, so the same field to the bit);
    another map, or a strict one (it checks the workspace), through its Python call."""
    if type(field_map) is FittedField and not field_map.strict:
        return PolynomialField.from_tables(field_map._links, field_map._table, currents)
    return lambda p: field_map.field_and_gradient(p, currents)
