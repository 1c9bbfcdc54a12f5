"""The one simulation loop. Headless scenario runs and the viewer both drive it.

Around the loop the data flows one way: plant -> sensors -> estimator -> controller ->
coil currents -> plant. Each stage sees only the narrow types below; it runs at its own rate:
the plant every physics step, each sensor at its own rate, estimator and controller (and the
recorder) at the control rate.

A sensor sample that nothing will see — the sensor's next sample replaces it before the next
control tick, and nobody watches its channel — is skipped, not measured: the sensor advances
its noise stream as a measurement would (`Sensor.skip`), so a run is the same whether or not
anybody watches. At 6.5 Hz control a 100 Hz fibre and 30 Hz cameras take 15 and 4-5 samples
a tick, of which the estimator reads one.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, MutableSequence
from dataclasses import dataclass, field, replace
from typing import Any, Generic, Protocol, TypeVar, cast

import mujoco
import numpy as np

from twin.errors import TwinError
from twin.plant import Plant, PlantState
from twin.plant.plant import ON_STOP, PAST_STOP

R = TypeVar("R")
R_co = TypeVar("R_co", covariant=True)


def period_steps(rate_hz: float, timestep: float, what: str) -> int:
    """A stage's period in whole physics steps (dm_control counts rates the same way).

    A rate above the physics rate cannot be run and is refused. One that does not divide the
    physics rate runs at the nearest rate that does, and that effective rate is what every
    stage uses (the PI's and the filters' dt included) and what runs report."""
    physics_hz = 1.0 / timestep
    if not 0 < rate_hz <= physics_hz * (1 + 1e-9):
        raise TwinError(
            f"{what} = {rate_hz:g} Hz is not within (0, {physics_hz:g}] Hz, the physics rate "
            f"({1e3 * timestep:g} ms steps) — choose a lower rate"
        )
    return max(1, round(physics_hz / rate_hz))


def effective_rate(rate_hz: float, timestep: float, what: str) -> float:
    """The rate a stage asked to run at `rate_hz` really runs at (see `period_steps`)."""
    return 1.0 / (period_steps(rate_hz, timestep, what) * timestep)


@dataclass(frozen=True)
class Channel(Generic[R_co]):
    """The typed key of one sensor's samples: `readings.latest(FBG)` is an `FbgMeasurement`
    (or None), with no string keys or isinstance checks in the stages that read it.

    A channel that is not `recorded` (camera images: 120 kB a frame) reaches the estimator,
    the controller and `run`'s `on_sample` at its tick, but is left out of `loop.samples`."""

    name: str
    recorded: bool = True


class Readings(Mapping[str, object]):
    """Each sensor's latest sample at one tick, by channel; a sample is None while the
    sensor has dropped out. Immutable: a recorded tick keeps what it saw."""

    __slots__ = ("_values",)

    def __init__(self, values: Mapping[str, object] | None = None) -> None:
        self._values = dict(values or {})

    def latest(self, channel: Channel[R]) -> R | None:
        # The channel's type is the sensor's reading type: the loop stores each sensor's
        # measure() under its own channel, so the cast states what was stored.
        return cast("R | None", self._values.get(channel.name))

    def __getitem__(self, name: str) -> object:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def without(self, names: frozenset[str]) -> Readings:
        return Readings({k: v for k, v in self._values.items() if k not in names})


@dataclass(frozen=True)
class Estimate:
    """What the estimator believes about the tube; `sources` holds each contributor's own
    estimate (e.g. the quasi-static model's) under its name."""

    time: float
    tip_position: np.ndarray
    tip_rotation: np.ndarray
    segment_positions: np.ndarray
    magnet_positions: np.ndarray
    converged: bool = True  # False when a model solve or filter did not converge
    sources: Mapping[str, Estimate] = field(default_factory=dict)
    dropped: tuple[str, ...] = ()  # sensors whose sample was missing this tick
    # the tick's readings, for controllers that look at a sensor themselves (a camera)
    readings: Readings = field(default_factory=Readings)

    @property
    def finite(self) -> bool:
        return bool(np.isfinite(self.tip_position).all() and np.isfinite(self.tip_rotation).all())


