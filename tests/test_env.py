"""PlateFlutterGround-v0 as a Gymnasium environment."""

import gc
import math
import pickle
import sys
import threading
import time
import warnings

import gymnasium as gym
import numpy as np
import pytest

import flutter_env  # noqa: F401
from flutter_env import Flow, InitialState, Simulation
from flutter_env.envs import PlateFlutterGroundEnv
from flutter_env.envs.vector import PlateFlutterGroundVectorEnv
from flutter_env.simulation import SimulationError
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


def _vector_rollout(envs, steps: int) -> list[np.ndarray]:
    actions = np.array([[0.4], [-0.7]], dtype=np.float32)
    obs, _ = envs.reset(seed=3)
    rows = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = envs.step(actions)
        rows.append(np.concatenate([obs.ravel(), reward, terminated, truncated]))
    envs.close()
    return rows


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_gymnasium_vector_envs_equal_the_native_one(mode):
    # 60 steps cross the 50-step time limit, so the autoreset is compared too
    kwargs = dict(num_envs=2, start="disturbance", max_episode_steps=50)
    wrapped = _vector_rollout(gym.make_vec("PlateFlutterGround-v0", vectorization_mode=mode, **kwargs), 60)
    native = _vector_rollout(gym.make_vec("PlateFlutterGround-v0", **kwargs), 60)
    for a, b in zip(wrapped, native):
        np.testing.assert_array_equal(a, b)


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


def test_native_vector_env_matches_single_envs():
    envs = gym.make_vec("PlateFlutterGround-v0", num_envs=2, start="disturbance", max_episode_steps=40)
    assert type(envs).__name__ == "PlateFlutterGroundVectorEnv"
    single = [PlateFlutterGroundEnv(start="disturbance") for _ in range(2)]
    obs, _ = envs.reset(seed=5)
    for i, env in enumerate(single):
        np.testing.assert_array_equal(obs[i], env.reset(seed=5 + i)[0])
    actions = np.array([[0.3], [-0.6]], dtype=np.float32)
    for _ in range(40):
        obs, rewards, terminated, truncated, _ = envs.step(actions)
        for i, env in enumerate(single):
            o, r, t, *_ = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == r and terminated[i] == t
    assert truncated.all()
    envs.close()


def test_native_vector_env_truncates_and_autoresets():
    envs = gym.make_vec("PlateFlutterGround-v0", num_envs=2, start="disturbance", max_episode_steps=10)
    envs.reset(seed=0)
    zeros = np.zeros((2, 1), dtype=np.float32)
    for _ in range(9):
        *_, truncated, _ = envs.step(zeros)
        assert not truncated.any()
    *_, truncated, _ = envs.step(zeros)
    assert truncated.all()
    _, rewards, terminated, truncated, _ = envs.step(zeros)  # the reset step
    assert not (terminated.any() or truncated.any()) and np.all(rewards == 0)
    envs.close()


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


@pytest.mark.parametrize("arguments", [{"num_envs": 0}, {"num_envs": 2, "num_threads": 0}, {"num_envs": 2, "nope": 1}])
def test_a_vector_env_that_failed_to_build_raises_once_and_closes_quietly(arguments, monkeypatch):
    import gc

    unraisable = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)  # errors in __del__ land here
    with pytest.raises((ValueError, TypeError)):
        PlateFlutterGroundVectorEnv(**arguments)
    gc.collect()
    assert not unraisable, [str(u.exc_value) for u in unraisable]


def test_vector_env_checks_every_plate_before_stepping_any():
    envs = gym.make_vec("PlateFlutterGround-v0", num_envs=3, start="disturbance")
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"plates \[2\]"):
        envs.step(np.array([[0.1], [0.2], [np.nan]], dtype=np.float32))
    assert [env.sim.step_count for env in envs.envs] == [0, 0, 0]
    for bad in (np.zeros((3, 2)), np.zeros(2), np.zeros((1, 3))):
        with pytest.raises(ValueError, match="shape"):
            envs.step(bad)
    with pytest.raises(ValueError, match="2 seeds for 3 plates"):
        envs.reset(seed=[1, 2])
    _, _, _, _, info = envs.step(np.full((3, 1), 1e40))  # float64 beyond float32 range: clipped
    np.testing.assert_array_equal(info["control_moment"], [0.1, 0.1, 0.1])
    envs.close()


