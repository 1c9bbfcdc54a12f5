"""`twin bench phantom`: the combined tube on the stage inserted through a phantom while the
field steers it into the walls, against the same scene without the phantom.

The insertion is the hard case for contacts: the stage pushes in at its top speed while a
field across the tube presses the tip into the wall. Each row reports the real-time factor
of the plant step (field, wrench, mj_step1/2), the contacts per step, and the deepest
penetration on any step (`Plant.worst_wall_depth`); the free-space row is the same tube, the
same programme, no phantom; each is run `ROUNDS` times, alternating with the other, and its
fastest run reported. Rows for both placements: horizontal, the stage starts at
`HORIZONTAL_START` and the field lifts the tip before the stage moves. `insert` and
`lumen_excess` are shared with tests/test_contacts.py.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from twin.bench.timing import emit
from twin.design import load_design
from twin.field import currents_for_field, load_calibration, load_coils
from twin.model import names
from twin.model.chain import FIDELITIES, Chain, Fidelity, build_chain
from twin.model.contact import ContactSettings, WallContact
from twin.model.mjcf import Configuration, ModelOptions, mount_rotation, tube_parts
from twin.model.scene import compose
from twin.phantoms.library import load_phantom
from twin.phantoms.part import PhantomPart, placed
from twin.plant import Plant, StageDrive
from twin.quasistatic import QuasiStaticModel, uniform_field

DESIGN = "combined"
CONTACT = ContactSettings()
MAGNETS = 2
TOP_SPEED = 100e-3  # m/s: the stage's top speed (scenario schema: max_speed_mm_per_s ≤ 100)
STEER_FIELD = 30e-3  # T across the tube: presses the tip into the wall as it goes in
LIFT_FIELD = 36e-3  # T up: holds the horizontal tube's tip on the entry's axis (measured)
MAX_FIELD = 50e-3  # T: the coils' reach at the tip (scenarios' max_field_mT)
RETRACT_MARGIN = 0.5e-3  # m behind the phantom's recorded stage retraction
# Horizontal, the tube's tip sags ~34 mm below the entry at rest, and lifting it swings it
# ~13 mm forward: started just behind the recorded retraction, the tip rises against the
# entry face and slides under the phantom. A user retracts further (README's scenario: -45 mm
# of the stage's ±50 mm; the shipped placements need ~31.3 mm), lifts, then inserts.
HORIZONTAL_START = -45e-3  # m


@dataclass
class Run:
    """What one insertion measured."""

    plant: Plant
    part: PhantomPart | None
    wall_seconds: float
    steps: int
    contacts: int  # summed over steps
    worst_excess: float  # m, worst segment distance beyond the lumen (−: inside)
    self_contacts: int  # steps with a contact between two tube geoms
    depth: float  # m, the deepest tube-wall penetration on any step

    @property
    def step_us(self) -> float:
        return self.wall_seconds / self.steps * 1e6

    @property
    def real_time_factor(self) -> float:
        return self.plant.timestep * self.steps / self.wall_seconds

    @property
    def contacts_mean(self) -> float:
        return self.contacts / self.steps


def scene(
    fidelity: Fidelity,
    phantom: str | None = "artery",
    placement: str = "horizontal",
    contact: ContactSettings | None = CONTACT,
    sdf: bool = False,
    stage_speed: float = TOP_SPEED,
    start: float | None = None,
) -> tuple[Plant, PhantomPart | None, Chain]:
    """The combined tube on the stage in `placement`'s configuration, retracted in front of
    `phantom` (none: free space, same stage start), resting on its stops. The stage starts at
    `start` (m); by default just behind the phantom's recorded retraction, or, horizontal, at
    `HORIZONTAL_START` so the tip can be lifted onto the entry's axis before it goes in."""
    chain = build_chain(load_design(DESIGN), magnet_count=MAGNETS)
    configuration: Configuration = "vertical" if placement == "vertical" else "horizontal"
    options = ModelOptions(fidelity, configuration, stage=True)
    loaded = load_phantom("artery" if phantom is None else phantom)
    part = placed(loaded, placement)
    if sdf:
        part = SdfPhantomPart(part.phantom, part.position, part.rotation)
    parts = [*tube_parts(chain, options)]
    if phantom is not None:
        parts.append(part)
    if contact is not None:
        parts.append(contact)
    parts.append(WallContact())
    model = compose(f"{DESIGN}_{fidelity}_{phantom}", parts).compile()
    rest = QuasiStaticModel(chain, fidelity, configuration).solve(uniform_field(np.zeros(3))).q
    if start is None and configuration == "horizontal":
        start = HORIZONTAL_START
    elif start is None:
        start = -(loaded.metadata["parameters"]["stage_retraction_mm"] * 1e-3 + RETRACT_MARGIN)
    plant = Plant(
        model,
        chain,
        load_calibration(),
        load_coils().current_limits,
        rest_shape=rest,
        stage=StageDrive(max_speed=stage_speed, start=start),
    )
    return plant, (part if phantom is not None else None), chain