@dataclass(frozen=True)
class Target:
    """What a tracking controller wants now: a tip position and the tip angles for it."""

    position: np.ndarray  # (3,) m
    angles: np.ndarray  # (2,) θ_y, θ_z in the base frame, rad


@dataclass(frozen=True)
class Command:
    """What the controller asks of the rig until its next tick."""

    currents: np.ndarray  # (3,) A, what the amplifiers are asked for (they clip at their limits)
    field: np.ndarray  # (3,) T, the field the controller wanted at the tip
    # the coils could not make it: `currents` were scaled down (or, in the record, clipped)
    saturated: bool
    target: Target | None = None
    stage_target: float | None = None  # m, where the insertion stage should go (None: stay)


class Sensor(Protocol[R_co]):
    """A measurement of the plant, taken every period of its rate (mjlab's Sensor[T]):
    configured when built, it may add elements to the scene (cameras, lights) before the
    scene compiles, is initialised on the compiled model, and returns typed readings."""

    @property
    def channel(self) -> Channel[R_co]:
        """The key of its readings (`Readings.latest`)."""
        ...

    @property
    def rate_hz(self) -> float:
        """The rate it asks for; the loop runs it at the nearest whole number of steps."""
        ...

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        """Add what it needs to the scene before it compiles (most sensors need nothing)."""
        ...

    def initialize(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Bind to the compiled scene the plant steps (a renderer, element ids)."""
        ...

    def reset(self) -> None:
        """Forget everything of the last run (noise streams restart from their seeds)."""
        ...

    def measure(self, truth: PlantState) -> R_co | None:
        """A sample of the plant now (the model's data is at the same instant); None when
        the sensor dropped out."""
        ...

    def skip(self, time: float) -> None:
        """A sample at `time` (s) that nothing will see: advance what `measure` would have
        (its noise stream, by the same draws), without measuring."""
        ...


class ReadsTheStateOnly:
    """For sensors that read `PlantState` alone: nothing to add to the scene or bind to."""

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        pass

    def initialize(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        pass


class Estimator(Protocol):
    """What the rig would know of the tube, from its sensors and the currents it commanded."""

    def reset(self) -> None:
        """Forget the last run: filters back to their initial beliefs."""
        ...

    def update(self, time: float, readings: Readings, currents: np.ndarray) -> Estimate:
        """The estimate at `time` (s) from each sensor's latest sample (by sensor name) and
        the coil currents (3,) A now flowing. A non-finite estimate counts as divergence."""
        ...


class Controller(Protocol):
    """Turns the estimate into the next command, every control period."""

    def reset(self) -> None:
        """Forget the last run: integrators and programmes back to their start."""
        ...

    def update(self, time: float, estimate: Estimate) -> Command:
        """The command for `time` (s); it holds until the next control tick."""
        ...


@dataclass(frozen=True)
class Sample:
    """One control tick as recorded: the truth, the sensors' latest samples, the estimate and
    the command that followed."""

    truth: PlantState
    readings: Readings
    estimate: Estimate
    command: Command


@dataclass(frozen=True)
class Decision:
    """A control tick up to its controller (`SimLoop.run_to_decision` stops there): the
    truth, the estimate as the estimator made it (the record's), and what the controller
    is given — the estimate with the tick's readings, unrecorded channels included."""

    truth: PlantState
    estimate: Estimate
    seen: Estimate


@dataclass(frozen=True)
class Walls:
    """What the scene's walls are made of, and how deep into them the tube may go: a wall
    force or a penetration means little without the representation it came from."""

    representation: str = ""  # e.g. "artery: ring_hulls"; empty without phantoms
    depth_limit: float = math.inf  # m
    force_limit: float = math.inf  # N


@dataclass
class Health:
    """Numerical trouble is counted, never silent."""

    ticks: int = 0
    saturated_ticks: int = 0
    unconverged_ticks: int = 0
    diverged_ticks: int = 0
    dropped_ticks: dict[str, int] = field(default_factory=dict)
    stopped: str = ""  # why the run ended early, if it did
    on_stop_ticks: int = 0
    past_stop_ticks: int = 0
    # past PAST_STOP on the tick's physics step alone: arriving on a stop (`plant.PAST_STOP`)
    stop_arrival_ticks: int = 0
    worst_stop_ratio: float = 0.0
    non_finite: bool = False
    mujoco_warnings: dict[str, int] = field(default_factory=dict)
    wall_seconds: float = 0.0
    sim_seconds: float = 0.0
    rates: dict[str, float] = field(default_factory=dict)  # effective, Hz, by stage
    worst_wall_depth: float = 0.0  # m, deepest tube-wall penetration on any physics step
    walls: Walls = field(default_factory=lambda: Walls())
    # the plant's flexures' factor of safety on their stops (Eq. 4): below 1 they yield there
    stop_safety: float = math.inf

    def problems(self) -> list[str]:
        """Why the run is not to be trusted, one phrase each; empty when it is healthy."""
        found = [self.stopped] if self.stopped else []
        if self.non_finite and not self.stopped:
            found.append("the plant's state became non-finite")
        if not self.ticks:
            found.append("no samples were recorded: the run is shorter than a control period")
        found += [f"MuJoCo warned {n}× '{name}'" for name, n in self.mujoco_warnings.items()]
        if self.saturated_ticks:
            found.append(
                f"saturated on {self.saturated_ticks} of {self.ticks} ticks: the field the "
                "controller wanted was cut to what the coils (or its max_field_mT) allow, or "
                "its currents to the amplifiers' limits"
            )
        if self.past_stop_ticks:
            found.append(f"flexures past their stops on {self.past_stop_ticks} ticks")
        if self.on_stop_ticks and self.stop_safety < 1:
            found.append(
                f"flexures on their stops on {self.on_stop_ticks} of {self.ticks} ticks, where "
                f"they yield: the design's factor of safety there is {self.stop_safety:.2f} "
                "(Eq. 4)"
            )
        if self.worst_wall_depth > self.walls.depth_limit:
            found.append(
                f"the tube went {1e3 * self.worst_wall_depth:.2f} mm into a wall (limit "
                f"{1e3 * self.walls.depth_limit:g} mm): the colliders leak at this speed"
            )
        return found

    def as_dict(self) -> dict[str, object]:
        ticks = max(self.ticks, 1)
        problems = self.problems()
        return {
            "ok": not problems,
            "problems": problems,
            "samples": self.ticks,
            "non_finite": self.non_finite,
            "stopped_early": self.stopped,
            "diverged_fraction": self.diverged_ticks / ticks,
            "dropout_fraction": {k: v / ticks for k, v in self.dropped_ticks.items()},
            "mujoco_warnings": dict(self.mujoco_warnings),
            "saturated_fraction": self.saturated_ticks / ticks,
            "unconverged_fraction": self.unconverged_ticks / ticks,
            "on_stop_fraction": self.on_stop_ticks / ticks,
            "past_stop_fraction": self.past_stop_ticks / ticks,
            "stop_arrival_fraction": self.stop_arrival_ticks / ticks,
            "worst_stop_ratio": self.worst_stop_ratio,
            "real_time_factor": self.sim_seconds / self.wall_seconds if self.wall_seconds else 0.0,
            "rates_hz": dict(self.rates),
            "max_penetration_mm": 1e3 * self.worst_wall_depth,
        }


class SimLoop:
    """Steps the plant every physics step, each sensor every `period_steps` of its rate, and
    the estimator, controller and recorder every control period.

    `keep_samples` bounds the recorded samples to the latest N (None keeps them all): a run
    that goes on until it is stopped, such as the viewer's free steering, sets it."""

    def __init__(
        self,
        plant: Plant,
        estimator: Estimator,
        controller: Controller,
        control_hz: float,
        sensors: tuple[Sensor[Any], ...] = (),
        stop_on_divergence: bool = True,
        keep_samples: int | None = None,
        walls: Walls | None = None,
        stop_safety: float = math.inf,
    ) -> None:
        self.plant = plant
        self.estimator = estimator
        self.controller = controller
        self.sensors = sensors
        self.stop_on_divergence = stop_on_divergence
        self.keep_samples = keep_samples
        self.walls = walls or Walls()
        self.stop_safety = stop_safety  # see `Health.stop_safety`
        self._control_steps = period_steps(control_hz, plant.timestep, "the control rate")
        self._periods = [
            (s, period_steps(s.rate_hz, plant.timestep, f"the {s.channel.name} rate"))
            for s in sensors
        ]
        for sensor in sensors:
            if not callable(getattr(sensor, "skip", None)):  # a sensor written before `skip`
                raise TwinError(
                    f"sensor {sensor.channel.name!r} has no skip(time): give it one that draws "
                    "the noise one measure() draws (or does nothing, if measure() draws none)"
                )
            sensor.initialize(plant.model, plant.data)
        self._unrecorded = frozenset(s.channel.name for s in sensors if not s.channel.recorded)
        self._watchers: dict[str, list[Callable[[Any], None]]] = {}
        self.reset()

    @property
    def rates(self) -> dict[str, float]:
        """The effective rate of each stage, Hz: what the loop really runs."""
        dt = self.plant.timestep
        return {
            "physics": 1.0 / dt,
            "control": 1.0 / (self._control_steps * dt),
            **{s.channel.name: 1.0 / (steps * dt) for s, steps in self._periods},
        }

    def watch(self, channel: Channel[R], callback: Callable[[R], None]) -> None:
        """Call `callback` with every new reading of `channel` (e.g. each camera frame, to
        stream it to a video), at the sensor's own rate."""
        self._watchers.setdefault(channel.name, []).append(callback)

    @property
    def control_period(self) -> float:
        return self._control_steps * self.plant.timestep

    @property
    def time(self) -> float:
        return self._step * self.plant.timestep

    def reset(self) -> None:
        self.plant.reset()
        self.estimator.reset()
        self.controller.reset()
        for sensor in self.sensors:
            sensor.reset()
        self._step = 0
        self._paused: Decision | None = None
        self._readings: dict[str, object] = {}
        self.samples: MutableSequence[Sample] = (
            [] if self.keep_samples is None else deque(maxlen=self.keep_samples)
        )
        self.health = Health(rates=self.rates, walls=self.walls, stop_safety=self.stop_safety)

    def run(self, duration: float, on_sample: Callable[[Sample], None] | None = None) -> bool:
        """Advance by `duration` seconds of simulated time; False if the plant blew up."""
        end = self._step + math.ceil(duration / self.plant.timestep - 1e-9)
        start = time.perf_counter()
        try:
            while self._step < end:
                sample = self._tick()
                if sample is not None and on_sample is not None:
                    on_sample(sample)
                if self.health.non_finite or self.health.stopped:
                    return False
            return True
        finally:
            self._account(start)

    def run_to_decision(self) -> Decision | None:
        """Advance to the next control tick and stop inside it: its sensors have measured and
        its estimate is made, its controller not yet asked. An agent outside the loop (the
        dm_env task, `twin.envs`) decides there, on the same estimate a controller would see,
        and sets the controller's answer; the next `run` or `run_to_decision` asks it and
        goes on. None when the run stopped (the plant blew up, the estimator diverged)."""
        start = time.perf_counter()
        try:
            while True:
                self._tick(pause=True)
                if self._paused is not None:
                    return self._paused
                if self.health.non_finite or self.health.stopped:
                    return None
        finally:
            self._account(start)

    def _account(self, start: float) -> None:
        self.health.wall_seconds += time.perf_counter() - start
        self.health.sim_seconds = self.time
        self.health.mujoco_warnings = self.plant.warnings()
        self.health.worst_wall_depth = self.plant.worst_wall_depth

    def _tick(self, pause: bool = False) -> Sample | None:
        sample = None
        if self._paused is not None:
            # the control tick `run_to_decision` stopped in: its controller now, then its step
            paused, self._paused = self._paused, None
            sample = self._act(paused)
        else:
            due = self._due()
            control = self._step % self._control_steps == 0
            # One read of the plant per tick, shared by the sensors due and the control tick.
            truth = self.plant.state() if due or control else None
            if truth is not None:
                for sensor in due:
                    reading = sensor.measure(truth)
                    self._readings[sensor.channel.name] = reading
                    if reading is not None:
                        for watcher in self._watchers.get(sensor.channel.name, ()):
                            watcher(reading)
                decision = self._estimate(truth) if control else None
                if decision is not None and pause:
                    self._paused = decision
                    return None
                if decision is not None:
                    sample = self._act(decision)
        self.plant.step()
        self._step += 1
        if sample is not None and sample.truth.stop_ratio > PAST_STOP:
            self._count_past_stop(sample.truth)
        return sample

    def _due(self) -> list[Sensor[Any]]:
        """The sensors to measure on this step; those due whose sample nothing will see
        (see the module's docstring) skip it here."""
        step, control = self._step, self._control_steps
        next_control = -(-step // control) * control
        due = []
        for sensor, steps in self._periods:
            if step % steps:
                continue
            if step + steps > next_control or sensor.channel.name in self._watchers:
                due.append(sensor)
            else:
                sensor.skip(self.plant.time)
        return due

    def _estimate(self, truth: PlantState) -> Decision | None:
        if not self.plant.is_finite():
            self.health.non_finite = True
            self.health.stopped = "the plant's state became non-finite"
            return None
        if (check := self.plant.reset_by()) is not None:
            self.health.stopped = f"MuJoCo reset the state ('{check}') before t = {self.time:.3f} s"
            return None
        readings = Readings(self._readings)
        estimate = self.estimator.update(truth.time, readings, truth.currents)
        if not estimate.finite:
            self._diverged(truth)
            return None
        # The controller sees this tick's readings beside the estimate; the record keeps the
        # estimate alone (the readings are in the sample, less its unrecorded channels).
        seen = replace(estimate, readings=readings) if readings else estimate
        return Decision(truth, estimate, seen)

    def _act(self, decision: Decision) -> Sample:
        truth, estimate, readings = decision.truth, decision.estimate, decision.seen.readings
        command = self.controller.update(truth.time, decision.seen)
        if self.plant.set_currents(command.currents):  # the amplifiers gave their limits
            command = replace(command, currents=self.plant.currents.copy(), saturated=True)
        if command.stage_target is not None:
            self.plant.set_stage_target(command.stage_target)
        sample = Sample(truth, readings, estimate, command)
        if self._unrecorded:
            self.samples.append(replace(sample, readings=readings.without(self._unrecorded)))
        else:
            self.samples.append(sample)
        self._count(sample)
        return sample

    def _diverged(self, truth: PlantState) -> None:
        """A non-finite estimate: stop, or restart the estimator and hold the currents."""
        self.health.diverged_ticks += 1
        if self.stop_on_divergence:
            self.health.stopped = f"the estimator diverged at t = {truth.time:.3f} s"
        else:
            self.estimator.reset()

    def _count(self, sample: Sample) -> None:
        h = self.health
        h.ticks += 1
        h.saturated_ticks += sample.command.saturated
        h.unconverged_ticks += not sample.estimate.converged
        for name in sample.estimate.dropped:
            h.dropped_ticks[name] = h.dropped_ticks.get(name, 0) + 1
        h.on_stop_ticks += sample.truth.stop_ratio >= ON_STOP
        h.worst_stop_ratio = max(h.worst_stop_ratio, sample.truth.stop_ratio)

    def _count_past_stop(self, truth: PlantState) -> None:
        """A tick past PAST_STOP, told after the step that followed it: an arrival on a stop
        (`plant.PAST_STOP`) when the flexures were within it before the tick's step (the
        qpos its kinematics describe) and are again after the next; trouble otherwise."""
        before, after = self.plant.stop_ratio(truth.qpos), self.plant.stop_ratio()
        if before <= PAST_STOP and after <= PAST_STOP:
            self.health.stop_arrival_ticks += 1
        else:
            self.health.past_stop_ticks += 1