def test_batch_records_every_plate_when_a_callback_raises():
    # the calling thread reports chunks while the workers compute: an error there must not leave
    # the other plates stepped but unrecorded
    from flutter_env.batch import SimulationBatch

    envs = [PlateFlutterGroundEnv(start="disturbance") for _ in range(8)]
    for i, env in enumerate(envs):
        env.reset(seed=i)
    batch = SimulationBatch(8, num_threads=2)
    seen = []

    def report(i, error):
        seen.append(i)
        if i == 1:
            raise RuntimeError("callback failed at plate 1")

    with pytest.raises(RuntimeError, match="plate 1"):
        batch.step([env.sim for env in envs], np.zeros(8), on_finish=report)
    assert seen == [0, 1]  # no further reports once one failed
    assert [env.sim.step_count for env in envs] == [1] * 8
    assert [env.sim.history.s[-1] for env in envs] == [0.1] * 8  # the new level recorded (s = 2 / N_el)
    batch.step([env.sim for env in envs], np.zeros(8))  # and the batch steps on
    assert [env.sim.step_count for env in envs] == [2] * 8
    batch.close()


def test_concurrent_threads_claim_each_chunk_once():
    # the batch's threads share a step's chunks through one word in machine code (the step's
    # generation and its next chunk): two threads claiming two million chunks must take each
    # exactly once (a plain load and store repeats some), and a thread late from a step takes
    # nothing of the next
    from concurrent.futures import ThreadPoolExecutor

    from numba import njit

    from flutter_env.batch import claim, publish

    @njit(nogil=True)
    def claim_all(sync, generation, taken):
        c = claim(sync, generation, taken.shape[0])
        while c >= 0:
            taken[c] += 1
            c = claim(sync, generation, taken.shape[0])

    sync, taken = np.zeros(2, dtype=np.int64), np.zeros(2_000_000, dtype=np.int64)
    claim_all(np.zeros(2, dtype=np.int64), 1, np.zeros(1, dtype=np.int64))  # compiled before the race
    publish(sync, 7)
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(lambda _: claim_all(sync, 7, taken), range(2)))
    assert np.all(taken == 1)
    publish(sync, 8)
    assert claim(sync, 7, taken.shape[0]) == -1  # step 7 is over
    assert claim(sync, 8, taken.shape[0]) == 0


def _new_batch_threads(before: set) -> set:
    """The batch worker threads alive now that were not in ``before`` (other tests' may linger)."""
    return {t for t in threading.enumerate() if t.name == "flutter-batch"} - before


def test_batch_workers_stop_on_close_and_with_an_unclosed_batch():
    from flutter_env.batch import SimulationBatch

    before = _new_batch_threads(set())
    envs = gym.make_vec("PlateFlutterGround-v0", num_envs=4, num_threads=2, start="disturbance")
    envs.reset(seed=0)
    envs.step(np.zeros((4, 1)))
    (worker,) = _new_batch_threads(before)
    envs.close()
    assert not worker.is_alive()
    plates = [PlateFlutterGroundEnv(start="disturbance") for _ in range(4)]
    for env in plates:
        env.reset(seed=0)
    unclosed = SimulationBatch(4, num_threads=2)
    unclosed.step([env.sim for env in plates], np.zeros(4))
    (worker,) = _new_batch_threads(before)
    del unclosed  # never closed: its workers end with it
    gc.collect()
    worker.join(5.0)  # the collection stopped it
    assert not worker.is_alive()


