"""The dm_env task (`twin.envs`): the dm_env contract, a random policy's long run, the
autopilot reaching its target through the env on the headless run's own trajectory, and
what the action, observations, reward and episode ends promise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import StepType, test_utils

from twin.envs import AutopilotPolicy, NavigationEnv, load
from twin.errors import TwinError
from twin.scenario.navigation import build_navigation
from twin.sensors.camera import TIP_CAMERA

SHORT = {"time_limit_s": 1.0}  # 20 steps at 20 Hz: episodes end within the mixin's sequences


class NavigationEnvContract(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """dm_env's own interface checks, with action sequences long enough to end episodes."""

    def make_object_under_test(self) -> NavigationEnv:
        return load("heart", "A", **SHORT)

    def make_action_sequence(self):  # type: ignore[no-untyped-def]
        spec = self.environment.action_spec()
        rng = np.random.default_rng(0)
        for _ in range(45):  # two time limits and a bit: LAST, then FIRST, twice
            yield rng.uniform(spec.minimum, spec.maximum)


@pytest.fixture(scope="module")
def heart_a() -> NavigationEnv:
    return load("heart", "A")


def test_a_random_policy_runs_1000_steps_over_several_episodes() -> None:
    env = load("heart", "A", time_limit_s=5.0, seed=3)
    spec, observation_spec = env.action_spec(), env.observation_spec()
    rng = np.random.default_rng(1)
    timestep = env.reset()
    ends = []
    for _ in range(1000):
        timestep = env.step(rng.uniform(spec.minimum, spec.maximum))
        for name, value in timestep.observation.items():
            observation_spec[name].validate(value)
            assert np.isfinite(value).all(), name
        if timestep.step_type is not StepType.FIRST:
            assert np.isfinite(timestep.reward)
        if timestep.last():
            failure = env.physics.failure
            ends.append((env.physics.time(), timestep.discount, timestep.reward, failure))
    # 5 s episodes of 100 steps, each LAST followed by a FIRST (the reset) step; random
    # fields swung at full rate throw flexures past their stops now and then, which ends an
    # episode as unhealthy (discount 0, its step paid nothing), as Gym's Hopper ends
    assert len(ends) >= 9
    for t, discount, reward, failure in ends:
        if failure:
            assert "flexures went past their stops" in failure
            assert (discount, reward) == (0.0, 0.0)
        else:
            assert discount == 1.0 and t == pytest.approx(5.0)
    assert sum(not failure for *_, failure in ends) >= len(ends) / 2


def test_the_autopilot_reaches_its_target_through_the_env_as_it_does_headless(
    heart_a: NavigationEnv,
) -> None:
    env = heart_a
    policy = AutopilotPolicy(env.physics)
    timestep = env.reset()
    tips = [env.physics.decision.truth.tip_position]
    total = 0.0
    while not timestep.last():
        timestep = env.step(policy(timestep))
        tips.append(env.physics.decision.truth.tip_position)
        total += timestep.reward
    # success, not the time limit: discount 0, the bonus paid, the true tip at the target
    assert timestep.discount == 0.0 and not env.physics.failure
    assert env.physics.time() < 17.0
    route = env.task.route
    assert np.linalg.norm(tips[-1] - route.end) < 2e-3
    assert total == pytest.approx(
        route.progress(tips[-1]) - route.progress(tips[0]) + env.options.success_bonus, abs=0.05
    )
    # the headless run of the same scenario, its autopilot inside the loop: the same path
    physics = env.physics
    headless = build_navigation(physics.parts, physics.scenario)
    headless.run(len(tips) * headless.control_period)
    path = np.array([s.truth.tip_position for s in headless.samples])
    np.testing.assert_allclose(np.array(tips), path, rtol=0, atol=1e-9)


def test_the_action_acts_at_the_tick_the_observation_came_from(heart_a: NavigationEnv) -> None:
    env = heart_a
    env.reset()
    dt = env.control_timestep()
    rate, field, speed = np.radians(20.0), 40e-3, 4e-3
    timestep = None
    for _ in range(round(1.5 / dt)):  # past the field's 1 s ramp
        timestep = env.step(np.array([rate, 0.0, field, speed]))
    assert timestep is not None
    steps = round(1.5 / dt)
    obs = timestep.observation
    # the rates integrated once per step, the field at its magnitude after the ramp
    np.testing.assert_allclose(obs["field_angles"], [rate * dt * steps, 0.0], atol=1e-12)
    # the field the last command's currents make at the estimated magnet: the one asked for,
    # but for how far the magnet moved over the period (the currents were solved where it was)
    actuation, seen = env.physics.driver.actuation, env.physics.decision.seen
    beta = actuation.field_model.unit_field(seen.magnet_positions[:1])[0]
    np.testing.assert_allclose(obs["field"], beta @ env.physics.loop.samples[-1].command.currents)
    assert np.linalg.norm(obs["field"]) == pytest.approx(field, rel=1e-3)
    assert obs["saturated"][0] == 0.0
    # the stage moves at the commanded speed; the encoder trails the set point by < 1 period
    set_point = env.physics.driver.actuation.stage_set
    assert set_point == pytest.approx(-45e-3 + speed * dt * steps, abs=1e-9)
    assert 0 <= set_point - obs["stage_position"][0] < speed * dt * 2
    # the observation is the estimate the loop's controller is handed at this tick
    seen = env.physics.decision.seen
    np.testing.assert_array_equal(obs["tip_position"], seen.tip_position)
    assert seen.time == pytest.approx(env.physics.time())


