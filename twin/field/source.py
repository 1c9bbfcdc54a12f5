"""What the plant asks of a field model; the truth and the fitted model both provide it."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class FieldSource(Protocol):
    def unit_field(self, points: np.ndarray) -> np.ndarray:
        """β (n, 3, 3) at the (n, 3) points: column j is the field of 1 A in pair j (Eq. 11)."""
        ...

    def field_and_gradient(
        self, points: np.ndarray, currents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """B (n, 3) in T and dBdp (n, 3, 3) in T/m, dBdp[k, i, j] = ∂B_i/∂p_j, at the (n, 3)
        points for the (3,) currents in A."""
        ...
