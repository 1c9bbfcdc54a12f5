"""Small helpers for the panel's widgets."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, TypeVar

import numpy as np
import viser
from viser import uplot

if TYPE_CHECKING:
    from twin.loop import Sample
    from twin.viewer.app import Snapshot

T = TypeVar("T")
AXIS_COLOURS = ("#d9534f", "#3c9d3c", "#3b6fd8")
PLOT_SAMPLES = 300  # the samples a plot shows, the latest


def plotted(snap: Snapshot) -> list[Sample]:
    """The snapshot's latest PLOT_SAMPLES samples, as the plots draw them."""
    return list(snap.samples[max(snap.count - PLOT_SAMPLES, 0) : snap.count])


def set_value(handle: viser.GuiInputHandle[T], value: T) -> None:
    """`handle.value = value`. viser's setter works, but mypy cannot see it: viser defines a
    method between the property's getter and its `@value.setter`, so the setter is lost."""
    handle.value = value  # type: ignore[misc]


def in_range(handle: viser.GuiSliderHandle[float], fallback: float) -> float:
    """A slider's value within its range, or `fallback` where it is not a number. Its number
    box sends what is typed (-20, 1e400, nan) until it loses focus: the server must not take
    that as it comes."""
    value = handle.value
    if not isinstance(value, int | float) or not math.isfinite(value):
        return fallback
    return float(min(max(value, handle.min), handle.max))


def plot(gui: viser.GuiApi, title: str, names: tuple[str, ...]) -> viser.GuiUplotHandle:
    colours = (*AXIS_COLOURS, "#888888")
    return gui.add_uplot(
        data=tuple(np.zeros(2) for _ in range(len(names) + 1)),
        series=(
            uplot.Series(label="t (s)"),
            *(
                uplot.Series(label=n, stroke=c, width=1.5)
                for n, c in zip(names, colours, strict=False)
            ),
        ),
        title=title,
        scales={"x": uplot.Scale(time=False)},
        aspect=1.6,
    )