def test_out_of_bounds_actions_saturate_and_malformed_ones_are_refused(
    heart_a: NavigationEnv,
) -> None:
    env = heart_a
    env.reset()
    env.step(np.array([10.0, -10.0, 1.0, 1.0]))  # far past every bound
    steering = env.physics.driver.steering
    spec = env.action_spec()
    np.testing.assert_allclose(steering.field_rate, [spec.maximum[0], spec.minimum[1]])
    assert (steering.field, steering.stage_velocity) == (spec.maximum[2], spec.maximum[3])
    with pytest.raises(ValueError, match="4 finite numbers"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="4 finite numbers"):
        env.step(np.zeros(3))


def test_the_wall_force_above_its_limit_costs_reward() -> None:
    # no field to lift the sagging tube into the entry: the stage drives its tip into the
    # phantom's face, past the 0.5 N limit, until the tube buckles past its flexures' stops
    env = load("heart", "A", force_penalty_per_N_s=10.0, time_limit_s=8.0)
    route = env.task.route
    timestep = env.reset()
    progress = route.progress(env.physics.decision.truth.tip_position)
    penalised = 0
    while not timestep.last():
        timestep = env.step(np.array([0.0, 0.0, 0.0, 10e-3]))
        truth = env.physics.decision.truth
        now = route.progress(truth.tip_position)
        cost = 10.0 * max(0.0, truth.wall_force - 0.5) * env.control_timestep()
        if env.physics.failure:
            assert timestep.reward == 0.0  # the step it failed in is paid nothing
        else:
            assert timestep.reward == pytest.approx(now - progress - cost, abs=1e-12)
        penalised += cost > 0
        progress = now
    assert penalised >= 2  # the force grows over the limit for a few ticks before it buckles
    assert "flexures went past their stops" in env.physics.failure and timestep.discount == 0


