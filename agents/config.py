"""The training configuration: every hyperparameter of the main job (PPO) and of the other
algorithms in one place."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.policy_file import PolicyFile
from flutter_env.envs.checks import is_real

OUTPUTS = ("h", "h_rate", "theta", "theta_rate")  # PlateFlutterGround-v0's channels
ALGORITHMS = ("ppo", "residual_ppo", "phased_residual_ppo", "informed_ppo", "bc_ppo", "mpc_bc_ppo", "sac",
              "recurrent_ppo")  # fmt: skip
# the algorithms on a classical loop and the loop each reads (PolicyFile.residual's "base"): the
# residual ones correct it, informed_ppo reads its command and acts alone
RESIDUAL_ALGORITHMS = {"residual_ppo": "gain_scheduled_lqg", "phased_residual_ppo": "phased_lqg",
                       "informed_ppo": "gain_scheduled_lqg"}  # fmt: skip
# the algorithms cloned from a classical loop before PPO fine-tunes them, and the loop each clones
CLONING_ALGORITHMS = {"bc_ppo": "gain_scheduled_lqg", "mpc_bc_ppo": "gain_scheduled_mpc"}

__all__ = ["TrainConfig", "ALGORITHMS", "RESIDUAL_ALGORITHMS", "CLONING_ALGORITHMS"]


@dataclass(frozen=True)
class TrainConfig:
    """Training setup of ``train.py`` (saved beside the model as ``config.json``).

    ``task`` is a tier of :mod:`flutter_env.envs.tiers`; training draws from its envelope
    (:meth:`~flutter_env.envs.tiers.Tier.training_arguments`: the benchmark's train split), with
    its starts, actuator, sensors and turbulence. ``observations`` (default: the tier's channels
    and the measured operating point, the information every controller of the benchmark gets)
    and ``history_length`` set what the policy sees; :meth:`for_task` gives a tier's defaults.
    """

    task: str = "ideal"
    # "ppo": the policy acts alone; "residual_ppo": it corrects the tier's gain-scheduled LQG
    # (agents.residual), by at most residual_bound of full command; "phased_residual_ppo": the same
    # correction to the phased loop (agents.controllers.PhasedLQG: that LQG until the plate has
    # settled, then one designed with the score's control weight); "informed_ppo": it acts alone
    # at full authority (residual_bound 1), reading that LQG's command; "bc_ppo": it acts alone,
    # cloned from that LQG before PPO fine-tunes it (agents.imitation); "mpc_bc_ppo": the same,
    # cloned from the tier's rate-aware MPC (agents.mpc); "sac": Stable-Baselines3's
    # soft actor-critic (off-policy, a replay buffer), the policy acting alone; "recurrent_ppo":
    # sb3-contrib's RecurrentPPO, an LSTM policy (its memory in place of stacked frames)
    algo: str = "ppo"
    residual_bound: float = 0.5
    # bc_ppo and mpc_bc_ppo: the expert's play cloned (2,048 steps a plate: two episodes, recovery and regulation
    # twice), the passes over it, and the steps during which PPO then trains only the critic (the
    # 9 updates before they are played: enough for the value loss to settle from a random
    # critic); both count in total_timesteps
    demonstration_steps: int = 32_768
    cloning_epochs: int = 30
    critic_steps: int = 20_480
    # the env reward's form (flutter_env.envs.plate_flutter_ground.RewardWeights): "exp", exp(-c),
    # or "log", the benchmark's log scale of the same cost
    reward_form: str = "exp"
    history_length: int = 1  # observation frames stacked by the env (memory against partial observability)
    # domain randomisation: each training episode draws its hardware from
    # flutter_env.envs.actuation.TRAINING_HARDWARE (up to the test split's degraded actuator and
    # sensors), so that the degraded test cases lie inside what training sees
    randomise_hardware: bool = False
    # and its plate from flutter_env.envs.plate_range.TRAINING_PLATES (about the test split's other
    # plates), so that those cases too lie inside what training sees
    randomise_plate: bool = False
    observations: tuple[str, ...] | None = None  # None: the tier's channels and OPERATING_POINT

    total_timesteps: int = 1_000_000
    seed: int = 0
    n_envs: int = 16  # plates of the batched env: enough to keep 2 threads busy (benchmarks/bench_vector.py)
    num_threads: int = 2  # physics threads of the batched env (the cores of the machine it was tuned on)
    vec: str = "batched"  # "batched" (one process, SB3VecEnv) or "subproc" (SB3 SubprocVecEnv)
    episode_steps: int = 1000  # about six flutter cycles near the ground
    # PPO (Stable-Baselines3 names)
    learning_rate: float = 6e-4  # with batch 512: 3e-4 left the 1M-step policy's closed-loop flutter speed near 3
    # "constant", or "linear": from learning_rate down to 0 at the end of the budget (SB3's
    # LinearSchedule on its progress), so that late updates refine the policy in place of moving it
    learning_rate_schedule: str = "constant"
    n_steps: int = 128  # per plate: 2048 samples per update, as 1024 x 2 before
    batch_size: int = 512  # 4 minibatches an epoch: half the optimiser steps of 256, so PPO trains faster
    n_epochs: int = 10
    gamma: float = 0.995
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    log_std_init: float = -1.0
    net_arch: tuple[int, ...] = (64, 64)
    lstm_hidden_size: int = 64  # recurrent_ppo: the LSTM's cells (actor and critic each), as wide as the MLP
    # "resting": agents.policies.RestingPolicy (no moment at rest by construction); "mlp": SB3's MlpPolicy
    policy: str = "resting"
    normalize_observations: bool = False  # the resting policy needs the rest observation at 0
    # SAC (Stable-Baselines3 names; learning_rate, batch_size, gamma, net_arch, log_std_init and
    # policy are shared with PPO, and for_task gives SAC its own learning rate and batch): the
    # replay buffer holds the whole budget of the runs in docs/training, so nothing is forgotten;
    # one gradient step per step of the batched env (one per n_envs transitions): an update of
    # the actor and twin critics costs more than a step of the 16 plates, and more updates a step
    # would make SAC's runs many times longer than PPO's at the same env-step budget
    buffer_size: int = 1_000_000
    learning_starts: int = 10_000  # uniform-random actions first: ten episodes' worth of plates
    tau: float = 0.005
    gradient_steps: int = 1
    entropy_coefficient_init: float = 0.1  # SAC's automatic entropy tuning starts here ("auto_0.1")
    eval_every: int = 50_000
    target_every: int = 20_000  # steps between target checks (agents.target), which stop training when met
    # steps between runs of the tier's validation split (agents.selection): the best policy on it is
    # the one kept, and training stops once it succeeds on every fluttering case (stop_at_validation)
    validate_every: int = 100_000
    stop_at_validation: bool = True
    eval_episodes: int = 4
    env_kwargs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = ("total_timesteps", "n_envs", "num_threads", "episode_steps", "n_steps", "batch_size", "n_epochs",
                 "eval_every", "target_every", "validate_every", "demonstration_steps", "cloning_epochs",
                 "critic_steps", "buffer_size", "learning_starts", "gradient_steps", "lstm_hidden_size")  # fmt: skip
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
        if self.algo not in ALGORITHMS:
            raise ValueError(f"TrainConfig.algo must be one of {list(ALGORITHMS)}, got {self.algo!r}")
        if self.algo == "recurrent_ppo" and self.policy == "resting":
            raise ValueError("TrainConfig: recurrent_ppo has no resting LSTM policy; set policy='mlp' "
                             "(TrainConfig.for_task does)")  # fmt: skip
        for name in ("randomise_hardware", "randomise_plate"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"TrainConfig.{name} must be a bool, got {getattr(self, name)!r}")
        if self.learning_rate_schedule not in ("constant", "linear"):
            raise ValueError(
                f"TrainConfig.learning_rate_schedule must be 'constant' or 'linear', "
                f"got {self.learning_rate_schedule!r}"
            )
        if not (is_real(self.learning_rate) and self.learning_rate > 0):
            raise ValueError(f"TrainConfig.learning_rate must be a positive number, got {self.learning_rate!r}")
        if self.reward_form not in ("exp", "log"):
            raise ValueError(f"TrainConfig.reward_form must be 'exp' or 'log', got {self.reward_form!r}")
        if not 0 < self.residual_bound <= 2:
            raise ValueError(f"TrainConfig.residual_bound must lie in (0, 2], got {self.residual_bound!r}")
        if self.vec not in ("batched", "subproc"):
            raise ValueError(f"TrainConfig.vec must be 'batched' or 'subproc', got {self.vec!r}")
        for name in names:
            if not (isinstance(getattr(self, name), int) and getattr(self, name) > 0):
                raise ValueError(f"TrainConfig.{name} must be a positive integer, got {getattr(self, name)!r}")
        if self.algo in CLONING_ALGORITHMS and self.demonstration_steps + self.critic_steps >= self.total_timesteps:
            raise ValueError(
                f"TrainConfig: {self.algo}'s demonstrations ({self.demonstration_steps:,} steps) and critic warm-up "
                f"({self.critic_steps:,}) leave nothing of total_timesteps {self.total_timesteps:,} to fine-tune"
            )
        if not 0 < self.tau <= 1:
            raise ValueError(f"TrainConfig.tau must lie in (0, 1], got {self.tau!r}")
        if not self.entropy_coefficient_init > 0:
            raise ValueError(
                f"TrainConfig.entropy_coefficient_init must be positive, got {self.entropy_coefficient_init!r}"
            )
        if not 0 < self.gamma <= 1:
            raise ValueError(f"TrainConfig.gamma must lie in (0, 1], got {self.gamma!r}")

    @classmethod
    def for_task(cls, task: str, algo: str = "ppo", **changes) -> TrainConfig:
        """The defaults of a task and algorithm. The harder tiers measure no plunge rate, with
        noise and delays: 8 stacked frames (0.8 semichords) let the policy form rates and see its
        delayed moment act; they get 2M steps. A residual policy starts from the LQG's loop, so
        its exploration starts small (log-std -2: a correction of 0.07 of full command; -1 on the
        disturbed tier, where a higher loop gain pays); so does a policy cloned from the LQG."""
        base: dict[str, Any] = {"task": task, "algo": algo}
        if task != "ideal":
            base.update(history_length=8, total_timesteps=2_000_000)
        # a policy that starts from the LQG's loop starts exploring little, except the disturbed
        # tier's residual: in turbulence a higher loop gain pays (agents.headroom), by a little
        # reward a step, which a correction's noise of 0.07 of full command did not find in 500,000
        # steps and PPO's own 0.18 (log-std -1) does (docs/control.md)
        if algo in CLONING_ALGORITHMS or (
            algo in RESIDUAL_ALGORITHMS and algo != "informed_ppo" and task != "disturbed"
        ):
            base.update(log_std_init=-2.0)
        if algo == "recurrent_ppo":  # the LSTM is the memory: one frame, sb3-contrib's own policy
            base.update(history_length=1, policy="mlp")
        if algo == "sac":  # SB3's (and the SAC paper's) learning rate and batch
            base.update(learning_rate=3e-4, batch_size=256)
        if algo in RESIDUAL_ALGORITHMS:
            # the hard tier's LQG saturates most of its commands: a correction must reach past them;
            # a policy that only reads the loop has PPO's full authority
            base.update(residual_bound=1.0 if task == "hard" or algo == "informed_ppo" else 0.5)
        return cls(**{**base, **changes})

    @property
    def residual_base(self) -> str | None:
        """The loop a residual policy corrects, or an informed one reads (:data:`RESIDUAL_ALGORITHMS`),
        ``None`` for the others."""
        return RESIDUAL_ALGORITHMS.get(self.algo)

    @property
    def expert(self) -> str | None:
        """The loop an expert-guided policy is cloned from (:data:`CLONING_ALGORITHMS`), ``None``
        for the others."""
        return CLONING_ALGORITHMS.get(self.algo)

    @property
    def corrects(self) -> bool:
        """Whether the policy's action is added to its loop's command (False: it only reads it)."""
        return self.algo != "informed_ppo"

    @property
    def env_seed(self) -> int:
        """The seed of the training env's first plate (plate ``i`` is seeded with ``env_seed + i``):
        ``seed * n_envs``, so that no two training seeds share a plate's draws."""
        return self.seed * self.n_envs

    @property
    def observed(self) -> tuple[str, ...]:
        """The channels the policy observes."""
        if self.observations is not None:
            return tuple(self.observations)
        from flutter_env.envs.observer import OPERATING_POINT
        from flutter_env.envs.tiers import TIERS

        return tuple(TIERS[self.task].settings.get("observations", OUTPUTS)) + OPERATING_POINT

    def env_arguments(self) -> dict:
        """Keyword arguments of PlateFlutterGroundEnv for training: the tier's envelope."""
        from flutter_env.envs.actuation import TRAINING_HARDWARE
        from flutter_env.envs.plate_range import TRAINING_PLATES
        from flutter_env.envs.reward import RewardWeights
        from flutter_env.envs.tiers import TIERS

        return TIERS[self.task].training_arguments(
            history_length=self.history_length,
            observations=self.observed,
            reward_weights=RewardWeights(form=self.reward_form),
            **({"hardware_range": TRAINING_HARDWARE} if self.randomise_hardware else {}),
            **({"plate_range": TRAINING_PLATES} if self.randomise_plate else {}),
            **self.env_kwargs,
        )

    def rest_mask(self) -> list[float]:
        """1 on the operating-point channels of every frame, 0 elsewhere (:class:`RestingPolicy`)."""
        from flutter_env.envs.observer import OPERATING_POINT

        mask = [float(name in OPERATING_POINT) for name in self.observed] * self.history_length
        return mask + ([0.0] if self.residual_base else [])  # a residual policy reads its base's command

    def learning_rate_for_sb3(self) -> float | Callable[[float], float]:
        """``learning_rate``, or its schedule (a callable of SB3's remaining progress, 1 to 0)."""
        if self.learning_rate_schedule == "constant":
            return self.learning_rate
        from stable_baselines3.common.utils import LinearSchedule

        return LinearSchedule(self.learning_rate, 0.0, 1.0)

    def ppo_arguments(self) -> dict:
        """Keyword arguments of Stable-Baselines3's ``PPO`` (all but the env, seed and logging)."""
        from agents.policies import RestingPolicy

        recurrent = {"lstm_hidden_size": self.lstm_hidden_size} if self.algo == "recurrent_ppo" else {}
        return {
            "policy": RestingPolicy if self.policy == "resting" else "MlpLstmPolicy" if recurrent else "MlpPolicy",
            "learning_rate": self.learning_rate_for_sb3(),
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
                **({"rest_mask": self.rest_mask()} if self.policy == "resting" else {}),
                **recurrent,
            },
            "device": "cpu",
        }

    def sac_arguments(self) -> dict:
        """Keyword arguments of Stable-Baselines3's ``SAC`` (all but the env, seed and logging): the
        actor and both critics are tanh MLPs of ``net_arch``, the actor a resting one
        (:class:`~agents.policies.RestingSACPolicy`) unless ``policy="mlp"``."""
        import torch

        from agents.policies import RestingSACPolicy

        return {
            "policy": RestingSACPolicy if self.policy == "resting" else "MlpPolicy",
            "learning_rate": self.learning_rate_for_sb3(),
            "buffer_size": self.buffer_size,
            "learning_starts": self.learning_starts,
            "batch_size": self.batch_size,
            "tau": self.tau,
            "gamma": self.gamma,
            "train_freq": 1,
            "gradient_steps": self.gradient_steps,
            "ent_coef": f"auto_{self.entropy_coefficient_init}",
            "policy_kwargs": {
                "net_arch": list(self.net_arch),
                "activation_fn": torch.nn.Tanh,  # the policy file's MLP (agents.policy_file.MLPActor)
                "log_std_init": self.log_std_init,
                **({"rest_mask": self.rest_mask()} if self.policy == "resting" else {}),
            },
            "device": "cpu",
        }

    def policy_file(self, **training) -> PolicyFile:
        """The description of a policy trained with this configuration (``training``: more facts
        of the run, such as the steps it took)."""
        residual = (
            {"base": self.residual_base, "bound": self.residual_bound, **({} if self.corrects else {"corrects": False})}
            if self.residual_base
            else None
        )
        return PolicyFile(
            tier=self.task,
            algorithm=self.algo,
            observations=self.observed,
            history_length=self.history_length,
            resting=self.policy == "resting",
            layers=len(self.net_arch),
            residual=residual,
            squash="tanh" if self.algo == "sac" else "clip",
            lstm_hidden=self.lstm_hidden_size if self.algo == "recurrent_ppo" else None,
            training={**self.to_dict(), **training},
        )

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "observations": list(self.observed)}

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path: Path) -> TrainConfig:
        data = json.loads(Path(path).read_text())
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{path}: unknown settings {unknown} (a configuration of another version)")
        for key in ("net_arch", "observations"):
            if data.get(key) is not None:
                data[key] = tuple(data[key])
        return cls(**data)