def test_an_error_in_a_worker_reaches_the_calling_thread():
    # a worker that raises after claiming a chunk must not leave the calling thread waiting
    from flutter_env import batch as engine

    plates = [PlateFlutterGroundEnv(start="disturbance") for _ in range(4)]
    for env in plates:
        env.reset(seed=0)
    sims = [env.sim for env in plates]
    before = _new_batch_threads(set())
    batch = engine.SimulationBatch(4, num_threads=2)
    batch.step(sims, np.zeros(4))
    batch.close()
    _, _, is_computed, wait = batch._kernels

    def failing_worker(*args):
        *shared, mine, _, _ = args
        sync = shared[8]
        while sync[engine.CLAIM] >> engine.CHUNK_BITS == mine[0]:  # the next step opens
            time.sleep(1e-4)
        engine.claim(sync, mine[0] + 1, 4)
        raise FloatingPointError("worker failed")

    batch._kernels = (lambda *args: 0, failing_worker, is_computed, wait)  # the caller steps none
    with pytest.raises(FloatingPointError, match="worker failed"):
        batch.step(sims, np.zeros(4))
    assert _new_batch_threads(before) == set()  # the failed worker is gone
    batch.close()


def test_plates_an_error_left_half_stepped_are_halted():
    # an error raised in the calling thread's own kernel: its plates are neither recorded nor
    # waited for, but halted, so they cannot step on from a half-made level
    from flutter_env import batch as engine

    sims = [Simulation(flow=Flow(reduced_speed=1.9, height=0.5)) for _ in range(2)]
    batch = engine.SimulationBatch(2)
    batch.step(sims, np.zeros(2))
    _, serve, is_computed, wait = batch._kernels

    def failing_kernel(*args):
        *shared, mine, _, _ = args
        mine[1] = engine.claim(shared[8], mine[0] + 1, 1)  # the chunk it steps, when the error comes
        raise ZeroDivisionError("division by zero")

    batch._kernels = (failing_kernel, serve, is_computed, wait)
    with pytest.raises(ZeroDivisionError):
        batch.step(sims, np.zeros(2))
    assert all(sim.failed for sim in sims)
    with pytest.raises(SimulationError, match="an error interrupted this plate's step"):
        batch.step(sims, np.zeros(2))


def test_an_interrupted_batch_step_records_every_plate_it_stepped():
    # an exception in the calling thread (a KeyboardInterrupt) ends the step at once: every plate
    # already stepped, here or on the worker, is recorded, so the plates continue as alone
    from flutter_env.batch import SimulationBatch

    def plates() -> list[Simulation]:
        return [
            Simulation(flow=Flow(reduced_speed=1.9, height=0.5, initial=InitialState(theta=0.05))) for _ in range(4)
        ]

    sims, alone = plates(), plates()
    batch = SimulationBatch(4, num_threads=2)
    finish = batch._finish

    def interrupted_once(simulations, i):
        if i == 2 and not interrupted:
            interrupted.append(i)
            raise KeyboardInterrupt
        return finish(simulations, i)

    interrupted: list[int] = []
    batch._finish = interrupted_once
    controls = np.array([0.01, -0.02, 0.03, 0.0])
    with pytest.raises(KeyboardInterrupt):
        batch.step(sims, controls)
    assert [sim.step_count for sim in sims[:3]] == [1, 1, 1]  # plate 3 is stepped if it was claimed in time
    assert [len(sim.history.s) for sim in sims] == [sim.step_count + 1 for sim in sims]  # and all recorded
    batch.step(sims, controls)
    batch.close()
    for sim, reference, control in zip(sims, alone, controls):
        for _ in range(sim.step_count):
            reference.step(control)
        np.testing.assert_array_equal(sim.dynamic_state.integrator.y, reference.dynamic_state.integrator.y)


def test_plates_a_vector_step_did_not_conclude_end_their_episodes():
    envs = PlateFlutterGroundVectorEnv(num_envs=3, num_threads=2, start="disturbance")
    envs.reset(seed=0)
    conclude = envs.envs[1].finish_step

    def interrupted(*args):
        envs.envs[1].finish_step = conclude
        raise KeyboardInterrupt

    envs.envs[1].finish_step = interrupted
    with pytest.raises(KeyboardInterrupt):
        envs.step(np.zeros((3, 1)))
    with pytest.warns(UserWarning, match="interrupted the batched step"):
        _, _, terminated, _, info = envs.step(np.zeros((3, 1)))
    assert terminated.tolist() == [False, True, True]  # plate 0 concluded before the interrupt
    assert info["termination"][1:].tolist() == ["interrupted", "interrupted"]
    obs, reward, terminated, _, _ = envs.step(np.zeros((3, 1)))  # and the ended plates start anew
    assert reward[1:].tolist() == [0.0, 0.0] and not terminated.any()
    envs.close()


