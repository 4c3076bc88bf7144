"""Residual reinforcement learning: the gain-scheduled LQG plus a learned, bounded correction
(or, for a policy that only reads the loop's command, the policy alone).

The action applied is ``clip(a_LQG + bound * pi(o, a_LQG), -1, 1)``: the benchmark's reference
design (:class:`agents.controllers.GainScheduledLQG`, on the measured operating point: the same
information as every other controller) and a policy's correction of at most ``bound`` of full
command. The policy reads the observation and the LQG's command (clipped to [-1, 1]): what the
linear loop is about to do, which it could otherwise only infer from the observation's history.
A :class:`~agents.policies.RestingPolicy` corrects nothing at rest by construction (the command
is 0 there too), so the residual loop starts where the LQG is and rests where it rests; training
only has to learn where the linear design falls short (saturation, the rate limit, large
switch-on states, turbulence). The LQG's filter is fed the action actually applied, correction
included.

With ``corrects=False`` the action is the policy's alone, ``clip(bound * pi(o, a_LQG), -1, 1)``:
the loop's command is one more input (a linear function of its filter's estimate of the plate's
state, which the sensors do not measure whole), not a starting point; such a policy starts from
rest as PPO's does, where a loop that fails from a switch-on state (the hard tier's) would be a
poor start.

:class:`ResidualVecEnv` runs one LQG per plate of a Stable-Baselines3 vector env, so that any SB3
algorithm learns the correction; :class:`ResidualController` runs a trained one in the benchmark.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from agents.controllers import BatchedLoop, Controller
from agents.policy_file import MLPActor

__all__ = ["ResidualVecEnv", "ResidualController", "applied_action", "BOUND"]

# The correction's reach, a fraction of full command: half the authority, enough to change what
# the LQG commands at a switch-on state (where it saturates), not enough to override the loop.
BOUND = 0.5


def applied_action(commands: np.ndarray, actions: np.ndarray, bound: float, corrects: bool) -> np.ndarray:
    """The action applied: ``clip(commands + bound * actions, -1, 1)``, the loop's commands left
    out where the policy does not correct them (``corrects=False``: it only reads them)."""
    return np.clip((commands if corrects else 0.0) + bound * actions, -1.0, 1.0)


class ResidualVecEnv(VecEnvWrapper):
    """A vector env whose actions are corrections to the gain-scheduled LQG's commands.

    ``lqg`` (the gain-scheduled LQG, or the phased loop of two) must run one loop per plate
    (``plates == venv.num_envs``) on the measured operating point, observing what the env
    observes. The observation is the env's with the loop's command for it appended (clipped to
    [-1, 1]); the applied action is ``clip(lqg + bound * correction, -1, 1)`` (``corrects=False``:
    ``clip(bound * action, -1, 1)``, the loop only read), and a plate whose episode ended starts
    its loop afresh.
    """

    def __init__(self, venv: VecEnv, lqg: BatchedLoop, bound: float = BOUND, corrects: bool = True) -> None:
        if lqg.plates != venv.num_envs or lqg.operating_point != "measured":
            raise ValueError(
                f"ResidualVecEnv needs a measured gain-scheduled loop of {venv.num_envs} plates, got "
                f"{lqg.plates} plates, operating point {lqg.operating_point!r}"
            )
        if not 0 < bound <= 2:
            raise ValueError(f"ResidualVecEnv: bound must lie in (0, 2], got {bound!r}")
        low = np.append(venv.observation_space.low, -1.0).astype(np.float32)
        high = np.append(venv.observation_space.high, 1.0).astype(np.float32)
        super().__init__(venv, observation_space=spaces.Box(low, high, dtype=np.float32))
        self.lqg, self.bound, self.corrects = lqg, float(bound), bool(corrects)
        self._commands = np.zeros(venv.num_envs)

    def _with_command(self, observations: np.ndarray) -> np.ndarray:
        """The LQG's commands for these newest observations (its estimates updated), appended."""
        self._commands = self.lqg.commands(observations)
        return np.hstack([observations, np.clip(self._commands, -1.0, 1.0)[:, None]]).astype(np.float32)

    def reset(self) -> np.ndarray:
        observations = self.venv.reset()
        self.lqg.reset_plates(np.ones(self.num_envs, dtype=bool))
        return self._with_command(observations)

    def step_async(self, actions: np.ndarray) -> None:
        correction = np.asarray(actions, dtype=float).reshape(self.num_envs)
        applied = applied_action(self._commands, correction, self.bound, self.corrects)
        self.lqg.applied(applied)
        self.venv.step_async(applied.astype(np.float32).reshape(self.num_envs, 1))

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        if np.any(dones):  # the observation of a done plate is its next episode's first
            self.lqg.reset_plates(dones)
        for i in np.nonzero(dones)[0]:  # SB3 keeps the last observation of an episode: append its command too
            if "terminal_observation" in infos[i]:
                infos[i]["terminal_observation"] = np.append(infos[i]["terminal_observation"], 0.0).astype(np.float32)
        return self._with_command(observations), rewards, dones, infos


class ResidualController(Controller):
    """A trained residual policy in the benchmark: its base loop (rebuilt from the tier's
    schedules: :func:`agents.baselines.residual_base`) plus its actor's correction, bounded by
    ``bound`` (``corrects=False``: the actor's action alone, the loop's command only read)."""

    def __init__(self, lqg: BatchedLoop, actor: MLPActor, bound: float, corrects: bool = True) -> None:
        if lqg.plates != 1:
            raise ValueError("ResidualController runs one plate's loop")
        self.lqg, self.actor, self.bound, self.corrects = lqg, actor, float(bound), bool(corrects)
        self.observations = actor.spec.observations
        self.name = actor.spec.controller_name

    @property
    def env_arguments(self) -> dict:
        return self.actor.spec.env_arguments()

    def reset(self, info: dict | None = None) -> None:
        self.lqg.reset(info)

    def predict(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32).reshape(-1)
        command = self.lqg.commands(obs)
        inputs = np.append(obs, np.clip(command, -1.0, 1.0)).astype(np.float32)
        action = applied_action(command, self.actor(inputs), self.bound, self.corrects)
        self.lqg.applied(action)
        return action.astype(np.float32)
