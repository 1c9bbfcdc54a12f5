"""MuJoCo plus the coil field: every physics step the field and its gradient are evaluated at
the magnets' current poses and applied as a wrench (τ = μ × B, F = (μ·∇)B)."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import mujoco
import numpy as np

from twin.errors import TwinError
from twin.field import FieldSource, check_moments
from twin.field.wrench import apply_kernel
from twin.model import names
from twin.model.chain import Chain

ON_STOP = 0.99  # a primary flexure at ≥ 99 % of θ_i^max is on its stop
# Beyond 102 % it has sailed past it: the model is wrong there. Unless only for one physics
# step: MuJoCo adds a limit row once a joint is past its range, so a flexure arriving at ω
# goes ω·dt past its stop on the step it arrives and is back on it the next (`SimLoop`
# counts those apart).
PAST_STOP = 1.02
REST_SETTLE = 0.5  # s with the coils off before time 0
WARNINGS = [
    name.removeprefix("mjWARN_").lower()
    for name in mujoco.mjtWarning.__members__
    if name.startswith("mjWARN_")
]
_RESET_CHECKS = [
    int(w)
    for w in (
        mujoco.mjtWarning.mjWARN_BADQPOS,
        mujoco.mjtWarning.mjWARN_BADQVEL,
        mujoco.mjtWarning.mjWARN_BADQACC,
    )
]


@dataclass(frozen=True)
class PlantState:
    """The plant's true state: what sensors may read and metrics compare against."""

    time: float
    currents: np.ndarray  # (3,) A
    segment_positions: np.ndarray  # (N, 3) segment end points
    tip_position: np.ndarray  # (3,)
    tip_rotation: np.ndarray  # (3, 3); column 0 is the tube axis at the tip
    magnet_positions: np.ndarray  # (m, 3)
    field_at_tip: np.ndarray  # (3,) T, at the first magnet
    primary_angles: np.ndarray  # (2N,) rad
    stop_ratio: float  # max |primary| / θ_i^max
    link_positions: np.ndarray  # (2N+1, 3) link frame origins: the base, then each joint
    link_rotations: np.ndarray  # (2N+1, 3, 3) link frames; column 0 is the local tube axis
    link_quaternions: np.ndarray  # (2N+1, 4) wxyz of the same frames (MuJoCo's xquat)
    stage_position: float = 0.0  # m along the tube axis (the paper's p); 0 without a stage
    wall_force: float = 0.0  # N, |net force| of the phantoms' walls on the tube
    wall_depth: float = 0.0  # m, the deepest tube-wall penetration now (0: none)
    # the scene's joint positions the other fields were computed from (to re-render them)
    qpos: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class StageDrive:
    """The insertion stage's controller: it moves the slide's set point towards the target
    no faster than `max_speed`, as a stage controller's velocity limit does."""

    max_speed: float = 10e-3  # m/s
    start: float = 0.0  # m, where it stands at rest


