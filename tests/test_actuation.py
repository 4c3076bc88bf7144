"""Actuator and sensor models against their analytic responses and statistics."""

import math

import gymnasium as gym
import numpy as np
import pytest

from flutter_env import InitialState
from flutter_env.envs import PlateFlutterGroundEnv
from flutter_env.envs.actuation import TRAINING_HARDWARE, Actuator, ActuatorState, Hardware, HardwareRange, Sensors

STEP = 0.1  # semichords per step at N_el = 20


def delivered(actuator: Actuator, command: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    state = ActuatorState(actuator, STEP)
    means, ends = [], []
    for _ in range(steps):
        means.append(state.apply(command))
        ends.append(state.moment)
    return np.array(means), np.array(ends)


def test_lag_follows_the_first_order_step_response_and_its_impulse():
    tau, command = 2.5, 0.08
    means, ends = delivered(Actuator(time_constant=tau), command, 200)
    s = STEP * np.arange(1, 201)
    np.testing.assert_allclose(ends, command * (1 - np.exp(-s / tau)), rtol=1e-12)
    impulse = command * (s - tau * (1 - np.exp(-s / tau)))  # the integral of the response
    np.testing.assert_allclose(np.cumsum(means) * STEP, impulse, rtol=1e-12)


def test_rate_limit_ramps_linearly_then_holds():
    rate, command = 0.02, 0.05  # 0.002 a step: 25 steps to the command
    means, ends = delivered(Actuator(rate_limit=rate), command, 40)
    np.testing.assert_allclose(ends[:25], rate * STEP * np.arange(1, 26), rtol=1e-12)
    np.testing.assert_allclose(means[:25], rate * STEP * (np.arange(25) + 0.5), rtol=1e-12)
    assert np.all(ends[25:] == command) and np.all(means[25:] == command)


@pytest.mark.parametrize("tau", [1e3, 1e9, 1e15, 1e300])
def test_a_slow_lag_keeps_its_precision(tau):
    """From rest towards ``command``, the first step delivers ``command * (x/2 - x^2/6 + ...)`` with
    ``x = step / tau``: tiny and positive however slow the lag (1 - exp(-x) would cancel to nothing
    or to a wrong sign)."""
    command = 0.1
    means, ends = delivered(Actuator(time_constant=tau), command, 1)
    x = STEP / tau
    assert means[0] == pytest.approx(command * (x / 2 - x * x / 6), rel=1e-9)
    assert ends[0] == pytest.approx(command * (x - x * x / 2), rel=1e-9)


def test_the_rate_limit_reports_when_it_binds():
    state = ActuatorState(Actuator(time_constant=1.0, rate_limit=0.05), STEP)
    bound = [(state.apply(0.1), state.rate_limited)[1] for _ in range(40)]
    assert bound[0] and not bound[-1]  # binds while the lag would be faster than the limit
    ideal = ActuatorState(Actuator(), STEP)
    ideal.apply(1.0)
    assert not ideal.rate_limited


def test_transport_delay_holds_the_command_back_by_its_steps():
    means, _ = delivered(Actuator(delay=7), 0.03, 12)
    assert np.all(means[:7] == 0.0) and np.all(means[7:] == 0.03)


def test_lag_with_rate_limit_matches_a_fine_integration_of_the_clipped_lag():
    tau, rate, command, steps = 1.0, 0.05, 0.1, 30
    means, ends = delivered(Actuator(time_constant=tau, rate_limit=rate), command, steps)
    fine = 10000  # explicit Euler sub-steps per step: first-order error below 1e-6
    m, impulse, reference_ends, reference_impulse = 0.0, 0.0, [], []
    for _ in range(steps):
        for _ in range(fine):
            impulse += m * STEP / fine
            m += STEP / fine * min(rate, max(-rate, (command - m) / tau))
        reference_ends.append(m)
        reference_impulse.append(impulse)
    np.testing.assert_allclose(ends, reference_ends, atol=1e-6)
    np.testing.assert_allclose(np.cumsum(means) * STEP, reference_impulse, atol=1e-6)
    assert ends[5] < 0.5 * command  # the rate limit, not the lag, sets the start (lag alone: 0.045)


def test_the_env_applies_what_the_actuator_delivers():
    env = PlateFlutterGroundEnv(start="disturbance", actuator=Actuator(time_constant=1.0, delay=3))
    env.reset(seed=0)
    moments = []
    for _ in range(10):
        *_, info = env.step(np.ones(1, dtype=np.float32))
        assert info["commanded_moment"] == pytest.approx(0.1)
        moments.append(info["control_moment"])
    assert moments[:3] == [0.0, 0.0, 0.0] and 0 < moments[3] < moments[-1] < 0.1
    expected_end = 0.1 * (1 - math.exp(-7 * STEP / 1.0))
    assert env._actuator_state.moment == pytest.approx(expected_end)


def _rest_observations(sensors: Sensors, seed: int, steps: int) -> np.ndarray:
    env = PlateFlutterGroundEnv(start="disturbance", control=False, sensors=sensors)
    env.reset(seed=seed, options={"initial_state": InitialState(h=0.0, theta=0.0)})
    return np.array([env.step(np.zeros(1, dtype=np.float32))[0] for _ in range(steps)])


def test_sensor_noise_has_the_stated_spread_only_where_asked_and_is_seeded():
    sigma = 0.01  # rad on theta (scale 0.25): 0.04 in the observation
    obs = _rest_observations(Sensors(noise={"theta": sigma}), seed=1, steps=2000)
    theta = obs[:, 2]
    assert np.std(theta) == pytest.approx(sigma / 0.25, rel=0.05)
    assert abs(np.mean(theta)) < 4 * sigma / 0.25 / math.sqrt(theta.size)
    assert np.all(obs[:, [0, 1, 3]] == 0.0)  # the plate is at rest: exact channels read zero
    np.testing.assert_array_equal(obs, _rest_observations(Sensors(noise={"theta": sigma}), 1, 2000))
    assert not np.array_equal(obs, _rest_observations(Sensors(noise={"theta": sigma}), 2, 2000))


def test_sensor_delay_shows_the_state_of_that_many_steps_before():
    def run(sensors):
        env = PlateFlutterGroundEnv(start="disturbance", sensors=sensors)
        first, _ = env.reset(seed=4)
        return np.array([first] + [env.step(np.full(1, 0.3, dtype=np.float32))[0] for _ in range(30)])

    exact, late = run(Sensors()), run(Sensors(delay=4))
    np.testing.assert_array_equal(late[4:], exact[:-4])
    assert np.all(late[:5] == exact[0])  # the delay line starts full of the first measurement


def test_the_batched_vector_env_matches_single_envs_with_actuator_and_sensors():
    kwargs = dict(start="disturbance", actuator=Actuator(0.5, 0.05, 2), sensors=Sensors({"theta_rate": 0.01}, 1))
    envs = gym.make_vec("PlateFlutterGround-v0", num_envs=2, max_episode_steps=30, **kwargs)
    single = [PlateFlutterGroundEnv(**kwargs) for _ in range(2)]
    obs, _ = envs.reset(seed=8)
    for i, env in enumerate(single):
        np.testing.assert_array_equal(obs[i], env.reset(seed=8 + i)[0])
    actions = np.array([[0.9], [-0.4]], dtype=np.float32)
    for _ in range(29):
        obs, rewards, *_ = envs.step(actions)
        for i, env in enumerate(single):
            o, r, *_ = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == r
    envs.close()


# a lagged, rate-limited, delayed actuator and noisy sensors: every factor of a Hardware acts
_BUILT = dict(actuator=Actuator(0.5, 0.05, 1), sensors=Sensors({"theta": 0.002, "theta_rate": 0.001}))


def _moments(env: PlateFlutterGroundEnv, seed: int) -> tuple[object, list[float]]:
    """The hardware a reset draws and the moments it delivers for a fixed command sequence."""
    _, info = env.reset(seed=seed)
    commands = np.sin(0.3 * np.arange(40))
    return info.get("hardware"), [env.step(np.array([c], np.float32))[-1]["control_moment"] for c in commands]


def test_a_randomised_reset_runs_the_hardware_it_draws_and_the_seed_fixes_the_draw():
    env = PlateFlutterGroundEnv(start="disturbance", hardware_range=TRAINING_HARDWARE, **_BUILT)
    draws = [_moments(env, seed) for seed in range(6)]
    hardware = [h for h, _ in draws]
    assert len(set(hardware)) == 6 and all(isinstance(h, Hardware) for h in hardware)
    for h, moments in draws[:3]:  # the same moments as an env built with that hardware
        actuator, sensors = h.apply(_BUILT["actuator"], _BUILT["sensors"])
        assert _moments(PlateFlutterGroundEnv(start="disturbance", actuator=actuator, sensors=sensors), 0)[1] == moments
    again = PlateFlutterGroundEnv(start="disturbance", hardware_range=TRAINING_HARDWARE, **_BUILT)
    assert [_moments(again, seed) for seed in range(6)] == draws  # same seed, same hardware and moments


def test_the_training_hardware_range_spans_the_test_splits_degraded_hardware():
    from agents.splits import SPLITS

    degraded = {case.hardware for cases in SPLITS["test"].values() for case in cases if not case.hardware.nominal}
    assert degraded  # the test split degrades hardware, so the range has something to span
    for h in degraded:
        for name in ("rate_limit_factor", "time_constant_factor", "extra_delay", "noise_factor"):
            low, high = getattr(TRAINING_HARDWARE, name)
            assert low <= getattr(h, name) <= high, f"{h.describe()}: {name} outside {low, high}"


def test_the_batched_vector_env_draws_each_plates_hardware_as_a_single_env_does():
    kwargs = dict(start="disturbance", hardware_range=TRAINING_HARDWARE, **_BUILT)
    envs = gym.make_vec("PlateFlutterGround-v0", num_envs=3, max_episode_steps=30, **kwargs)
    _, infos = envs.reset(seed=3)
    single = [PlateFlutterGroundEnv(**kwargs).reset(seed=3 + i)[1]["hardware"] for i in range(3)]
    assert list(infos["hardware"]) == single
    envs.close()


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: HardwareRange(noise_factor=(3.0, 1.0)), "noise_factor must be a .low, high. pair"),
        (lambda: HardwareRange(rate_limit_factor=(0.0, 1.0)), "rate_limit_factor must be positive"),
        (lambda: HardwareRange(extra_delay=(0, 2.5)), "extra_delay must be an integer"),
        (
            lambda: PlateFlutterGroundEnv(hardware_range={"noise_factor": (1, 3)}),
            "hardware_range must be a HardwareRange",
        ),
        (lambda: Actuator(time_constant=-1.0), "time_constant"),
        (lambda: Actuator(rate_limit=0.0), "rate_limit"),
        (lambda: Actuator(delay=True), "delay"),
        (lambda: Sensors(noise={"theta": -0.1}), "noise"),
        (lambda: Sensors(delay=2.5), "delay"),
        (lambda: PlateFlutterGroundEnv(sensors=Sensors(noise={"thta": 0.1})), "cannot be observed"),
        (lambda: PlateFlutterGroundEnv(actuator="slow"), "actuator"),
    ],
)
def test_bad_models_are_named(make, message):
    with pytest.raises((TypeError, ValueError), match=message):
        make()
