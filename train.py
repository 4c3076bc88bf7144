"""Train PPO to suppress the near-ground flutter of the plate, then evaluate it.

    python train.py                                  # until the target is met (see README for times)
    python train.py --total-timesteps 20000 --out runs/quick --no-evaluate
    python train.py --task realistic --out runs/realistic   # a harder tier (flutter_env.envs.tiers)

Writes ``model.zip``, ``vecnormalize.pkl`` (observation statistics) and ``config.json`` to
``--out``; evaluations and checkpoints as it goes; TensorBoard logs with ``--tensorboard``.
Progress: a live bar in a terminal, a line every 30 s when the output goes to a file (``nohup``,
batch jobs), and the same lines with the target checks in ``OUT/train.log``.
Then runs ``agents.evaluate`` on the trained policy and the baselines, prints the table and writes
the results to ``OUT/evaluation``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

from agents.config import TrainConfig
from flutter_env import cli


def make_env(config: TrainConfig, rank: int, max_episode_steps: int):
    def build():
        import gymnasium as gym

        import flutter_env  # noqa: F401
        from flutter_env.envs.tiers import TIERS

        env = gym.make(TIERS[config.task].id, max_episode_steps=max_episode_steps, **config.env_arguments())
        env.reset(seed=config.seed + rank)
        return env

    return build


def train(
    config: TrainConfig, out: Path, tensorboard: bool = False, progress: bool = True, stop_at_target: bool = True
) -> tuple[Path, float | None, int | None]:
    """Train and save; return the output folder and the wall time (s) and steps at which the
    policy first met the target (``agents.target``; ``None`` if it did not). With
    ``stop_at_target`` training ends there."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

    from agents.progress import ProgressCallback
    from agents.target import TargetCallback

    torch.set_num_threads(1)  # the cores belong to the environments; the MLP is small
    out.mkdir(parents=True, exist_ok=True)
    config.save(out / "config.json")
    log_file = out / "train.log"
    from flutter_env.envs.tiers import warm_starts

    warm_starts(config.env_arguments(), log_file=log_file if progress else None)  # in parallel, not per reset

    def log(line: str) -> None:  # the target checks, on stdout and in the log
        print(line, flush=True)
        with log_file.open("a") as handle:
            handle.write(time.strftime("%Y-%m-%d %H:%M:%S ") + line + "\n")

    if config.vec == "batched":  # every plate's physics in one process, on config.num_threads threads
        from flutter_env.envs.vector import PlateFlutterGroundVectorEnv, SB3VecEnv

        plates = PlateFlutterGroundVectorEnv(
            num_envs=config.n_envs,
            num_threads=config.num_threads,
            max_episode_steps=config.episode_steps,
            **config.env_arguments(),
        )
        venv = SB3VecEnv(plates)
    else:
        env_fns = [make_env(config, i, config.episode_steps) for i in range(config.n_envs)]
        venv = SubprocVecEnv(env_fns) if config.n_envs > 1 else DummyVecEnv(env_fns)
    venv = VecMonitor(venv)
    venv = VecNormalize(venv, norm_obs=config.normalize_observations, norm_reward=False, gamma=config.gamma)
    # wrapped like the training env, so that its normalisation statistics can be synchronised
    eval_env = VecNormalize(
        VecMonitor(DummyVecEnv([make_env(config, 1000, config.episode_steps)])),
        norm_obs=config.normalize_observations,
        norm_reward=False,
        training=False,
    )
    model = PPO(
        env=venv,
        seed=config.seed,
        verbose=0,
        tensorboard_log=str(out / "tensorboard") if tensorboard else None,
        **config.ppo_arguments(),
    )
    if not tensorboard:  # SB3's own default logger would leave an empty folder in the temp dir at every run
        from stable_baselines3.common.logger import Logger

        model.set_logger(Logger(folder=None, output_formats=[]))
    every = max(config.eval_every // config.n_envs, 1)
    callbacks = [
        EvalCallback(
            eval_env,
            n_eval_episodes=config.eval_episodes,
            eval_freq=every,
            best_model_save_path=None,
            log_path=str(out / "eval"),
            deterministic=True,
        ),
        CheckpointCallback(save_freq=every, save_path=str(out / "checkpoints"), save_vecnormalize=True),
    ]
    target = None
    if config.task == "ideal" and not config.normalize_observations:  # the target is a cell of the ideal tier
        target = TargetCallback(config.target_every, config.policy_file(), stop=stop_at_target, log=log)
        callbacks.append(target)
    if progress:
        callbacks.append(ProgressCallback(config.total_timesteps, log_file=log_file))
    began = time.perf_counter()
    model.learn(total_timesteps=config.total_timesteps, callback=callbacks)
    seconds = time.perf_counter() - began
    model.save(out / "model.zip")  # SB3's own archive, to resume training (pickles: load only your own)
    venv.save(str(out / "vecnormalize.pkl"))
    venv.close()
    export(model, venv, config, out, env_steps=int(model.num_timesteps), wall_seconds=round(seconds, 1))
    return out, None if target is None else target.met_at, None if target is None else target.met_steps


def export(model, venv, config: TrainConfig, out: Path, **training) -> Path:
    """Write the trained actor as the project's safe policy files (``policy.json`` and
    ``policy.safetensors``, :mod:`agents.policy_file`), which the benchmark loads."""
    from agents.policy_file import actor_from_sb3, save_policy

    spec = config.policy_file(**training)
    if config.normalize_observations:
        rms = venv.obs_rms
        normalisation = {"mean": rms.mean.tolist(), "var": rms.var.tolist(), "epsilon": float(venv.epsilon),
                         "clip": float(venv.clip_obs)}  # fmt: skip
        spec = dataclasses.replace(spec, normalisation=normalisation)
    return save_policy(out, spec, actor_from_sb3(model.policy, spec))


def main(argv: list[str] | None = None) -> int:
    from flutter_env.envs.tiers import TIERS

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=list(TIERS), default="ideal",
                        help="the tier to train on (default: ideal, PlateFlutterGround-v0)")  # fmt: skip
    known, _ = parser.parse_known_args(argv)
    defaults = TrainConfig.for_task(known.task)
    parser.add_argument(
        "--total-timesteps",
        type=cli.positive_int,
        help="train this long (default: up to 1,000,000 steps on the ideal tier, stopping once the target is "
        "met; 2,000,000 on the others)",
    )
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--vec", choices=("batched", "subproc"), default=defaults.vec,
                        help="batched: one process, the physics on --threads threads (default); subproc: SB3's "
                        "SubprocVecEnv, a process per environment")  # fmt: skip
    parser.add_argument("--n-envs", type=cli.positive_int, help="environments (default: 16 batched, the cores subproc)")
    parser.add_argument("--threads", type=cli.positive_int, default=min(defaults.num_threads, os.cpu_count() or 1),
                        help="physics threads of the batched env (default: 2, at most the cores)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"))
    parser.add_argument("--tensorboard", action="store_true", help="write TensorBoard logs to OUT/tensorboard")
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress (default: a bar in a terminal, a line every 30 s elsewhere, and OUT/train.log)",
    )
    parser.add_argument("--no-evaluate", action="store_true", help="skip the evaluation after training")
    args = parser.parse_args(argv)
    if args.tensorboard:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            parser.error("--tensorboard needs the tensorboard package: pip install tensorboard")
    if args.threads > (os.cpu_count() or 1):
        parser.error(f"--threads {args.threads}: this machine has {os.cpu_count()} cores")
    cli.output_folder(parser, args.out)
    n_envs = args.n_envs or (defaults.n_envs if args.vec == "batched" else os.cpu_count() or 1)
    config = dataclasses.replace(
        defaults,
        total_timesteps=args.total_timesteps or defaults.total_timesteps,
        seed=args.seed,
        n_envs=n_envs,
        vec=args.vec,
        num_threads=args.threads,
        n_steps=max(defaults.n_steps * defaults.n_envs // n_envs, 16),  # the same 2048 samples per update
    )
    out, met_at, met_steps = train(
        config, args.out, tensorboard=args.tensorboard, progress=not args.no_progress,
        stop_at_target=args.total_timesteps is None,
    )  # fmt: skip
    if config.task != "ideal":
        print(f"trained policy written to {out}")
    elif met_at is None:
        print(f"trained policy written to {out}; the target was not met")
    else:
        print(f"trained policy written to {out}; target met after {met_at:.0f} s ({met_steps:,} steps)")
    if not args.no_evaluate:
        from agents.evaluate import main as evaluate

        evaluate(["--tiers", config.task, "--policy", str(out), "--out", str(out / "evaluation")])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