class Plant:
    """Steps a compiled scene: the tube (on its mount or stage) among whatever else the scene
    holds, driven by the coil field on its tip magnets and by the stage's drive."""

    def __init__(
        self,
        model: mujoco.MjModel,
        chain: Chain,
        field: FieldSource,
        current_limits: np.ndarray,
        moment_scale: float = 1.0,
        rest_shape: np.ndarray | None = None,
        stage: StageDrive = StageDrive(),
    ) -> None:
        self.chain = chain
        self.field = field
        self.model = model
        self.data = mujoco.MjData(self.model)
        self.current_limits = np.asarray(current_limits, dtype=float)  # A, each pair's amplifier
        self._limits = self.current_limits.tolist()
        self.currents = np.zeros(3)
        self.stage = stage
        self.stage_target = stage.start
        # The magnets are consecutive bodies: a slice gives views, not copies, every step.
        first = self.model.body(names.magnet(0)).id
        self._magnets = slice(first, first + chain.magnet_count)
        self._moment = chain.dipole_moment * moment_scale
        self._segments = np.array(
            [self.model.site(names.segment(k)).id for k in range(len(chain.segment_arcs()))]
        )
        self._tip = self.model.site(names.TIP).id
        self._links = np.array([self.model.body(names.link(j)).id for j in range(len(chain.links))])
        primaries = [
            names.flexure_joint(j, "beta" if f.primary == "y" else "gamma")
            for j, f in enumerate(chain.flexures)
        ]
        self._primary_qpos = np.array([self.model.joint(n).qposadr[0] for n in primaries])
        self._limit = chain.flexures[0].limit
        self._stage_qpos, self._stage_ctrl = _stage_indices(model)
        self._tube_qpos = tube_qpos(model)
        self._wall_force, self._wall_depth = _sensor_slices(model)
        self.worst_wall_depth = 0.0  # m, deepest penetration on any physics step since reset
        self._kinematic_qpos = self.data.qpos.copy()
        self._field_at_tip = np.zeros(3)
        self._first_magnet = first
        self._apply = apply_kernel()
        self._bind()
        # Start from rest: a tube released straight would fall onto its stops and bounce.
        self._rest_shape = model.qpos0[self._tube_qpos] if rest_shape is None else rest_shape
        self.reset()
        check_moments(self._moment * self.data.xmat[self._magnets, 0::3])

    def _bind(self) -> None:
        """The mjData arrays `step` reads and writes every physics step (views into the
        buffers MuJoCo allocated with `data`, which live as long as it does)."""
        data = self._bound = self.data
        self._xpos = data.xpos
        self._xmat = data.xmat
        self._xfrc = data.xfrc_applied
        self._qpos = data.qpos
        self._site_xpos = data.site_xpos
        self._site_xmat = data.site_xmat
        self._xquat = data.xquat
        self._sensordata = data.sensordata

    @property
    def has_stage(self) -> bool:
        return self._stage_ctrl is not None

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        """s, as `state().time`."""
        return float(self.data.time)

    def set_currents(self, currents: np.ndarray) -> bool:
        """Drive the coils; an amplifier asked for more than its limit gives its limit, as the
        rig's do. True if one was."""
        asked = np.array(currents, dtype=float)  # a copy: the caller may reuse its array
        values = asked.tolist()
        if asked.shape != (3,) or not all(map(math.isfinite, values)):
            raise TwinError(
                f"coil currents must be 3 finite numbers (A, one a coil pair), got {values} — "
                "check the controller's Command"
            )
        # Python floats: this runs every control tick, and numpy's clip costs ~4 µs
        if all(abs(a) <= limit for a, limit in zip(values, self._limits, strict=True)):
            self.currents = asked
            return False
        self.currents = np.clip(asked, -self.current_limits, self.current_limits)
        return True

    def set_stage_target(self, position: float) -> None:
        """Where the stage should go (m); it gets there at its drive's speed limit."""
        self.stage_target = float(position)

    def step(self) -> None:
        # mj_step1 brings the magnets' poses up to date before the wrench is computed.
        model, data = self.model, self.data
        mujoco.mj_step1(model, data)
        if data is not self._bound:  # someone gave the plant a new MjData
            self._bind()
        # The poses are read and the wrench written through arrays bound once (`_bind`): each
        # `data.xpos` builds a new view, and fancy indexing copies.
        B, dBdp = self.field.field_and_gradient(self._xpos[self._magnets], self.currents)
        self._apply(self._first_magnet, self._moment, self._xmat, B, dBdp, self._xfrc)
        self._field_at_tip = B[0]
        if self._stage_ctrl is not None:
            setpoint = data.ctrl[self._stage_ctrl]
            reach = self.stage.max_speed * self.timestep
            data.ctrl[self._stage_ctrl] = setpoint + min(
                max(self.stage_target - setpoint, -reach), reach
            )
        # mj_step2 integrates qpos; the kinematics in data (xpos, sites, cameras) stay those
        # of the qpos before it: that is the qpos a state read now describes.
        self._kinematic_qpos[:] = self._qpos
        mujoco.mj_step2(model, data)
        if self._wall_depth is not None:  # the contact sensors are evaluated in mj_step2
            depth = -float(data.sensordata[self._wall_depth][0])
            if depth > self.worst_wall_depth:
                self.worst_wall_depth = depth

    def reset(self) -> None:
        """Put the tube at rest with the coils off, at time 0.

        The initial pose (the quasi-static rest shape, if given) has its flexures exactly on
        their stops, where MuJoCo's limit rows are not yet active; a short settle lets them
        engage, so the run does not begin with a one-step fall past the stops."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._tube_qpos] = self._rest_shape
        self.currents = np.zeros(3)
        self.stage_target = self.stage.start
        if self._stage_ctrl is not None:
            self.data.qpos[self._stage_qpos] = self.data.ctrl[self._stage_ctrl] = self.stage.start
        for _ in range(round(REST_SETTLE / self.timestep)):
            self.step()
        self.data.qvel[:] = 0
        self.data.time = 0.0
        for i in range(len(WARNINGS)):
            self.data.warning[i].number = 0
        mujoco.mj_forward(self.model, self.data)
        self._kinematic_qpos[:] = self.data.qpos
        self.worst_wall_depth = 0.0

    def state(self) -> PlantState:
        data = self.data
        if data is not self._bound:
            self._bind()
        # Through the arrays bound once (each `data.X` builds a new view); every field is
        # still its own copy, as a snapshot must be.
        qpos, xpos, site_xpos, sensordata = self._qpos, self._xpos, self._site_xpos, None
        primary = qpos[self._primary_qpos]  # fancy indexing: already a copy
        if self._wall_force is not None or self._wall_depth is not None:
            sensordata = self._sensordata
        wall_force = 0.0
        if sensordata is not None and self._wall_force is not None:
            force = sensordata[self._wall_force][1:]
            wall_force = math.sqrt(force.dot(force))  # np.linalg.norm's own arithmetic
        wall_depth = 0.0
        if sensordata is not None and self._wall_depth is not None:
            wall_depth = max(0.0, -float(sensordata[self._wall_depth][0]))
        return PlantState(
            time=self.time,
            currents=self.currents.copy(),
            segment_positions=site_xpos[self._segments],
            tip_position=site_xpos[self._tip].copy(),
            tip_rotation=self._site_xmat[self._tip].reshape(3, 3).copy(),
            magnet_positions=xpos[self._magnets].copy(),
            field_at_tip=self._field_at_tip.copy(),
            primary_angles=primary,
            stop_ratio=self._ratio(primary),
            link_positions=xpos[self._links],
            link_rotations=self._xmat[self._links].reshape(-1, 3, 3),
            link_quaternions=self._xquat[self._links],
            qpos=self._kinematic_qpos.copy(),
            stage_position=(float(qpos[self._stage_qpos]) if self._stage_qpos is not None else 0.0),
            wall_force=wall_force,
            wall_depth=wall_depth,
        )

    def stop_ratio(self, qpos: np.ndarray | None = None) -> float:
        """max |primary| / θ_i^max of the scene's `qpos` (by default the plant's now)."""
        q = self._qpos if qpos is None else qpos
        return self._ratio(q[self._primary_qpos])

    def _ratio(self, primary: np.ndarray) -> float:
        return float(np.abs(primary).max() / self._limit)

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters since the last reset, by name, non-zero ones only."""
        # Indexing mjData.warning is 10x faster than iterating it (the viewer asks 30 times/s).
        counts = [self.data.warning[i].number for i in range(len(WARNINGS))]
        return {name: int(n) for name, n in zip(WARNINGS, counts, strict=True) if n}

    def reset_by(self) -> str | None:
        """The check MuJoCo reset the state by (time runs back), if it did since the last
        reset: it does so on its own after a non-finite or huge position, velocity or
        acceleration (`badqpos`, `badqvel`, `badqacc`)."""
        warning = self.data.warning
        for check in _RESET_CHECKS:
            if warning[check].number:
                return WARNINGS[check]
        return None

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())


