"""The loop's health never hides trouble, and every stage runs at the rate it reports."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from twin.errors import TwinError
from twin.loop import Channel, Command, SimLoop, period_steps
from twin.paths import SCENARIOS
from twin.plant.plant import PAST_STOP
from twin.scenario.build import build_loop
from twin.scenario.schema import Scenario, Schedule, load_scenario


def hanging_tube(**fields: object) -> Scenario:
    return Scenario(
        name="hanging",
        configuration="vertical",
        magnets=2,
        duration_s=2.0,
        control=Schedule(kind="field", points=[[0.0, 5.0, 0.0, -10.0]]),
        **fields,  # type: ignore[arg-type]
    )


@pytest.mark.parametrize(
    ("check", "corrupt"),
    [
        ("badqacc", lambda data: data.qfrc_applied.__setitem__(slice(None), 1e30)),
        ("badqvel", lambda data: data.qvel.__setitem__(slice(None), np.nan)),
        ("badqpos", lambda data: data.qpos.__setitem__(slice(None), np.inf)),
    ],
)
def test_a_mujoco_reset_stops_the_run_with_its_reason(check: str, corrupt) -> None:
    """MuJoCo resets the state on a bad acceleration, velocity or position and carries on from
    qpos0 at t = 0; a run that went on from there would record a tube that time-travelled
    (on a bad velocity it did: only the acceleration's reset stopped the run)."""
    loop = build_loop(hanging_tube())

    def kick(sample: object) -> None:
        if loop.time >= 0.5:
            corrupt(loop.plant.data)  # a state MuJoCo gives up on

    finished = loop.run(2.0, on_sample=kick)
    health = loop.health.as_dict()
    assert not finished and not health["ok"]
    assert f"MuJoCo reset the state ('{check}')" in health["stopped_early"]
    assert loop.samples[-1].truth.time == pytest.approx(0.5)  # nothing after the reset


class _HoldCurrents:  # README's plug-in controller
    def __init__(self, currents: list[float]) -> None:
        self.currents = np.asarray(currents, float)

    def reset(self) -> None:
        pass

    def update(self, time: float, estimate: object) -> Command:
        return Command(self.currents, field=np.zeros(3), saturated=False)


def test_currents_past_the_amplifiers_limits_are_clipped_and_reported() -> None:
    # A controller of the user's own asked 50 A of a 20 A amplifier: the plant drove 50 A
    # and the run's health said nothing.
    loop = build_loop(hanging_tube())
    loop.controller = _HoldCurrents([50.0, -30.0, 5.0])
    loop.reset()
    loop.run(0.5)
    limits = loop.plant.current_limits
    np.testing.assert_array_equal(loop.plant.currents, [limits[0], -limits[1], 5.0])
    assert all(s.command.saturated for s in loop.samples)
    np.testing.assert_array_equal(loop.samples[-1].command.currents, loop.plant.currents)
    health = loop.health.as_dict()
    assert health["saturated_fraction"] == 1.0 and not health["ok"]
    assert any("saturated" in problem for problem in health["problems"])


@pytest.mark.parametrize("currents", [[np.nan, 0.0, 0.0], [1.0, 2.0]])
def test_currents_that_are_not_three_finite_numbers_are_refused_in_one_line(currents) -> None:
    # NaN passed as "saturated"; two currents failed on a bare zip() ValueError
    loop = build_loop(hanging_tube())
    loop.controller = _HoldCurrents(currents)
    loop.reset()
    with pytest.raises(TwinError, match="coil currents must be 3 finite numbers") as error:
        loop.run(0.5)
    assert "\n" not in str(error.value)


def test_a_run_without_samples_is_not_ok() -> None:
    loop = build_loop(hanging_tube())
    health = loop.health.as_dict()  # reset, nothing run
    assert not health["ok"] and "no samples" in health["problems"][0]
    loop.run(0.1)
    assert loop.health.as_dict()["ok"]


def test_the_effective_rates_are_used_everywhere_and_reported(tmp_path: Path) -> None:
    """6.5 Hz control is 30.77 physics steps: it runs every 31 (6.452 Hz), and the PI and the
    filters integrate over that period, not over 1/6.5 s."""
    text = (SCENARIOS / "closed_line_rig_6Hz.toml").read_text()
    path = tmp_path / "six.toml"
    path.write_text(text.replace("[sensors]", "[sensors]\ncalibrate_fbg = false"))
    loop = build_loop(load_scenario(path))
    period = 31 * loop.plant.timestep
    assert loop.control_period == pytest.approx(period)
    assert loop.controller.dt == pytest.approx(period)  # type: ignore[attr-defined]
    observer = loop.estimator.position  # type: ignore[attr-defined]
    increment = observer.noise.model_increment  # its process noise is per √s: Q = σ²·dt
    assert observer.filter.Q[0, 0] == pytest.approx(increment**2 * period)
    rates = loop.health.as_dict()["rates_hz"]
    assert rates["control"] == pytest.approx(200 / 31)
    assert rates["vision"] == pytest.approx(200 / 7)  # 30 Hz asked
    loop.run(2.0)
    times = [s.truth.time for s in loop.samples]
    assert all(b - a == pytest.approx(period) for a, b in itertools.pairwise(times))


def counted_rig(tmp_path: Path) -> tuple[SimLoop, dict[str, int]]:
    """The 6.5 Hz rig (rendered, noisy stereo; a 100 Hz fibre that drops out for 0.3 s) with
    each sensor's measurements counted."""
    text = (SCENARIOS / "closed_line_rig_6Hz.toml").read_text()
    sensors = "[sensors]\ncalibrate_fbg = false\nfbg_dropouts_s = [[0.42, 0.72]]"
    path = tmp_path / "rig.toml"
    path.write_text(text.replace("[sensors]", sensors))
    loop = build_loop(load_scenario(path))
    counts = dict.fromkeys((s.channel.name for s in loop.sensors), 0)
    for sensor in loop.sensors:

        def counted(truth: object, measure=sensor.measure, name=sensor.channel.name) -> object:
            counts[name] += 1
            return measure(truth)

        sensor.measure = counted  # type: ignore[method-assign]
    return loop, counts


def test_a_sample_nothing_sees_is_skipped_and_the_run_is_the_same(tmp_path: Path) -> None:
    """At 6.5 Hz the fibre samples 15 times a control tick and the cameras 4-5 times; the
    estimator reads the last of each. Unwatched, the loop measures only those; watched, it
    measures all of them. The sensors' noise streams advance alike either way (a skip that
    drew nothing would shift every later reading), and so does a dropout's silence."""
    seconds = 1.5
    unwatched, seen_once = counted_rig(tmp_path)
    unwatched.run(seconds)
    watched, seen_all = counted_rig(tmp_path)
    for sensor in watched.sensors:
        watched.watch(sensor.channel, lambda reading: None)
    watched.run(seconds)
    ticks = unwatched.health.ticks
    assert seen_once == dict.fromkeys(seen_once, ticks)  # one sample a tick, per sensor
    assert seen_all == {"fbg": 150, "vision": 43}  # 300 steps: every 2nd, every 7th
    assert len(watched.samples) == ticks
    for a, b in zip(unwatched.samples, watched.samples, strict=True):
        np.testing.assert_array_equal(a.estimate.tip_position, b.estimate.tip_position)
        np.testing.assert_array_equal(a.command.currents, b.command.currents)
        for name in seen_once:
            x, y = a.readings[name], b.readings[name]
            assert (x is None) == (y is None)
            if x is not None:
                data = "wavelengths" if name == "fbg" else "points"
                np.testing.assert_array_equal(getattr(x, data), getattr(y, data))
    assert any(s.readings["fbg"] is None for s in watched.samples)  # the dropout was seen


def test_a_sensor_without_skip_is_refused_when_the_loop_is_built() -> None:
    """A user's sensor from before `Sensor.skip` would fail at its first skipped sample, in
    the middle of a run; it is refused up front, with what to add."""
    built = build_loop(hanging_tube())

    class Old:
        channel, rate_hz = Channel("old"), 10.0

        def measure(self, truth: object) -> None:
            return None

    with pytest.raises(TwinError, match=r"sensor 'old' has no skip\(time\)"):
        SimLoop(built.plant, built.estimator, built.controller, 20.0, sensors=(Old(),))  # type: ignore[arg-type]


@pytest.mark.parametrize("rate", [0.0, -1.0, 201.0, 1e9])
def test_a_rate_the_physics_cannot_run_is_refused(rate: float) -> None:
    with pytest.raises(Exception, match=r"rates\.control_hz"):
        period_steps(rate, 5e-3, "rates.control_hz")


def test_a_bounded_loop_keeps_only_its_latest_samples() -> None:
    loop = build_loop(hanging_tube())
    loop.keep_samples = 5
    loop.reset()
    loop.run(2.0)
    assert len(loop.samples) == 5
    assert loop.samples[-1].truth.time == pytest.approx(1.95)
    assert loop.health.ticks == 40  # the health still counts every tick


def ramped(configuration: str, seconds: float, field_mT: tuple[float, float, float]) -> Scenario:
    """The tube's field ramped from 0 to `field_mT` (world x, y, z) in `seconds`, every
    physics step a control tick (so every step the stops see is recorded)."""
    return Scenario(
        name="ramped",
        configuration=configuration,  # type: ignore[arg-type]
        magnets=2,
        duration_s=2.0,
        control=Schedule(kind="field", points=[[0.0, 0.0, 0.0, 0.0], [seconds, *field_mT]]),
        rates={"control_hz": 200},  # type: ignore[arg-type]
    )


def excursions_past_the_stops(loop: SimLoop) -> list[np.ndarray]:
    """Run `loop`; the physics steps (indices) beyond PAST_STOP, in runs of consecutive ones."""
    plant, ratios = loop.plant, []
    step = plant.step

    def recorded() -> None:
        step()
        ratios.append(plant.stop_ratio())

    plant.step = recorded  # type: ignore[method-assign]
    loop.run(2.0)
    past = np.flatnonzero(np.array(ratios) > PAST_STOP)
    return np.split(past, np.flatnonzero(np.diff(past) > 1) + 1) if len(past) else []


def test_a_flexure_arriving_on_its_stop_overshoots_for_one_step_and_that_is_no_trouble() -> None:
    """MuJoCo adds a joint's limit row only once it is past its range: a flexure arriving at
    ω is ω·dt past its stop on that step and back on it the next. The lift swings the
    horizontal tube's flexures onto their stops one after another."""
    loop = build_loop(ramped("horizontal", 0.5, (0.0, 0.0, 40.0)))
    plant = loop.plant
    runs = excursions_past_the_stops(loop)
    assert len(runs) >= 10 and all(len(r) == 1 for r in runs)
    worst = max(s.truth.stop_ratio for s in loop.samples)
    assert 1.05 < worst < 1.15  # 2.3 mrad on a 23.7 mrad stop: one 5 ms step at ~0.5 rad/s
    # within its stop a step before: it arrived on the tick's step
    past = [s for s in loop.samples if s.truth.stop_ratio > PAST_STOP]
    assert all(plant.stop_ratio(s.truth.qpos) <= PAST_STOP for s in past)
    health = loop.health
    assert health.stop_arrival_ticks == len(runs) and health.past_stop_ticks == 0
    assert loop.health.as_dict()["ok"]


def test_a_flexure_that_stays_past_its_stop_is_trouble() -> None:
    """Hanging, a 20 mT field swung in over 0.5 s slams flexures 11 % past their stops for
    several steps running: no arrival, and the health says so."""
    loop = build_loop(ramped("vertical", 0.5, (0.0, 20.0, 0.0)))
    runs = excursions_past_the_stops(loop)
    assert max(len(r) for r in runs) > 3
    health = loop.health.as_dict()
    assert not health["ok"] and any("past their stops" in p for p in health["problems"])
    # every step of a run of several is a tick past its stop; a run of one is an arrival
    assert loop.health.past_stop_ticks == sum(len(r) for r in runs if len(r) > 1)
    assert loop.health.stop_arrival_ticks == sum(len(r) == 1 for r in runs)
