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
    """Contact settings of phantom scenes, on every geom that collides (the tube's colliders
    and magnets, the phantoms' hulls; only phantom scenes include this part).

    Measured with `twin bench phantom` and tests/test_contacts.py (combined tube, stage at
    100 mm/s, 5 ms step): MuJoCo's defaults let the tube sink 0.65-1.7 mm into the hulls
    (about the stage's 0.5 mm per step times the 20 ms contact time constant). A margin
    starts the contact force before the surfaces meet, and a 5 ms time constant (one step;
    the scenes run with `refsafe` off, so MuJoCo does not clamp it to two) stops the tube
    within it. The hard case is horizontal, steered towards the external branch: the tip
    runs into the fork's divider at 100 mm/s and the stage buckles the tube behind it. A
    sweep of that insertion steered -50° to +50°, with and without the field stepped to
    50 mT (the tests' cases), found with a 0.3 mm margin and impedance 0.9-0.95 up to
    0.55 mm with a collider on every link, 0.93 mm with one for two links (fewer contacts
    share the push); this 0.4 mm margin and impedance 0.95-0.99 hold it to 0.36 mm (planar)
    and 0.31 mm (spherical), and 0 mm on the bench's rows. The margin is where the walls
    begin to push: the tube's centreline keeps ~0.2 mm further from them than with 0.3 mm
    (1.98 against 1.76 mm inside the lumen radius, vertically). `speculative` contacts are
    slower (2-5x) and their contact `dist` is a time of impact, not a depth, so the
    wall-depth sensor reads nonsense with them: off. `multiccd` stays on (MuJoCo 4's
    default).

    What contacts cost (planar, horizontal artery, the bench's dearest row; MuJoCo timers):
    ~200-215 us per mj_step against ~75 us in free space. Collision takes ~80-87 us (broad
    phase ~15, narrow ~63-71: the 3 mm tube is close to every hull of a 4-7 mm lumen, so the
    midphase and the bounding-sphere test hand the collision functions ~87 collider-hull
    pairs a step for ~6 contacts), the solver 66-68 us against 31 (2.7 Newton iterations
    over ~6 contacts, 1.2 free). One collider for two links (`mjcf.COLLIDER_LINKS`) and these
    settings took it from ~271 us (collision 124, narrow phase 105, solver 77) with a
    collider on every link. What does not take it down: ccd_iterations 10 / tolerance 1e-4;
    solver iterations 10 / tolerance 1e-6; elliptic cones (slower); the hulls split into
    bodies of 12-96 (narrow phase unchanged, broad phase up); 6 sectors a ring. multiccd off
    saves ~7 % and 8 sectors a ring ~12 %, but the tube then sinks 0.14 / 0.22 mm into a
    wall, and its segments reach 0.3-0.4 mm further out of the lumen's middle; the midphase
    off costs +60 %; rings merged into longer hulls intrude into the lumen."""

    margin: float = 0.4e-3
    gap: float = 0.0
    solref: tuple[float, float] = (0.005, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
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
