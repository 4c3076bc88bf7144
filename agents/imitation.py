"""Expert-guided PPO: behaviour cloning from a classical loop, then PPO fine-tuning.

The expert is the tier's :class:`~agents.controllers.GainScheduledLQG` (``bc_ppo``) or its
rate-aware MPC (:class:`~agents.mpc.GainScheduledMPC`, ``mpc_bc_ppo``) on the measured operating
point: the same information the policy gets. Its demonstrations are played on the training env
itself (the policy's own observations, frame stack included), with the policy's exploration noise
added to the applied command and the clean command as the label (noise injection: the states
just off the expert's path are covered, so the clone knows how to return to it). The actor's mean
is fitted to those labels by least squares; the critic then learns the clone's value during a
few rollouts in which the actor is frozen, so that PPO's first advantages do not come from a
random critic (which would undo the cloning in the first updates). Every step played, the
demonstrations' and the frozen rollouts' alike, counts in the run's env-step budget.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from agents.controllers import GainScheduledLQG

__all__ = ["Demonstrations", "CloningReport", "demonstrate", "clone", "actor_parameters", "FrozenActorCallback"]


@dataclass(frozen=True)
class Demonstrations:
    """The expert's play: ``observations`` ``(samples, observation)`` as the policy sees them,
    ``commands`` ``(samples,)`` the expert's clipped commands for them (the labels), and
    ``env_steps`` the steps played."""

    observations: np.ndarray
    commands: np.ndarray
    env_steps: int


@dataclass(frozen=True)
class CloningReport:
    """How well the actor's mean reproduces the expert on its demonstrations: RMS error of the
    action before and after the fit (before: the untrained actor, near zero), the RMS of the
    expert's command, and the env steps of the demonstrations."""

    env_steps: int
    rms_command: float
    rms_error_before: float
    rms_error_after: float


def demonstrate(venv: VecEnv, expert: GainScheduledLQG, steps: int, noise: float, seed: int) -> Demonstrations:
    """Play ``expert`` (one loop per plate of ``venv``) for ``steps`` env steps in all, rounded up
    to whole steps of every plate.

    ``noise``: the standard deviation of the Gaussian exploration added to the applied command
    (fraction of full command); the expert's filter is fed what is applied.
    """
    if expert.plates != venv.num_envs:
        raise ValueError(f"demonstrate: the expert runs {expert.plates} loops for {venv.num_envs} plates")
    if not noise >= 0:
        raise ValueError(f"demonstrate: noise must be >= 0, got {noise!r}")
    rng = np.random.default_rng(seed)
    rounds = -(-steps // venv.num_envs)
    observations = venv.reset()
    expert.reset_plates(np.ones(venv.num_envs, dtype=bool))
    seen, labels = [], []
    for _ in range(rounds):
        command = np.clip(expert.commands(observations), -1.0, 1.0)
        seen.append(np.asarray(observations, dtype=np.float32).copy())
        labels.append(command.astype(np.float32))
        applied = np.clip(command + noise * rng.standard_normal(venv.num_envs), -1.0, 1.0)
        expert.applied(applied)
        observations, _, dones, _ = venv.step(applied.astype(np.float32).reshape(venv.num_envs, 1))
        if np.any(dones):  # the observation of a done plate is its next episode's first
            expert.reset_plates(dones)
    return Demonstrations(np.concatenate(seen), np.concatenate(labels), rounds * venv.num_envs)


def actor_parameters(policy) -> list:
    """The actor's parameters of an SB3 ``ActorCriticPolicy`` with separate networks: its hidden
    layers, its action layer and its log-std (the critic's are the rest)."""
    return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]


def clone(policy, demonstrations: Demonstrations, epochs: int, batch_size: int, learning_rate: float,
          seed: int) -> CloningReport:  # fmt: skip
    """Fit the mean action of ``policy`` (an SB3 ``ActorCriticPolicy``) to the expert's commands
    by least squares (Adam, ``epochs`` passes over the demonstrations in shuffled minibatches)."""
    import torch as th

    if not (isinstance(epochs, int) and epochs > 0 and isinstance(batch_size, int) and batch_size > 0):
        raise ValueError(f"clone: epochs and batch_size must be positive integers, got {epochs!r}, {batch_size!r}")
    observations = th.as_tensor(demonstrations.observations)
    labels = th.as_tensor(demonstrations.commands)[:, None]
    # the mean does not depend on the log-std: it gets no gradient, and Adam leaves it as it is
    optimiser = th.optim.Adam([p for p in actor_parameters(policy) if p.requires_grad], lr=learning_rate)
    generator = th.Generator().manual_seed(seed)

    def mean_action(x):
        return policy.get_distribution(x).mode()

    def rms_error() -> float:
        with th.no_grad():
            return float(th.sqrt(th.mean((mean_action(observations).clamp(-1, 1) - labels) ** 2)))

    before = rms_error()
    policy.set_training_mode(True)
    for _ in range(epochs):
        for batch in th.randperm(len(labels), generator=generator).split(batch_size):
            # the benchmark's action is the mean clipped to [-1, 1]: fit what is applied
            loss = th.mean((mean_action(observations[batch]).clamp(-1, 1) - labels[batch]) ** 2)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    policy.set_training_mode(False)
    rms = float(th.sqrt(th.mean(labels**2)))
    return CloningReport(demonstrations.env_steps, rms, before, rms_error())


class FrozenActorCallback(BaseCallback):
    """Keeps the actor (its network, action layer and log-std) fixed through the rollouts that end
    before the model has run ``until`` env steps: PPO's updates of those train only the critic,
    and the update of the rollout that reaches ``until`` is the first to train both."""

    def __init__(self, until: int) -> None:
        super().__init__()
        self.until = until
        self._frozen: list = []

    def _on_training_start(self) -> None:
        if self.num_timesteps < self.until:
            self._frozen = [p for p in actor_parameters(self.model.policy) if p.requires_grad]
            for p in self._frozen:
                p.requires_grad_(False)  # the optimiser skips a parameter without a gradient

    def _on_rollout_end(self) -> None:  # PPO updates after this call
        if self.num_timesteps >= self.until:
            self._release()

    def _on_training_end(self) -> None:  # training that stops early leaves a model to train on
        self._release()

    def _release(self) -> None:
        for p in self._frozen:
            p.requires_grad_(True)
        self._frozen = []

    def _on_step(self) -> bool:
        return True
