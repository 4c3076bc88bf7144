"""Stable-Baselines3's ``VecEnv`` over the batched vector env, so that SB3 trains on the batched
physics in one process (a module of its own: it needs SB3, which the physics and the env do not)."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """Stable-Baselines3's ``VecEnv`` interface over a :class:`PlateFlutterGroundVectorEnv`, so that
    SB3 trains on the batched physics in one process.

    SB3's conventions: ``reset()`` returns the observations only (``venv.seed(s)`` seeds plate
    ``i`` with ``s + i`` at the next reset), an ended plate is reset at once with its last
    observation in ``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]`` telling
    a time limit from a termination.
    """

    def __init__(self, vector_env: PlateFlutterGroundVectorEnv) -> None:
        if not isinstance(vector_env, PlateFlutterGroundVectorEnv):
            raise TypeError(f"SB3VecEnv wraps a PlateFlutterGroundVectorEnv, got {type(vector_env).__name__}")
        self.vector_env = vector_env
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)
        self._actions: np.ndarray | None = None
        self._steps = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self) -> np.ndarray:
        seeds = [None if s is None else int(s) for s in self._seeds]
        observations = []
        for i, env in enumerate(self.vector_env.envs):
            obs, info = env.reset(seed=seeds[i], options=self._options[i] or None)
            observations.append(obs)
            self.reset_infos[i] = info
        self._reset_seeds()
        self._reset_options()
        self._steps[:] = 0
        return np.stack(observations)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        observations = np.empty((self.num_envs, *self.observation_space.shape), dtype=np.float32)
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]

        def record(i: int, result: tuple) -> None:  # as each plate's result arrives
            obs, reward, terminated, _, info = result
            self._steps[i] += 1
            truncated = not terminated and self.vector_env.reached_limit(self._steps[i])
            info = dict(info)
            if terminated or truncated:
                info["terminal_observation"] = obs
                info["TimeLimit.truncated"] = truncated
                obs, self.reset_infos[i] = self.vector_env.envs[i].reset()
                self._steps[i] = 0
            observations[i], rewards[i], dones[i] = obs, reward, terminated or truncated
            infos[i] = info

        self.vector_env.advance(self._actions, np.ones(self.num_envs, dtype=bool), on_result=record)
        return observations, rewards, dones, infos

    def close(self) -> None:
        self.vector_env.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.vector_env.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        for i in self._get_indices(indices):
            setattr(self.vector_env.envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        envs = self.vector_env.envs
        return [getattr(envs[i], method_name)(*method_args, **method_kwargs) for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> list:
        return [env.render() for env in self.vector_env.envs]
