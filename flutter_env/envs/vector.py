"""A batched vector environment of PlateFlutterGround-v0 (its SB3 ``VecEnv`` adapter:
:mod:`flutter_env.envs.sb3`).

Each plate is a :class:`PlateFlutterGroundEnv` (its own simulation, wake, histories, RNG stream,
resets and termination), and one step advances the physics of every plate together in compiled,
GIL-free calls over ``num_threads`` threads (:class:`flutter_env.batch.SimulationBatch`). The
Python around the physics is the single env's own, so plate ``i`` of a batch seeded with ``s``
follows the single env seeded with ``s + i`` bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from flutter_env.batch import SimulationBatch
from flutter_env.envs.plate_flutter_ground import MAX_EPISODE_STEPS, PlateFlutterGroundEnv

if TYPE_CHECKING:
    from flutter_env.simulation import Simulation

__all__ = ["PlateFlutterGroundVectorEnv"]


class PlateFlutterGroundVectorEnv(VectorEnv):
    """``num_envs`` plates stepped together, with batched arrays in and out.

    Made by ``gymnasium.make_vec("PlateFlutterGround-v0", num_envs=n)`` (its default
    vectorisation). Keyword arguments are those of :class:`PlateFlutterGroundEnv`, plus
    ``num_threads`` (threads of the physics, default 1; at most the cores). Each plate draws its
    own V, H, start and gust from its own RNG (``reset(seed=s)`` seeds plate ``i`` with ``s + i``,
    or give a list of ``num_envs`` seeds). Episodes end as in the single environment, or are
    truncated after ``max_episode_steps`` (``None``: never); an ended plate is reset on the next ``step``
    (``AutoresetMode.NEXT_STEP``), which returns its first observation with reward 0.
    """

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = MAX_EPISODE_STEPS,
        render_mode: str | None = None,
        num_threads: int = 1,
        **kwargs: Any,
    ):
        if isinstance(num_envs, bool) or not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if max_episode_steps is not None and not (_is_integer(max_episode_steps) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None (no limit): {max_episode_steps!r}")
        self.batch = SimulationBatch(num_envs, num_threads)
        self.envs = [PlateFlutterGroundEnv(render_mode=render_mode, **kwargs) for _ in range(num_envs)]
        self.num_envs = num_envs
        self.num_threads = num_threads
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._ended = np.zeros(num_envs, dtype=bool)

    def _seeds(self, seed: int | list[int] | None) -> list[int | None]:
        """One seed per plate, every one checked before any plate is reset."""
        if isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != self.num_envs:
                raise ValueError(f"reset: seed is a list of {len(seed)} seeds for {self.num_envs} plates")
            bad = [s for s in seed if not (s is None or (_is_integer(s) and s >= 0))]
            if bad:
                raise ValueError(f"reset: seeds must be non-negative integers or None, got {bad} in {list(seed)}")
            return [None if s is None else int(s) for s in seed]
        if seed is None or (_is_integer(seed) and seed >= 0):
            return [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        raise TypeError(f"reset: seed must be a non-negative int, a list of {self.num_envs} such or None, got {seed!r}")

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        observations: list[np.ndarray] = []
        infos: dict[str, Any] = {}
        for i, (env, s) in enumerate(zip(self.envs, self._seeds(seed))):
            obs, info = env.reset(seed=s, options=options)
            observations.append(obs)
            infos = self._add_info(infos, info, i)
        self._steps[:] = 0
        self._ended[:] = False
        return np.stack(observations), infos

    def advance(
        self, actions: np.ndarray, active: np.ndarray, on_result: Callable[[int, tuple], None] | None = None
    ) -> list[tuple | None]:
        """Step the ``active`` plates one step together; per plate the single env's
        ``(obs, reward, terminated, truncated, info)``, or ``None`` for an inactive plate.
        ``actions`` are checked for every plate first (see :meth:`step`). ``on_result(i,
        result)`` is called for each active plate as soon as its result is ready, while other
        plates may still be computing (it may reset plate ``i``, not the others)."""
        actions = self._checked_actions(actions)
        active = np.asarray(active, dtype=bool)
        values = [
            env.begin_step(a) if on else None for env, a, on in zip(self.envs, actions[:, 0].tolist(), active.tolist())
        ]
        stepping = np.array([v is not None for v in values])
        controls = [env.applied_moment if v is not None else 0.0 for env, v in zip(self.envs, values)]
        results: list[tuple | None] = [None] * self.num_envs

        def conclude(i: int, error) -> None:
            value = values[i]
            assert value is not None  # only the plates begun are concluded
            results[i] = result = self.envs[i].finish_step(value, error)
            if on_result is not None:
                on_result(i, result)

        try:
            sims = cast("list[Simulation]", [env.sim for env in self.envs])  # begin_step refuses a step before reset
            self.batch.step(sims, controls, stepping, on_finish=conclude)
        except BaseException:
            for i, env in enumerate(self.envs):
                if stepping[i] and results[i] is None:  # begun, never concluded: the episode is over
                    env.interrupt()
            raise
        for i, env in enumerate(self.envs):
            if active[i] and not stepping[i]:  # stepped after termination: the single env's warning and reply
                results[i] = reply = env.step_after_termination()
                if on_result is not None:
                    on_result(i, reply)
        return results

    def step(self, actions: np.ndarray):
        observations = np.empty(self.observation_space.shape, dtype=np.float32)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        results = self.advance(actions, ~self._ended)
        for i, env in enumerate(self.envs):
            if self._ended[i]:
                observations[i], info = env.reset()
                self._steps[i] = 0
            else:
                result = results[i]
                assert result is not None  # every active plate has its result
                observations[i], rewards[i], terminated[i], _, info = result
                self._steps[i] += 1
                truncated[i] = not terminated[i] and self.reached_limit(self._steps[i])
            infos = self._add_info(infos, info, i)
        self._ended = terminated | truncated
        return observations, rewards, terminated, truncated, infos

    def _add_info(self, infos: dict[str, Any], info: dict[str, Any], i: int) -> dict[str, Any]:
        """Plate ``i``'s ``info`` added to the batched ``infos`` in Gymnasium's layout (per key an
        array over the plates and a ``_key`` mask of the plates that set it), with one change: a
        key that is ``None`` on some plate (the height in free air, the cycle of a disturbance
        start) holds objects, whichever plate comes first; Gymnasium's fixes the first plate's
        number type and then cannot store ``None``."""
        for key, value in info.items():
            array = infos.get(key)
            if array is None:
                number = isinstance(value, (bool, int, float, np.number))
                array = np.zeros(self.num_envs, type(value)) if number else np.full(self.num_envs, None, object)
            elif value is None and array.dtype != object:
                array = array.astype(object)
            array[i] = value
            mask = infos.get(f"_{key}", np.zeros(self.num_envs, dtype=bool))
            mask[i] = True
            infos[key], infos[f"_{key}"] = array, mask
        return infos

    def reached_limit(self, steps: int) -> bool:
        return self.max_episode_steps is not None and steps >= self.max_episode_steps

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

    def render(self) -> tuple[np.ndarray | None, ...] | None:
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        # also after a constructor that raised (gymnasium's __del__ closes every VectorEnv)
        if hasattr(self, "batch"):
            self.batch.close()
        for env in getattr(self, "envs", ()):
            env.close()


def _is_integer(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
