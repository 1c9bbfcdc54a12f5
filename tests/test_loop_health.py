"""The loop's health never hides trouble, and every stage runs at the rate it reports."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from twin.loop import period_steps
from twin.paths import SCENARIOS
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


def test_a_mujoco_reset_stops_the_run_with_its_reason() -> None:
    """MuJoCo resets the state on a bad acceleration and carries on from qpos0 at t = 0;
    a run that went on from there would record a tube that time-travelled."""
    loop = build_loop(hanging_tube())

    def kick(sample: object) -> None:
        if loop.time >= 0.5:
            loop.plant.data.qfrc_applied[:] = 1e30  # an acceleration MuJoCo gives up on

    finished = loop.run(2.0, on_sample=kick)
    health = loop.health.as_dict()
    assert not finished and not health["ok"]
    assert "MuJoCo reset the state" in health["stopped_early"]
    assert loop.samples[-1].truth.time == pytest.approx(0.5)  # nothing after the reset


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
