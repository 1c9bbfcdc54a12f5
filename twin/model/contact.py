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


@dataclass(frozen=True)
class ContactSettings:
    """Contact settings of phantom scenes, on every geom that collides (the tube's and the
    phantoms' colliders; only phantom scenes include this part).

    Measured with `twin bench phantom` and tests/test_contacts.py (combined tube, stage at
    100 mm/s, 5 ms step): MuJoCo's defaults let the tube sink 0.65-1.7 mm into the hulls
    (about the stage's 0.5 mm per step times the 20 ms contact time constant); a 0.3 mm
    margin with a 10 ms time constant keeps the vertical insertion at 0 mm penetration and
    ~1.8 mm inside the lumen, at no measurable cost, but horizontal, steered towards the
    external branch, the tip runs into the fork's divider at 100 mm/s and sinks 0.75 mm
    (spherical 1.36 mm). A 5 ms time constant (one step; the scenes run with `refsafe` off,
    so MuJoCo does not clamp it to two) holds that to 0.32 mm (spherical 0.26 mm) and leaves
    the other cases at 0-0.08 mm, with no warnings. `speculative` contacts are slower
    (2-5x) and their contact `dist` is a time of impact, not a depth, so the wall-depth
    sensor reads nonsense with them: off. `multiccd` stays on (MuJoCo 4's default).

    What contacts cost (planar, horizontal artery, the bench's dearest row; MuJoCo timers):
    ~265 us per mj_step against ~83 us in free space. Collision takes ~124 us (broad phase
    ~19, narrow ~105: the midphase hands the narrow phase ~190 capsule-hull pairs a step for
    ~7 contacts, the 3 mm tube being close to every hull of a 4-7 mm lumen), the solver 76 us
    against 32 (2.6 Newton iterations over ~55 rows against 1.2 over ~47). What does not take
    it down: ccd_iterations 10 / tolerance 1e-4; margins below 0.3 mm (0.05 mm: -5 %, and the
    tube sinks 0.53 mm); solver iterations 10 / tolerance 1e-6; elliptic cones (slower);
    the hulls split into bodies of 12-96 (narrow phase unchanged, broad phase up); 6 sectors
    a ring. multiccd off saves ~7 % and 8 sectors a ring ~12 %, but the tube then sinks
    0.14 / 0.22 mm into a wall, and its segments reach 0.3-0.4 mm further out of the lumen's
    middle; the midphase off costs +60 %; rings merged into longer hulls intrude into the
    lumen. Fewer tube bodies against the hulls is what would take it down."""

    margin: float = 0.3e-3
    gap: float = 0.0
    solref: tuple[float, float] = (0.005, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    friction: float = 0.3
    multiccd: bool = True
    speculative: bool = False
    timestep: float | None = None

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        if self.timestep is not None:
            spec.option.timestep = self.timestep
        if not self.multiccd:
            spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_MULTICCD
        if self.speculative:
            spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SPECULATIVE
        for geom in spec.geoms:
            if geom.contype or geom.conaffinity:
                geom.margin = self.margin
                geom.gap = self.gap
                geom.solref = list(self.solref)
                geom.solimp = list(self.solimp)
                geom.friction = [self.friction, 0.005, 0.0001]
