"""A native vector environment of PlateFlutterGround-v0 (no wrappers, no subprocesses)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from flutter_env.envs.plate_flutter_ground import MAX_EPISODE_STEPS, PlateFlutterGroundEnv

__all__ = ["PlateFlutterGroundVectorEnv"]


class PlateFlutterGroundVectorEnv(VectorEnv):
    """``num_envs`` plates stepped in one process with batched arrays in and out.

    Made by ``gymnasium.make_vec("PlateFlutterGround-v0", num_envs=n)`` (its default
    vectorisation). Keyword arguments are those of :class:`PlateFlutterGroundEnv`; each plate
    draws its own V, H and start from its own RNG (``reset(seed=s)`` seeds plate ``i`` with
    ``s + i``). Episodes end as in the single environment, or are truncated after
    ``max_episode_steps``; an ended plate is reset on the next ``step`` (``AutoresetMode.NEXT_STEP``),
    which returns its first observation with reward 0.
    """

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        if isinstance(num_envs, bool) or not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if isinstance(max_episode_steps, bool) or not (isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be a positive integer, got {max_episode_steps!r}")
        self.envs = [PlateFlutterGroundEnv(render_mode=render_mode, **kwargs) for _ in range(num_envs)]
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._ended = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"reset: seed is a list of {len(seed)} seeds for {self.num_envs} plates")
            seeds = list(seed)
        elif seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            raise TypeError(f"reset: seed must be an int, a list of {self.num_envs} ints or None, got {seed!r}")
        observations, infos = [], {}
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            obs, info = env.reset(seed=s, options=options)
            observations.append(obs)
            infos = self._add_info(infos, info, i)
        self._steps[:] = 0
        self._ended[:] = False
        return np.stack(observations), infos

    def step(self, actions: np.ndarray):
        actions = self._checked_actions(actions)
        observations = np.empty(self.observation_space.shape, dtype=np.float32)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        for i, env in enumerate(self.envs):
            if self._ended[i]:
                observations[i], info = env.reset()
                self._steps[i] = 0
            else:
                observations[i], rewards[i], terminated[i], _, info = env.step(actions[i])
                self._steps[i] += 1
                truncated[i] = not terminated[i] and self._steps[i] >= self.max_episode_steps
            infos = self._add_info(infos, info, i)
        self._ended = terminated | truncated
        return observations, rewards, terminated, truncated, infos

    def _checked_actions(self, actions: np.ndarray) -> np.ndarray:
        """Actions as ``(num_envs, 1)`` float64, checked for every plate before any plate steps."""
        array = np.asarray(actions)
        if array.dtype.kind not in "fiub":
            raise TypeError(f"step: actions must be real numbers, got dtype {array.dtype}")
        if array.shape not in ((self.num_envs, 1), (self.num_envs,)):
            raise ValueError(f"step: actions must have shape ({self.num_envs}, 1), got {array.shape}")
        array = array.astype(np.float64).reshape(self.num_envs, 1)
        bad = np.nonzero(~np.isfinite(array[:, 0]))[0]
        if bad.size:
            raise ValueError(f"step: the actions of plates {bad.tolist()} are not finite ({array[bad, 0].tolist()})")
        return array

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
