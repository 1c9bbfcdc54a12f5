"""A scene is composed from parts, each editing one MjSpec (mjlab's SceneCfg, dm_control's
Arena.attach): the physics settings, the mount, the stage, the tube, phantoms, sensors'
cameras and lights. Adding a part is adding one object to the list."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol

import mujoco


class ScenePart(Protocol):
    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        """Add this part's elements to `spec`; parts later in the list may build on them
        (the tube on the stage or mount, a wall sensor on the tube and the phantoms)."""
        ...


def compose(name: str, parts: Iterable[ScenePart]) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = name
    for part in parts:
        part.edit_spec(spec)
    return spec