def test_a_health_failure_ends_the_episode_and_the_next_one_starts_clean(
    heart_a: NavigationEnv,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capfd: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    env = heart_a
    env.reset()
    for _ in range(5):
        before = env.step(np.array([0.0, 0.0, 30e-3, 0.0]))
    time = env.physics.time()
    env.physics.loop.plant.data.qvel[:] = np.nan  # the plant blows up
    timestep = env.step(np.zeros(4))
    assert timestep.last() and timestep.discount == 0.0
    assert "reset the state ('badqvel')" in env.physics.failure  # MuJoCo caught it
    # ... and said so in the failure, not on the terminal nor in the caller's folder
    assert "WARNING" not in capfd.readouterr().out and not list(tmp_path.iterdir())
    # Its reset state is no tick of this episode: no pay for the jump back to the straight
    # tube (it paid +0.75 once), no time running back, the last tick's estimate observed.
    assert timestep.reward == 0.0 and env.physics.time() >= time
    for name in ("tip_position", "tip_direction", "stage_position", "progress", "to_target"):
        np.testing.assert_array_equal(timestep.observation[name], before.observation[name])
    timestep = env.step(np.zeros(4))  # the env resets
    assert timestep.first() and not env.physics.failure
    assert all(np.isfinite(v).all() for v in timestep.observation.values())
    assert env.physics.time() == 0.0


def test_a_failure_on_the_last_step_still_ends_with_discount_0() -> None:
    # dm_control's time limit gave discount 1 on that step, as if the episode had not failed
    env = load("heart", "A", **SHORT)
    timestep, steps = env.reset(), 0
    while steps < 19:  # of SHORT's 20
        timestep, steps = env.step(np.zeros(4)), steps + 1
    assert not timestep.last()
    env.physics.loop.plant.data.qvel[:] = np.nan
    timestep = env.step(np.zeros(4))
    assert timestep.last() and env.physics.failure and timestep.discount == 0.0


def test_a_field_the_coils_cannot_make_is_observed_as_made_and_saturated() -> None:
    # 100 mT along the tube: one pair's 20 A make ~55 mT there
    env = load("heart", "A", max_field_mT=100.0, time_limit_s=2.0)
    timestep = env.reset()
    while not timestep.last():
        timestep = env.step(np.array([0.0, 0.0, 0.1, 0.0]))
    obs, command = timestep.observation, env.physics.loop.samples[-1].command
    assert obs["saturated"][0] == 1.0 and command.saturated
    assert np.abs(command.currents).max() == pytest.approx(20.0)
    assert 50e-3 < np.linalg.norm(obs["field"]) < 60e-3 < np.linalg.norm(command.field)
    assert env.physics.loop.health.as_dict()["saturated_fraction"] > 0.4  # the run's record


@pytest.mark.parametrize(("control_hz", "time_limit_s"), [(50.0, 0.14), (20.0, 1.0)])
def test_an_episode_lasts_its_time_limit_in_whole_periods(
    control_hz: float, time_limit_s: float
) -> None:
    # 0.14 s / 0.02 s is 7.000000000000001 in floats: dm_control ran an 8th step
    env = load("heart", "A", control_hz=control_hz, time_limit_s=time_limit_s)
    timestep, steps = env.reset(), 0
    while not timestep.last():
        timestep, steps = env.step(np.zeros(4)), steps + 1
    assert steps == round(control_hz * time_limit_s) and timestep.discount == 1.0
    assert env.physics.time() == pytest.approx(time_limit_s)


def test_image_observations_are_the_tip_cameras_frames() -> None:
    env = load("heart", "A", images=True, image_px=32, time_limit_s=3.0)
    try:
        spec = env.observation_spec()["image"]
        assert (spec.shape, spec.dtype) == ((32, 32, 3), np.uint8)
        policy = AutopilotPolicy(env.physics)
        timestep = env.reset()
        first = timestep.observation["image"]
        for _ in range(30):  # the field lifts the tip to face the phantom's entry
            timestep = env.step(policy(timestep))
        image = timestep.observation["image"]
        spec.validate(image)
        # this tick's frame (the camera runs at the control rate), of a lit scene
        frame = env.physics.decision.seen.readings.latest(TIP_CAMERA)
        assert frame is not None and frame.time == pytest.approx(env.physics.time())
        np.testing.assert_array_equal(image, frame.image)
        assert image.std() > 10
        assert np.abs(image.astype(int) - first).mean() > 10
    finally:
        env.close()
    # closed, its camera's GL context is gone: stepping it failed on an AssertionError deep
    # in the renderer ("initialize() first")
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(4))


def test_the_vertical_placement_hangs_the_tube_into_the_phantom() -> None:
    env = load("artery", "internal_end", placement="vertical")
    obs = env.reset().observation
    assert obs["tip_direction"][2] < -0.9  # the tube hangs down, along -z
    assert 0.0 <= obs["progress"][0] < 0.3 and obs["distance"][0] > 0.03


@pytest.mark.parametrize(
    ("phantom", "target", "options", "names"),
    [
        ("liver", "A", {}, "liver"),
        ("heart", "Z", {}, "'Z'"),
        ("heart", "A", {"control_hz": 0.0}, "control_hz"),
        ("heart", "A", {"images": "yes"}, "images"),
        ("heart", "A", {"speed": 3.0}, "speed"),
        ("heart", "A", {"control_hz": 500.0}, "control_hz"),  # above the physics rate
        # the actions cut it to 50 mT, and the autopilot steered with that unsaid
        ("heart", "A", {"autopilot_field_mT": 150.0}, "above max_field_mT = 50"),
        ("heart", "A", {"control_hz": 30.0}, "33.3333 Hz (6 steps)"),  # 6.67 steps of 5 ms
        ("heart", "A", {"placement": "sideways"}, "placement"),
        ("heart", "A", {"time_limit_s": 0.01}, "time_limit_s"),
        # dm_control would have run 7 steps (0.35 s) of a 0.33 s limit
        ("heart", "A", {"time_limit_s": 0.33}, "use 0.3 or 0.35"),
        ("heart", "", {}, "target must be one of the phantom's target names"),
        (1, "A", {}, "phantom must be"),  # a TypeError from deep inside, once
        # the option's name, not the scenario key it sets (stage.start_mm)
        ("heart", "A", {"stage_start_mm": 40.0}, "retract the stage (stage_start_mm)"),
    ],
)
def test_bad_input_is_refused_in_one_line(
    phantom: str, target: str, options: dict[str, object], names: str
) -> None:  # phantom: a str, or a wrong type on purpose
    with pytest.raises(TwinError) as error:
        load(phantom, target, **options)
    message = str(error.value)
    assert names in message and "\n" not in message