class SdfPhantomPart(PhantomPart):
    """The oracle: the phantom's visual mesh collides as MuJoCo's native mesh SDF (exact,
    non-convex, slow) instead of the convex ring hulls."""

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        super().edit_spec(spec)
        from twin.phantoms import names as phantom_names
        from twin.phantoms.part import PHANTOM_CONAFFINITY, PHANTOM_CONTYPE

        name = self.phantom.name
        for k in range(len(self.phantom.hulls)):
            spec.delete(spec.geom(phantom_names.hull_geom(name, k)))
            spec.delete(spec.mesh(phantom_names.hull_mesh(name, k)))
        geom = spec.geom(phantom_names.visual_geom(name))
        geom.type = mujoco.mjtGeom.mjGEOM_SDF
        geom.contype, geom.conaffinity = PHANTOM_CONTYPE, PHANTOM_CONAFFINITY


def tube_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the tube's geoms: every geom of a body under the stage."""
    stage = model.body(names.STAGE).id
    bodies = [b for b in range(model.nbody) if _under(model, b, stage)]
    return np.flatnonzero(np.isin(model.geom_bodyid, bodies))


def _under(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return False


def lumen_excess(part: PhantomPart, points: np.ndarray) -> np.ndarray:
    """For world points (n, 3): distance to the phantom's centreline minus the local lumen
    radius (m; ≤ 0 inside). Points not yet past the entry (phantom x < 0) read −inf."""
    phantom = part.phantom
    local = (np.asarray(points) - part.position) @ part.rotation  # world -> phantom frame
    excess = np.full(len(local), -np.inf)
    for b in range(len(phantom.branch_names)):
        line = phantom.centreline[phantom.branch == b]
        radius = phantom.radius[phantom.branch == b]
        a, d = line[:-1], np.diff(line, axis=0)
        t = np.einsum("pkj,kj->pk", local[:, None] - a, d) / np.einsum("kj,kj->k", d, d)
        t = np.clip(t, 0.0, 1.0)
        nearest = a + t[..., None] * d
        dist = np.linalg.norm(local[:, None] - nearest, axis=2)
        r = radius[:-1] + t * np.diff(radius)
        best = np.min(dist - r, axis=1)
        excess = np.where(np.isneginf(excess), best, np.minimum(excess, best))
    excess[local[:, 0] < 0] = -np.inf
    return excess


def insert(
    plant: Plant,
    part: PhantomPart | None,
    depth: float,
    field_tip: Callable[[float], np.ndarray],
    seconds: float,
    step_field_at: float | None = None,
    ramp: float = 0.5,
    hold: float = 0.8,
) -> Run:
    """Ramp `field_tip` (T, world) in over `ramp` s with the stage held for `hold` s, then
    drive the stage to `depth` (m past its start) at its drive's speed, for `seconds`
    in all; with `step_field_at`, the field steps to its
    magnitude MAX_FIELD at that time (same direction). Segment sites are checked against the
    lumen and tube-tube contacts counted on every step."""
    model, data = plant.model, plant.data
    coils, calibration = load_coils(), plant.field
    tube = tube_geoms(model)
    segments = np.array(
        [model.site(names.segment(k)).id for k in range(len(plant.chain.segment_arcs()))]
    )
    steps = round(seconds / plant.timestep)
    control = max(1, round(0.01 / plant.timestep))  # currents updated at 100 Hz
    # What the checks need is copied each step and checked after the run: checked between
    # the steps, their numpy work would evict MuJoCo's working set from the caches and slow
    # the steps it times by 13-30 % (measured), which a run does not pay.
    positions = np.empty((steps, len(segments), 3))
    pairs = []
    contacts = 0
    wall = 0.0
    for n in range(steps):
        t = n * plant.timestep
        if t >= hold:
            plant.set_stage_target(plant.stage.start + depth)
        if n % control == 0:
            wanted = min(t / ramp, 1.0) * np.asarray(field_tip(t))
            if step_field_at is not None and t >= step_field_at:
                wanted = MAX_FIELD * wanted / np.linalg.norm(wanted)
            tip = plant.data.xpos[model.body(names.magnet(0)).id]
            plant.set_currents(
                currents_for_field(calibration, wanted, tip, coils.current_limits).currents
            )
        start = time.perf_counter()
        plant.step()
        wall += time.perf_counter() - start
        contacts += data.ncon
        if data.ncon:
            pairs.append(data.contact.geom[: data.ncon].copy())
        positions[n] = data.site_xpos[segments]
    self_contacts = sum(bool(np.isin(p, tube).all(axis=1).any()) for p in pairs)
    worst = -np.inf
    if part is not None:
        worst = max(float(np.max(lumen_excess(part, p))) for p in positions)
    return Run(plant, part, wall, steps, contacts, worst, self_contacts, plant.worst_wall_depth)


def steering(
    placement: str,
    turn_at: float,
    angle: float = math.radians(45),
    magnitude: float | None = None,
    turn_time: float = 0.3,
) -> Callable[[float], np.ndarray]:
    """The wanted field (T, world) against time: along the lumen's axis until `turn_at`
    (the tip enters straight), then turned over `turn_time` to `angle` off it towards the base
    frame's +y, so the tip
    bends onto its stops and drags along the wall. Horizontal, the axis is the base's +z
    (up) instead: only a field pointing up holds the 100 mm tube's tip at the entry against
    gravity, and gravity presses the rest of it onto the lumen's floor."""
    rotation = mount_rotation("vertical" if placement == "vertical" else "horizontal")
    axis = rotation[:, 0] if placement == "vertical" else rotation[:, 2]
    if magnitude is None:
        magnitude = STEER_FIELD if placement == "vertical" else LIFT_FIELD

    def wanted(t: float) -> np.ndarray:
        turn = angle * min(max((t - turn_at) / turn_time, 0.0), 1.0)
        return magnitude * (math.cos(turn) * axis + math.sin(turn) * rotation[:, 1])

    return wanted


BENCH_SECONDS = 4.0
BENCH_STAGE_END = 28e-3  # m: where the insertion ends (~59 mm past the entry)
BENCH_TURN = 1.1  # s: the field turns once the stage has moved 30 mm
PLACEMENTS = ("vertical", "horizontal")
ROUNDS = 3  # alternating, best of: noise on a shared machine only adds time


def fastest(fidelity: Fidelity, placement: str) -> dict[str | None, Run]:
    """The bench's insertion without and with the artery, `ROUNDS` times alternating, and
    each one's fastest run (the runs are identical but for their wall time)."""
    scenes = {phantom: scene(fidelity, phantom, placement) for phantom in (None, "artery")}
    best: dict[str | None, Run] = {}
    for _ in range(ROUNDS):
        for phantom, (plant, part, _) in scenes.items():
            plant.reset()
            result = insert(
                plant,
                part,
                BENCH_STAGE_END - plant.stage.start,
                steering(placement, BENCH_TURN),
                BENCH_SECONDS,
            )
            if phantom not in best or result.wall_seconds < best[phantom].wall_seconds:
                best[phantom] = result
    return best


def run(as_json: bool) -> None:
    rows = []
    for fidelity in FIDELITIES:
        for placement in PLACEMENTS:
            free = None
            for phantom, result in fastest(fidelity, placement).items():
                plant = result.plant
                row = {
                    "fidelity": fidelity,
                    "placement": placement,
                    "scene": "free" if phantom is None else phantom,
                    "timestep_ms": plant.timestep * 1e3,
                    "real_time_factor": result.real_time_factor,
                    "step_us": result.step_us,
                    "contacts_mean": result.contacts_mean,
                    "max_penetration_mm": result.depth * 1e3,
                    "lumen_excess_mm": (  # null without a phantom: no lumen to leave
                        result.worst_excess * 1e3 if math.isfinite(result.worst_excess) else None
                    ),
                    "cost_vs_free": 1.0 if free is None else result.step_us / free,
                }
                free = free or result.step_us
                rows.append(row)
    emit(
        "combined tube inserted through the artery at top stage speed, steered into the wall "
        f"(horizontal: retracted to -45 mm, lifted, then inserted; best of {ROUNDS})",
        rows,
        as_json,
    )