def test_a_pickled_threaded_batch_steps_as_the_original():
    envs = PlateFlutterGroundVectorEnv(num_envs=4, num_threads=2, start="disturbance")
    envs.reset(seed=3)
    envs.step(np.full((4, 1), 0.3))
    clone = pickle.loads(pickle.dumps(envs))
    actions = np.linspace(-1, 1, 4).reshape(4, 1)
    for _ in range(5):
        first, second = envs.step(actions), clone.step(actions)
    np.testing.assert_array_equal(first[0], second[0])
    envs.close()
    clone.close()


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
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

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


def test_thread_count_does_not_change_the_trajectory():
    runs = []
    for threads in (1, 2):
        envs = gym.make_vec("PlateFlutterGround-v0", num_envs=4, num_threads=threads, start="disturbance")
        runs.append(_vector_rollout_n(envs, 60, pause_every=20))  # pauses: the worker falls asleep
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def _vector_rollout_n(envs, steps: int, pause_every: int = 0) -> list[np.ndarray]:
    obs, _ = envs.reset(seed=21)
    rows = [obs]
    rng = np.random.default_rng(0)
    for k in range(steps):
        if pause_every and k % pause_every == pause_every - 1:
            time.sleep(0.02)
        obs, reward, *_ = envs.step(rng.uniform(-1, 1, (envs.num_envs, 1)))
        rows.append(np.concatenate([obs.ravel(), reward]))
    envs.close()
    return rows


def test_sb3_ppo_trains_on_the_batched_env():
    from stable_baselines3 import PPO

    from flutter_env.envs.sb3 import SB3VecEnv
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    venv = SB3VecEnv(PlateFlutterGroundVectorEnv(num_envs=4, num_threads=2, max_episode_steps=100, start="disturbance"))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps == 512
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


def test_the_sb3_adapter_is_a_class_that_pickles():
    import pickle

    from flutter_env.envs.sb3 import SB3VecEnv
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    assert isinstance(SB3VecEnv, type)
    venv = SB3VecEnv(PlateFlutterGroundVectorEnv(num_envs=2, start="disturbance"))
    venv.seed(4)
    clone = pickle.loads(pickle.dumps(venv))
    np.testing.assert_array_equal(clone.reset(), venv.reset())
    venv.close()
    clone.close()


def test_vector_seeds_are_all_checked_before_any_plate_is_reset():
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    envs = PlateFlutterGroundVectorEnv(num_envs=4, start="disturbance", max_episode_steps=None)
    envs.reset(seed=[np.int64(7), 8, 9, 10])  # NumPy integers are seeds too
    before = [env.sim for env in envs.envs]
    with pytest.raises(ValueError, match="non-negative"):
        envs.reset(seed=[100, 101, -1, 103])
    assert [env.sim for env in envs.envs] == before  # plates 0 and 1 were not reset either
    assert not envs.reached_limit(10**9)  # no limit: never truncated
    envs.close()


def test_a_developed_start_is_advanced_in_still_air_and_never_ends_before_the_episode():
    """A cached start (an LCO close to the ground, a switch-on state a period before the ground)
    advanced by a random phase in the episode's turbulence could reach the ground during the reset
    itself. It is advanced in still air, as it was cached, then flown in the turbulence."""
    from flutter_env.envs.tiers import make_tier

    env = make_tier("hard")
    # advanced in the turbulence, seed 9's phase took this start to the ground during the reset
    _, info = env.reset(seed=9, options={"reduced_speed": 2.1, "height": 0.5})
    assert info["start"] == "lco" and info["clearance"] > env.contact_clearance  # a cycle 0.2 c above the ground
