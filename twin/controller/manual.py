"""Free steering: the field a person asks for (the viewer's sliders and gizmo), made at the
tip through the inverse field map, like the programmes' fields."""

from __future__ import annotations

import numpy as np

from twin.field import FieldSource, currents_for_field
from twin.loop import Command, Estimate


class ManualController:
    def __init__(self, field_model: FieldSource, limits: np.ndarray, wanted: np.ndarray) -> None:
        self.field_model = field_model
        self.limits = limits
        self.wanted = wanted

    @property
    def wanted(self) -> np.ndarray:
        return self._wanted

    @wanted.setter
    def wanted(self, field: np.ndarray) -> None:
        # Another thread (the GUI's) sets it while the loop runs: replacing the whole array
        # is one reference swap, so the loop never sees half of an old field.
        self._wanted = np.array(field, dtype=float).reshape(3)

    def reset(self) -> None:
        pass  # the wanted field is the person's, kept across a reset

    def wanted_field(self, t: float) -> np.ndarray:
        return self._wanted

    def update(self, time: float, estimate: Estimate) -> Command:
        wanted = self._wanted
        result = currents_for_field(
            self.field_model, wanted, estimate.magnet_positions[0], self.limits
        )
        return Command(result.currents, wanted, result.saturated)
