"""PlateFlutterGround-v0 as a Gymnasium environment."""

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import flutter_env  # noqa: F401
from flutter_env import Flow, InitialState, Simulation
from flutter_env.envs import PlateFlutterGroundEnv
from flutter_env.envs.vector import PlateFlutterGroundVectorEnv
from flutter_env.stability import limit_cycle

pytestmark = pytest.mark.usefixtures("cold_cache")


def test_make_without_prior_import_and_time_limit():
    env = gym.make("flutter_env:PlateFlutterGround-v0", start="disturbance")
    assert env.spec.max_episode_steps == 2000
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4,) and obs.dtype == np.float32


def test_gymnasium_env_checker_passes_without_warnings():
    from gymnasium.utils.env_checker import check_env

    env = PlateFlutterGroundEnv(
        start="disturbance",
        observations=("h", "h_rate", "theta", "theta_rate", "cn", "cm", "clearance"),
        history_length=3,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)


def test_sb3_env_checker_passes_without_warnings():
    from stable_baselines3.common.env_checker import check_env

    env = PlateFlutterGroundEnv(start="disturbance")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, warn=True)


def rollout(env, seed, n, actions=None):
    obs, info = env.reset(seed=seed)
    records = [obs]
    rng = np.random.default_rng(0)
    for i in range(n):
        action = actions[i] if actions is not None else rng.uniform(-1, 1, 1).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        records.append(np.concatenate([obs, [reward, info["cn"], info["cm"], info["control_moment"]]]))
        assert type(terminated) is bool and type(truncated) is bool
        if terminated:
            break
    return records


def test_same_seed_same_episode_different_seed_differs():
    make = lambda: PlateFlutterGroundEnv(start="disturbance", speed_range=(1.9, 2.0))  # noqa: E731
    a, b, c = rollout(make(), 7, 300), rollout(make(), 7, 300), rollout(make(), 8, 300)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_open_loop_env_equals_the_bare_simulation():
    env = PlateFlutterGroundEnv(control=False)
    initial = InitialState(h=0.0, theta=0.05)
    obs, _ = env.reset(seed=1, options={"initial_state": initial, "reduced_speed": 1.95})
    sim = Simulation(flow=Flow(reduced_speed=1.95, height=0.5, initial=initial))
    for _ in range(400):
        obs, _, terminated, _, info = env.step(np.array([0.7], dtype=np.float32))  # ignored
        sim.step()
        assert info["control_moment"] == 0.0
        assert (info["h"], info["theta"]) == (sim.state[0], sim.state[2])
        assert info["cn"] == sim.cn and info["cm"] == sim.cm
    np.testing.assert_array_equal(obs, np.float32(np.array(sim.state) / np.array([0.1, 0.05, 0.25, 0.1])))


@pytest.mark.slow  # computes the cycle in a cold cache: 3 s
def test_lco_start_is_the_open_loop_limit_cycle(tmp_path):
    env = PlateFlutterGroundEnv(control=False)
    env.reset(seed=3)
    assert len(list((tmp_path / "lco-cache").glob("lco-*.npz"))) == 1  # computed once, then cached
    env.reset(seed=4)
    thetas = []
    for _ in range(1200):
        _, _, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
        thetas.append(info["theta"])
        assert not terminated
    amplitude = 0.5 * (max(thetas) - min(thetas))
    reference = limit_cycle(1.95, height=0.5).pitch_amplitude
    assert amplitude == pytest.approx(reference, rel=0.05)


def test_ground_strike_terminates_before_the_plate_goes_under():
    env = PlateFlutterGroundEnv(height=0.2, reduced_speed=2.2, control=False, start="disturbance", max_pitch=1.2)
    env.reset(seed=0, options={"initial_state": InitialState(theta=0.1)})
    for _ in range(20000):
        _, _, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
        if terminated:
            break
        assert info["clearance"] > env.contact_clearance
    assert info["termination"] == "ground"
    # caught within one step of closing to half an element (0.025 c), before any point went under
    assert 0.0 < info["clearance"] <= 0.025


