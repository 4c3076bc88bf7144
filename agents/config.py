"""The PPO configuration: every hyperparameter of the main job in one place."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["TrainConfig"]


@dataclass(frozen=True)
class TrainConfig:
    """Training setup of ``train.py`` (saved beside the model as ``config.json``).

    ``task = "ideal"`` (``PlateFlutterGround-v0``): episodes start from developed open-loop LCOs
    with V and H drawn uniformly from ``speed_range`` x ``height_range`` (on the environment's
    0.01 / 0.05 grid); every draw is above the flutter speed at its height (V_c = 1.90 at H = 0.5,
    about 1.93 at H = 0.6), so every episode starts in a limit cycle. Another task is a tier of
    :mod:`flutter_env.envs.tiers`, whose own envelope, starts, actuator and sensors apply (the
    ranges here are then unused); :meth:`for_task` gives its defaults.
    """

    task: str = "ideal"
    history_length: int = 1  # observation frames stacked by the env (memory against partial observability)

    total_timesteps: int = 1_000_000
    seed: int = 0
    n_envs: int = 16  # plates of the batched env: enough to keep 2 threads busy (benchmarks/bench_vector.py)
    num_threads: int = 2  # physics threads of the batched env (the cores of the machine it was tuned on)
    vec: str = "batched"  # "batched" (one process, SB3VecEnv) or "subproc" (SB3 SubprocVecEnv)
    episode_steps: int = 1000  # about six flutter cycles near the ground
    speed_range: tuple[float, float] = (1.94, 2.04)
    height_range: tuple[float, float] = (0.45, 0.6)
    max_control_moment: float = 0.1
    # PPO (Stable-Baselines3 names)
    learning_rate: float = 6e-4  # with batch 512: 3e-4 left the 1M-step policy's closed-loop flutter speed near 3
    n_steps: int = 128  # per plate: 2048 samples per update, as 1024 x 2 before
    batch_size: int = 512  # 4 minibatches an epoch: half the optimiser steps of 256 (PPO at 5,000+ steps/s, not 4,100)
    n_epochs: int = 10
    gamma: float = 0.995
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    log_std_init: float = -1.0
    net_arch: tuple[int, ...] = (64, 64)
    # "resting": agents.policies.RestingPolicy (no moment at rest by construction); "mlp": SB3's MlpPolicy
    policy: str = "resting"
    normalize_observations: bool = False  # the resting policy needs the rest observation at 0
    eval_every: int = 50_000
    target_every: int = 20_000  # steps between target checks (agents.target), which stop training when met
    eval_episodes: int = 4
    env_kwargs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = ("total_timesteps", "n_envs", "num_threads", "episode_steps", "n_steps", "batch_size", "n_epochs",
                 "eval_every", "target_every")  # fmt: skip
        from flutter_env.envs.tiers import TIERS

        if self.task not in TIERS:
            raise ValueError(f"TrainConfig.task must be one of {list(TIERS)}, got {self.task!r}")
        if not (isinstance(self.history_length, int) and self.history_length >= 1):
            raise ValueError(f"TrainConfig.history_length must be a positive integer, got {self.history_length!r}")
        if self.policy not in ("resting", "mlp"):
            raise ValueError(f"TrainConfig.policy must be 'resting' or 'mlp', got {self.policy!r}")
        if self.policy == "resting" and self.normalize_observations:
            raise ValueError(
                "TrainConfig: the resting policy needs observations that are 0 at rest; "
                "set normalize_observations=False (the env's observations are already scaled)"
            )
        if self.vec not in ("batched", "subproc"):
            raise ValueError(f"TrainConfig.vec must be 'batched' or 'subproc', got {self.vec!r}")
        for name in names:
            if not (isinstance(getattr(self, name), int) and getattr(self, name) > 0):
                raise ValueError(f"TrainConfig.{name} must be a positive integer, got {getattr(self, name)!r}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"TrainConfig.gamma must lie in (0, 1], got {self.gamma!r}")

    @classmethod
    def for_task(cls, task: str, **changes) -> TrainConfig:
        """The defaults of a task. The harder tiers measure no plunge rate, with noise and delays:
        8 stacked frames (0.8 semichords) let the policy form rates and see its delayed moment
        act; they get 2M steps, and no early stop (the target is the ideal tier's)."""
        if task == "ideal":
            return cls(**changes)
        return cls(**{"task": task, "history_length": 8, "total_timesteps": 2_000_000, **changes})

    def env_arguments(self) -> dict:
        """Keyword arguments of PlateFlutterGroundEnv for training."""
        from flutter_env.envs.tiers import TIERS

        if self.task != "ideal":
            return TIERS[self.task].arguments(history_length=self.history_length, **self.env_kwargs)
        return {
            "speed_range": self.speed_range,
            "height_range": self.height_range,
            "max_control_moment": self.max_control_moment,
            "start": "lco",
            "history_length": self.history_length,
            **self.env_kwargs,
        }

    def ppo_arguments(self) -> dict:
        """Keyword arguments of Stable-Baselines3's ``PPO`` (all but the env, seed and logging)."""
        from agents.policies import RestingPolicy

        return {
            "policy": RestingPolicy if self.policy == "resting" else "MlpPolicy",
            "learning_rate": self.learning_rate,
            "n_steps": self.n_steps,
            "batch_size": self.batch_size,
            "n_epochs": self.n_epochs,
            "gamma": self.gamma,
            "gae_lambda": self.gae_lambda,
            "clip_range": self.clip_range,
            "ent_coef": self.ent_coef,
            "policy_kwargs": {
                "net_arch": list(self.net_arch),
                "log_std_init": self.log_std_init,
                # Adam's update of all parameters in one kernel: the same update, a fifth less
                # update time for this small network than a loop over its 13 tensors
                "optimizer_kwargs": {"fused": True},
            },
            "device": "cpu",
        }

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(dataclasses.asdict(self), indent=2))

    @classmethod
    def load(cls, path: Path) -> TrainConfig:
        data = json.loads(Path(path).read_text())
        data.setdefault("policy", "mlp")  # configs from before the resting policy trained SB3's MLP
        for key in ("speed_range", "height_range", "net_arch"):
            data[key] = tuple(data[key])
        return cls(**data)
