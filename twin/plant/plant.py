"""MuJoCo plus the coil field: every physics step the field and its gradient are evaluated at
the magnets' current poses and applied as a wrench (τ = μ × B, F = (μ·∇)B)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin.field import FieldSource, check_moments, magnet_wrench
from twin.model.chain import Chain
from twin.model.mjcf import ModelOptions, build_spec

ON_STOP = 0.99  # a primary flexure at ≥ 99 % of θ_i^max is on its stop
PAST_STOP = 1.02  # beyond 102 % it has sailed past it: the model is wrong there
REST_SETTLE = 0.5  # s with the coils off before time 0
WARNINGS = [
    name.removeprefix("mjWARN_").lower()
    for name in mujoco.mjtWarning.__members__
    if name.startswith("mjWARN_")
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


class Plant:
    def __init__(
        self,
        chain: Chain,
        name: str,
        options: ModelOptions,
        field: FieldSource,
        moment_scale: float = 1.0,
        initial_qpos: np.ndarray | None = None,
    ) -> None:
        self.chain = chain
        self.field = field
        self.model = build_spec(chain, name, options).compile()
        self.data = mujoco.MjData(self.model)
        self.currents = np.zeros(3)
        # The magnets are consecutive bodies: a slice gives views, not copies, every step.
        first = self.model.body("magnet0").id
        self._magnets = slice(first, first + chain.magnet_count)
        self._moment = chain.dipole_moment * moment_scale
        self._segments = np.array(
            [self.model.site(f"segment{k:02d}").id for k in range(len(chain.segment_arcs()))]
        )
        self._tip = self.model.site("tip").id
        self._links = np.array(
            [self.model.body(f"link{j:02d}").id for j in range(len(chain.links))]
        )
        limited = np.flatnonzero(self.model.jnt_limited)
        self._primary_qpos = self.model.jnt_qposadr[limited]
        self._limit = chain.flexures[0].limit
        self._field_at_tip = np.zeros(3)
        # Start from rest: a tube released straight would fall onto its stops and bounce.
        self._initial_qpos = self.model.qpos0.copy() if initial_qpos is None else initial_qpos
        self.reset()
        check_moments(self._moment * self.data.xmat[self._magnets, 0::3])

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def set_currents(self, currents: np.ndarray) -> None:
        self.currents = np.asarray(currents, dtype=float).copy()

    def step(self) -> None:
        # mj_step1 brings the magnets' poses up to date before the wrench is computed.
        mujoco.mj_step1(self.model, self.data)
        positions = self.data.xpos[self._magnets]
        axes = self.data.xmat[self._magnets, 0::3]  # body x axis = dipole direction
        B, dBdp = self.field.field_and_gradient(positions, self.currents)
        forces, torques = magnet_wrench(B, dBdp, self._moment * axes)
        self.data.xfrc_applied[self._magnets, :3] = forces
        self.data.xfrc_applied[self._magnets, 3:] = torques
        self._field_at_tip = B[0]
        mujoco.mj_step2(self.model, self.data)

    def reset(self) -> None:
        """Put the tube at rest with the coils off, at time 0.

        The initial pose (the quasi-static rest shape, if given) has its flexures exactly on
        their stops, where MuJoCo's limit rows are not yet active; a short settle lets them
        engage, so the run does not begin with a one-step fall past the stops."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self._initial_qpos
        self.currents = np.zeros(3)
        for _ in range(round(REST_SETTLE / self.timestep)):
            self.step()
        self.data.qvel[:] = 0
        self.data.time = 0.0
        for i in range(len(WARNINGS)):
            self.data.warning[i].number = 0
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> PlantState:
        primary = self.data.qpos[self._primary_qpos].copy()
        return PlantState(
            time=float(self.data.time),
            currents=self.currents.copy(),
            segment_positions=self.data.site_xpos[self._segments].copy(),
            tip_position=self.data.site_xpos[self._tip].copy(),
            tip_rotation=self.data.site_xmat[self._tip].reshape(3, 3).copy(),
            magnet_positions=self.data.xpos[self._magnets].copy(),
            field_at_tip=self._field_at_tip.copy(),
            primary_angles=primary,
            stop_ratio=float(np.max(np.abs(primary)) / self._limit),
            link_positions=self.data.xpos[self._links].copy(),
            link_rotations=self.data.xmat[self._links].reshape(-1, 3, 3).copy(),
            link_quaternions=self.data.xquat[self._links].copy(),
        )

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters since the last reset, by name, non-zero ones only."""
        # Indexing mjData.warning is 10x faster than iterating it (the viewer asks 30 times/s).
        counts = [self.data.warning[i].number for i in range(len(WARNINGS))]
        return {name: int(n) for name, n in zip(WARNINGS, counts, strict=True) if n}

    def was_reset(self) -> bool:
        """MuJoCo resets the state on its own after a bad acceleration (time runs back)."""
        return bool(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())
