"""Contact between the tube and phantom walls: the sensors that read it.

The tube's geoms collide with the environment only (`TUBE_CONTYPE`/`TUBE_CONAFFINITY` in
`mjcf.py`), so every contact of the tube's subtree is a wall contact. A wall force means
little without the wall representation it came from (DOMAIN.md §6: the same push read 99 /
35 / 22 mN on hulls / boxes / flex): runs report both."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from twin.model import names


@dataclass(frozen=True)
class WallContact:
    """Two contact sensors on the tube's subtree: the walls' net force on it, and the
    deepest contact (its penetration)."""

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        tube = names.link(0)
        for name, data, reduce in (
            (names.WALL_FORCE, "found force", "netforce"),
            (names.WALL_DEPTH, "dist", "mindist"),
        ):
            sensor = spec.add_sensor(
                name=name,
                type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_XBODY,
                objname=tube,
            )
            sensor.intprm[0] = _data_bits(data)
            sensor.intprm[1] = _REDUCE[reduce]
            sensor.intprm[2] = 1  # num: one slot


_REDUCE = {"none": 0, "mindist": 1, "maxforce": 2, "netforce": 3}
_DATA = ["found", "force", "torque", "dist", "pos", "normal", "tangent", "linvel", "angvel"]


def _data_bits(fields: str) -> int:
    return sum(1 << _DATA.index(name) for name in fields.split())