def test_pitch_limit_terminates():
    env = PlateFlutterGroundEnv(height=None, reduced_speed=2.3, control=False, start="disturbance", max_pitch=0.15)
    env.reset(seed=0)
    for _ in range(20000):
        *_, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
        if terminated:
            break
    assert info["termination"] == "pitch_limit"


def test_actions_are_clipped_and_scaled():
    env = PlateFlutterGroundEnv(start="disturbance", max_control_moment=0.05)
    env.reset(seed=0)
    *_, info = env.step(np.array([3.0], dtype=np.float32))
    assert info["control_moment"] == 0.05
    *_, info = env.step(np.array([-0.5], dtype=np.float32))
    assert info["control_moment"] == -0.025


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_action_raises(bad):
    env = PlateFlutterGroundEnv(start="disturbance")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([bad], dtype=np.float32))


def test_bad_arguments_and_options_raise():
    with pytest.raises(TypeError, match="wingspan"):
        gym.make("PlateFlutterGround-v0", wingspan=3.0)
    with pytest.raises(ValueError, match="height"):
        PlateFlutterGroundEnv(height=-0.5)
    with pytest.raises(ValueError, match="reduced_speed"):
        PlateFlutterGroundEnv(reduced_speed=0.0)
    # a clearance the default height cannot leave is named as the argument to change
    with pytest.raises(ValueError, match="smaller contact_clearance"):
        PlateFlutterGroundEnv(contact_clearance=1.0)
    with pytest.raises(ValueError, match="observations"):
        PlateFlutterGroundEnv(observations=("theta", "lift"))
    with pytest.raises(ValueError, match="start"):
        PlateFlutterGroundEnv(start="random")
    env = PlateFlutterGroundEnv(start="disturbance")
    with pytest.raises(ValueError, match="gust"):
        env.reset(seed=0, options={"gust": 1.0})
    with pytest.raises(ValueError, match="height"):
        env.reset(seed=0, options={"height": 0.0})
    with pytest.raises(TypeError, match="options must be a dict"):
        env.reset(seed=0, options=[("height", 0.5)])


def test_lco_start_below_flutter_speed_explains_itself():
    env = PlateFlutterGroundEnv(reduced_speed=1.7)
    with pytest.raises(ValueError, match="disturbance"):
        env.reset(seed=0)


def test_info_fields():
    env = PlateFlutterGroundEnv(start="disturbance")
    _, info = env.reset(seed=0)
    *_, info = env.step(np.zeros(1, dtype=np.float32))
    for key in ("cn", "cm", "clearance", "control_moment", "wake_size", "corrector_iterations", "termination"):
        assert key in info
    assert info["termination"] is None and info["corrector_iterations"] >= 1


