"""PNG maps of |B| and |∂B/∂p| over the workspace mid-planes, for `twin field map`."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt
import numpy as np

from twin.atomic import check_replaceable, write_bytes
from twin.field.coils import CoilSystem
from twin.field.source import FieldSource

SAMPLES = 161  # along x in each plane
AXIS_NAMES = "xyz"
QUANTITIES = [("B.png", "|B| (mT)"), ("gradB.png", "|∂B/∂p| (mT/mm)")]


def write_maps(
    model: FieldSource, coils: CoilSystem, currents: list[float], folder: Path
) -> list[Path]:
    """Write B.png (|B| in mT) and gradB.png (Frobenius norm of ∂B/∂p in mT/mm)."""
    for name, _ in QUANTITIES:  # both or neither
        check_replaceable(folder / name, "file", overwrite=False)
    planes = [_plane(model, coils, currents, 1), _plane(model, coils, currents, 2)]
    label = ", ".join(f"{i:g}" for i in currents)
    written = []
    for index, (name, quantity) in enumerate(QUANTITIES):
        figure, panels = plt.subplots(1, 2, figsize=(11, 4.2))
        for panel, (u, v, second, maps) in zip(panels, planes, strict=True):
            image = panel.pcolormesh(1e3 * u, 1e3 * v, maps[index], shading="auto")
            fixed = "z" if second == 1 else "y"
            panel.set(
                aspect="equal",
                title=f"{quantity} on {fixed} = 0",
                xlabel="x (mm)",
                ylabel=f"{AXIS_NAMES[second]} (mm)",
            )
            figure.colorbar(image, ax=panel, shrink=0.8)
        figure.suptitle(f"{coils.name} field for currents ({label}) A")
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=110)
        plt.close(figure)
        write_bytes(folder / name, buffer.getvalue())
        written.append(folder / name)
    return written


def _plane(
    model: FieldSource, coils: CoilSystem, currents: list[float], second: int
) -> tuple[np.ndarray, np.ndarray, int, tuple[np.ndarray, np.ndarray]]:
    """|B| and |∂B/∂p| on the plane through the centre spanned by x and axis `second`."""
    extent = coils.workspace_radius if second == 1 else coils.workspace_height / 2
    samples = round(SAMPLES * extent / coils.workspace_radius)
    u, v = np.meshgrid(
        np.linspace(-coils.workspace_radius, coils.workspace_radius, SAMPLES),
        np.linspace(-extent, extent, samples),
    )
    points = np.zeros((u.size, 3))
    points[:, 0], points[:, second] = u.ravel(), v.ravel()
    field, gradient = model.field_and_gradient(points, np.asarray(currents))
    magnitude = 1e3 * np.linalg.norm(field, axis=1)
    slope = np.linalg.norm(gradient, axis=(1, 2))  # T/m is mT/mm
    outside = ~coils.contains(points)
    magnitude[outside] = slope[outside] = np.nan
    return u, v, second, (magnitude.reshape(u.shape), slope.reshape(u.shape))
