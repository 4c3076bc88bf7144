"""The batched vector env and its SB3 adapter, against single envs and Gymnasium's vector envs."""

import gc
import pickle
import sys

import gymnasium as gym
import numpy as np
import pytest

import flutter_env  # noqa: F401
from flutter_env.envs import PlateFlutterGroundEnv
from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

pytestmark = pytest.mark.usefixtures("cold_cache")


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


def test_plates_in_free_air_beside_plates_near_the_ground_batch_their_infos():
    """A height that is a number on one plate and None (free air) on the next must batch, in either
    order (Gymnasium's own info batching fixes the first plate's type and then fails on None)."""
    envs = gym.make_vec("PlateFlutterGround-v0", num_envs=6, start="disturbance", speed_range=(1.9, 2.0),
                        height_range=(0.5, 1.0), free_air_probability=0.5)  # fmt: skip
    for seed in range(20):
        _, infos = envs.reset(seed=seed)
        air = [h is None for h in infos["height"]]
        if not air[0] and any(air) and air != sorted(air):
            break
    assert not air[0] and any(air), air
    assert all(isinstance(h, float) for h, free in zip(infos["height"], air) if not free)
    assert infos["_height"].all()
    _, _, _, _, infos = envs.step(np.zeros((6, 1), dtype=np.float32))
    assert [h is None for h in infos["height"]] == air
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


@pytest.mark.parametrize("arguments", [{"num_envs": 0}, {"num_envs": 2, "num_threads": 0}, {"num_envs": 2, "nope": 1}])
def test_a_vector_env_that_failed_to_build_raises_once_and_closes_quietly(arguments, monkeypatch):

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


def test_sb3_ppo_trains_on_the_batched_env():
    from stable_baselines3 import PPO

    from flutter_env.envs.sb3 import SB3VecEnv
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    venv = SB3VecEnv(PlateFlutterGroundVectorEnv(num_envs=4, num_threads=2, max_episode_steps=100, start="disturbance"))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps == 512
    venv.close()


def test_the_sb3_adapter_is_a_class_that_pickles():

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


@pytest.mark.parametrize("plates", [None, 2])
def test_a_plate_that_struck_the_ground_is_freed_at_its_reset_not_by_the_garbage_collector(plates):
    """The single env and the batched one (``plates``) keep no struck simulation alive through a
    reference cycle with its failure (tests/test_simulation.py says why that matters)."""
    import weakref

    from flutter_env import InitialState

    options = {"reduced_speed": 2.5, "height": 0.3, "initial_state": InitialState(theta=0.3)}
    if plates is None:
        env = PlateFlutterGroundEnv(start="disturbance")
        env.reset(seed=0, options=options)
        envs, step = [env], lambda: env.step(np.ones(1, dtype=np.float32))[2:3]
    else:
        vector = PlateFlutterGroundVectorEnv(num_envs=plates, num_threads=1, start="disturbance")
        vector.reset(seed=0, options=options)
        envs, step = vector.envs, lambda: vector.step(np.ones((plates, 1), dtype=np.float32))[2]
    gc.disable()
    try:
        for _ in range(2000):
            struck = [weakref.ref(env.sim) for env in envs]
            terminated = np.atleast_1d(step())
            if terminated.any():
                break
        assert terminated.any()
        if plates is None:
            env.reset()
        else:
            step()  # the struck plates start again
        assert all(ref() is None for ref, ended in zip(struck, terminated) if ended)
    finally:
        gc.enable()