def test_pickles_and_closes_twice():
    env = PlateFlutterGroundEnv(start="disturbance", render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    clone = pickle.loads(pickle.dumps(env))
    a = env.step(np.zeros(1, dtype=np.float32))[0]
    b = clone.step(np.zeros(1, dtype=np.float32))[0]
    np.testing.assert_array_equal(a, b)
    env.close()
    env.close()


def test_rgb_array_render_draws_the_plate_where_it_is():
    frames = []
    for theta in (0.2, -0.2):
        env = PlateFlutterGroundEnv(start="disturbance", render_mode="rgb_array")
        env.reset(seed=0, options={"initial_state": InitialState(theta=theta)})
        frames.append(env.render())
    frame = frames[0]
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    # the plate is drawn black; pitched nose up, its leading edge (left) is above the trailing edge
    rows = [np.nonzero((f.sum(axis=2) < 60).any(axis=1))[0] for f in frames]
    assert rows[0].size and rows[1].size
    left = [np.nonzero((f[:, : f.shape[1] // 5].sum(axis=2) < 60).any(axis=1))[0].mean() for f in frames]
    assert left[0] < left[1]  # image rows count downward: nose up means a smaller row index


def test_render_follows_a_reset_to_another_height():
    env = PlateFlutterGroundEnv(start="disturbance", render_mode="rgb_array")
    plate_rows = []
    for height in (0.5, 1.0):
        env.reset(seed=0, options={"height": height, "initial_state": InitialState(theta=0.0)})
        frame = env.render()
        assert frame.shape == (240, 640, 3)
        # the plate is the thick black line around the elastic axis, a fifth of the way across,
        # inside the axes (rows 30-195: no tick labels or title)
        column = frame[30:195, 120:150].sum(axis=2).min(axis=1)
        plate_rows.append(np.nonzero(column < 60)[0].mean())
    assert plate_rows[1] < plate_rows[0] - 20  # higher above the ground: a smaller row index
    env.close()


@pytest.mark.slow
def test_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make("PlateFlutterGround-v0", render_mode="rgb_array", start="disturbance", max_episode_steps=30),
        str(tmp_path / "videos"),
        episode_trigger=lambda e: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    assert list((tmp_path / "videos").glob("*.mp4"))


@pytest.mark.slow
def test_sb3_subprocess_vec_env_equals_single_envs():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # the "module:" prefix makes fresh worker processes import (and so register) flutter_env
    venv = make_vec_env(
        "flutter_env:PlateFlutterGround-v0", n_envs=2, vec_env_cls=SubprocVecEnv, env_kwargs={"start": "disturbance"}
    )
    venv.seed(0)
    obs = venv.reset()
    single = [PlateFlutterGroundEnv(start="disturbance") for _ in range(2)]
    expected = [env.reset(seed=i)[0] for i, env in enumerate(single)]
    actions = np.array([[0.2], [-0.3]], dtype=np.float32)
    for _ in range(30):
        np.testing.assert_array_equal(obs, np.stack(expected))
        obs, rewards, dones, infos = venv.step(actions)
        expected = [env.step(actions[i])[0] for i, env in enumerate(single)]
    venv.close()


def test_step_after_termination_warns_and_does_not_step():
    env = PlateFlutterGroundEnv(height=None, reduced_speed=2.3, control=False, start="disturbance", max_pitch=0.06)
    env.reset(seed=0, options={"initial_state": InitialState(theta=0.05)})
    terminated = False
    while not terminated:
        obs, _, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
    level = env.sim.step_count
    with pytest.warns(UserWarning, match="already returned terminated"):
        again, reward, terminated, truncated, info2 = env.step(np.zeros(1, dtype=np.float32))
    assert terminated and not truncated and reward == 0.0 and env.sim.step_count == level
    np.testing.assert_array_equal(again, obs)
    assert info2["termination"] == info["termination"] == "pitch_limit"


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(n_elements=0), ValueError, "n_elements"),
        (dict(n_elements=-3), ValueError, "n_elements"),
        (dict(n_elements="20"), TypeError, "n_elements"),
        (dict(n_elements=20.0), TypeError, "n_elements"),
        (dict(n_elements=1000), ValueError, "n_elements"),
        (dict(observations="theta"), TypeError, "tuple of names"),
        (dict(observations=("theta", "theta")), ValueError, "at most once"),
        (dict(control="yes"), TypeError, "control"),
        (dict(control=1), TypeError, "control"),
        (dict(history_length=True), ValueError, "history_length"),
        (dict(history_length=0), ValueError, "history_length"),
        (dict(plate="table 1"), TypeError, "plate"),
        (dict(speed_range=(2.0, 1.9)), ValueError, "speed_range"),
        (dict(speed_range=1.9), ValueError, "speed_range"),
        (dict(height_range=(0.0, 1.0)), ValueError, "height_range must be a finite .low, high. pair with 0 < low"),
        (dict(max_control_moment=True), ValueError, "max_control_moment"),
        (dict(contact_clearance=-0.1), ValueError, "contact_clearance"),
        (dict(start=None), ValueError, "start"),
    ],
)
def test_bad_constructor_arguments_name_themselves(kwargs, error, match):
    with pytest.raises(error, match=match):
        PlateFlutterGroundEnv(**kwargs)


def test_many_elements_warn():
    with pytest.warns(UserWarning, match="n_elements = 150"):
        PlateFlutterGroundEnv(n_elements=150, start="disturbance")


@pytest.mark.parametrize(
    "action, error, match",
    [
        (np.zeros(2, dtype=np.float32), ValueError, "shape"),
        (np.zeros((1, 1), dtype=np.float32), ValueError, "shape"),
        (np.zeros(0, dtype=np.float32), ValueError, "shape"),
        (np.array([0.1 + 0.2j]), TypeError, "real"),
        (np.array(["0.1"]), TypeError, "real"),
    ],
)
def test_bad_actions_are_refused(action, error, match):
    env = PlateFlutterGroundEnv(start="disturbance")
    env.reset(seed=0)
    with pytest.raises(error, match=match):
        env.step(action)
    assert env.sim.step_count == 0


def test_scalar_action_and_huge_float64_are_clipped():
    env = PlateFlutterGroundEnv(start="disturbance")
    env.reset(seed=0)
    *_, info = env.step(0.5)
    assert info["control_moment"] == 0.05
    *_, info = env.step(np.array([1e40]))
    assert info["control_moment"] == 0.1


def test_initial_state_options_are_checked():
    env = PlateFlutterGroundEnv()
    with pytest.raises(ValueError, match="start='lco'"):
        env.reset(seed=0, options={"initial_state": InitialState(theta=0.02), "start": "lco"})
    with pytest.raises(ValueError, match="max_pitch"):
        env.reset(seed=0, options={"initial_state": InitialState(theta=0.6)})


def _gust_rollout(seed: int, **kwargs) -> np.ndarray:
    env = PlateFlutterGroundEnv(**kwargs)
    env.reset(seed=seed)
    rows = []
    for _ in range(150):
        _, _, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
        rows.append((info["gust_w"], info["gust_u"], info["theta"]))
        assert not terminated
    return np.array(rows)


def test_random_turbulence_is_drawn_from_the_env_rng():
    from flutter_env.params import Turbulence

    kwargs = dict(gust=Turbulence(0.02, 4.0), random_gust=True, start="disturbance")
    a, b, c = _gust_rollout(5, **kwargs), _gust_rollout(5, **kwargs), _gust_rollout(6, **kwargs)
    np.testing.assert_array_equal(a, b)  # same seed, same gusts and the same trajectory
    assert not np.allclose(a[:, 0], c[:, 0])  # another seed, another gust field
    assert np.std(a[:, 0]) > 1e-3 and np.any(a[:, 1] != 0)  # near the ground: w attenuated, u present


def test_a_gust_reset_option_moves_the_plate():
    from flutter_env.params import OneMinusCosineGust

    env = PlateFlutterGroundEnv(height=None, reduced_speed=1.8, start="disturbance")
    still, gusty = [], []
    for rows, options in ((still, {}), (gusty, {"gust": OneMinusCosineGust(0.05, 1.0, start=2.0)})):
        env.reset(seed=0, options={"initial_state": InitialState(theta=0.0), **options})
        for _ in range(300):
            _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
            rows.append((info["gust_w"], info["theta"]))
    still, gusty = np.array(still), np.array(gusty)
    assert np.all(still == 0.0)  # at rest in still air
    assert np.max(gusty[:, 0]) == pytest.approx(0.05, rel=1e-3)  # free air: the full gust at the axis
    assert np.max(np.abs(gusty[:, 1])) > 1e-3  # and the gust moves the plate
    with pytest.raises(ValueError, match="gust"):
        env.reset(seed=0, options={"gust": 0.05})
    with pytest.raises(ValueError, match="random_gust"):
        PlateFlutterGroundEnv(random_gust=True)


def test_lco_start_with_a_gust_arrives_after_the_episode_start():
    from flutter_env.params import SharpEdgedGust

    env = PlateFlutterGroundEnv(control=False, gust=SharpEdgedGust(0.01, start=3.0))
    _, info = env.reset(seed=2)
    # the restored cycle's clock is far past s = 3, the gust's is not: near the ground the front,
    # 1.5 chords ahead, is felt only through its image (w = -0.1 angle here)
    assert abs(info["gust_w"]) < 0.15 * 0.01
    seen = []
    for _ in range(200):
        *_, info = env.step(np.zeros(1, dtype=np.float32))
        seen.append(info["gust_w"])
    assert max(seen) > 0.3 * 0.01 and seen[-1] < 0.5 * max(seen)  # it arrives, and the ground blocks it


def test_sb3_adapter_equals_single_envs_through_an_autoreset():
    from flutter_env.envs.sb3 import SB3VecEnv

    venv = SB3VecEnv(PlateFlutterGroundVectorEnv(num_envs=3, max_episode_steps=25, start="disturbance"))
    venv.seed(11)
    obs = venv.reset()
    single = [PlateFlutterGroundEnv(start="disturbance") for _ in range(3)]
    expected = np.stack([env.reset(seed=11 + i)[0] for i, env in enumerate(single)])
    actions = np.array([[0.5], [-0.2], [0.9]], dtype=np.float32)
    for step in range(40):
        np.testing.assert_array_equal(obs, expected)
        obs, rewards, dones, infos = venv.step(actions)
        rows = [env.step(actions[i]) for i, env in enumerate(single)]
        np.testing.assert_array_equal(rewards, np.float32([r[1] for r in rows]))
        expected = np.stack([r[0] for r in rows])
        if step == 24:  # the time limit: SB3 resets at once and keeps the last observation
            assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
            np.testing.assert_array_equal(np.stack([info["terminal_observation"] for info in infos]), expected)
            expected = np.stack([env.reset()[0] for env in single])
        else:
            assert not dones.any()
    venv.close()


def test_the_log_reward_follows_the_benchmarks_log_scale_of_the_cost():
    from flutter_env.envs.reward import LOG_CEILING, LOG_FLOOR, RewardWeights

    log = RewardWeights(form="log")
    assert log.reward(0.0) == 1.0 and log.reward(LOG_CEILING) == pytest.approx(0.0) and log.reward(1e3) == 0.0
    # halving the residual motion (quartering the cost) pays the same near rest as in the LCO's range
    small = log.reward(1e-2 / 4) - log.reward(1e-2)
    large = log.reward(1.0 / 4) - log.reward(1.0)
    assert small == pytest.approx(large, rel=0.03) and small > 0
    exp = RewardWeights()
    assert exp.reward(1e-2 / 4) - exp.reward(1e-2) < 0.1 * small  # where exp(-c) hardly moves
    assert log.reward(math.nan) == 0.0 and LOG_FLOOR > 0


@pytest.mark.parametrize(
    "kwargs, error, name",
    [
        ({"h_ref": 1e-300}, ValueError, "h_ref"),
        ({"theta_ref": "0.1"}, TypeError, "theta_ref"),
        ({"plunge": True}, TypeError, "plunge"),
        ({"effort": math.inf}, ValueError, "effort"),
        ({"form": "square"}, ValueError, "form"),
    ],
)
def test_reward_weights_the_physics_cannot_represent_are_refused_by_name(kwargs, error, name):
    from flutter_env.envs.reward import RewardWeights

    with pytest.raises(error, match=name):
        RewardWeights(**kwargs)


def test_a_developed_start_is_advanced_in_still_air_and_never_ends_before_the_episode():
    """A cached start (an LCO close to the ground, a switch-on state a period before the ground)
    advanced by a random phase in the episode's turbulence could reach the ground during the reset
    itself. It is advanced in still air, as it was cached, then flown in the turbulence."""
    from flutter_env.envs.tiers import make_tier

    env = make_tier("hard")
    # advanced in the turbulence, seed 9's phase took this start to the ground during the reset
    _, info = env.reset(seed=9, options={"reduced_speed": 2.1, "height": 0.5})
    assert info["start"] == "lco" and info["clearance"] > env.contact_clearance  # a cycle 0.2 c above the ground
