"""The insertion stage's programme: a schedule of stage positions added to the commands of
whatever controller steers the field (the paper's feasibility runs push the tube in with a
linear stage while the field steers its tip, Fig. 9)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from twin.loop import Command, Controller, Estimate


class StageSchedule:
    """`inner`'s commands, with the stage target of `rows` ([t_s, position_m], linearly
    interpolated, held after the last row)."""

    def __init__(self, inner: Controller, rows: np.ndarray) -> None:
        self.inner = inner
        self.rows = rows

    def reset(self) -> None:
        self.inner.reset()

    def update(self, time: float, estimate: Estimate) -> Command:
        target = float(np.interp(time, self.rows[:, 0], self.rows[:, 1]))
        return replace(self.inner.update(time, estimate), stage_target=target)