def tube_qpos(model: mujoco.MjModel) -> np.ndarray:
    """qpos addresses of the tube's joints: every joint of the scene but the stage's."""
    tube = [j for j in range(model.njnt) if model.joint(j).name != names.STAGE]
    return model.jnt_qposadr[tube]


def rest_pose(model: mujoco.MjModel, rest_shape: np.ndarray, stage: float) -> np.ndarray:
    """The scene's qpos with the tube in `rest_shape` and the stage (if any) at `stage`."""
    qpos = model.qpos0.copy()
    qpos[tube_qpos(model)] = rest_shape
    stage_qpos, _ = _stage_indices(model)
    if stage_qpos is not None:
        qpos[stage_qpos] = stage
    return qpos


def _stage_indices(model: mujoco.MjModel) -> tuple[int | None, int | None]:
    """qpos address and actuator index of the insertion stage, if the scene has one."""
    try:
        return int(model.joint(names.STAGE).qposadr[0]), int(model.actuator(names.STAGE).id)
    except KeyError:
        return None, None


def _sensor_slices(model: mujoco.MjModel) -> tuple[slice | None, slice | None]:
    """Where the wall-contact sensors' readings sit in sensordata, if the scene has them."""
    found: list[slice | None] = []
    for name in (names.WALL_FORCE, names.WALL_DEPTH):
        try:
            sensor = model.sensor(name)
        except KeyError:
            found.append(None)
            continue
        start = int(sensor.adr[0])
        found.append(slice(start, start + int(sensor.dim[0])))
    return found[0], found[1]


@contextlib.contextmanager
def warnings_counted_not_printed() -> Iterator[None]:
    """MuJoCo's own warning handler prints each warning and appends it to MUJOCO_LOG.TXT in
    the working folder; the plant counts them all the same (`Plant.warnings`), and the run's
    health reports them. Where nothing holds them for a user (a sweep's worker, a dm_env
    step), they are left to be counted, not printed."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_counted)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _counted(message: str) -> None:
    pass
