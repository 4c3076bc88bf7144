"""Train PPO to suppress the near-ground flutter of the plate, then evaluate it.

    python train.py                                  # defaults: about 20 minutes on 2 cores
    python train.py --total-timesteps 20000 --out runs/quick --no-evaluate

Writes ``model.zip``, ``vecnormalize.pkl`` (observation statistics) and ``config.json`` to
``--out``; evaluations and checkpoints as it goes; TensorBoard logs with ``--tensorboard``.
Then runs ``agents.evaluate`` on the trained policy and the baselines and prints the table.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

from agents.config import TrainConfig
from flutter_env import cli


def make_env(config: TrainConfig, rank: int, max_episode_steps: int):
    def build():
        import gymnasium as gym

        import flutter_env  # noqa: F401

        env = gym.make("PlateFlutterGround-v0", max_episode_steps=max_episode_steps, **config.env_arguments())
        env.reset(seed=config.seed + rank)
        return env

    return build


def train(config: TrainConfig, out: Path, tensorboard: bool = False, progress: bool = True) -> Path:
    """Train and save; return the output folder."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

    torch.set_num_threads(1)  # the cores belong to the environments; the MLP is small
    out.mkdir(parents=True, exist_ok=True)
    config.save(out / "config.json")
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
        "MlpPolicy",
        venv,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        policy_kwargs={"net_arch": list(config.net_arch), "log_std_init": config.log_std_init},
        seed=config.seed,
        device="cpu",
        verbose=0,
        tensorboard_log=str(out / "tensorboard") if tensorboard else None,
    )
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
    model.learn(total_timesteps=config.total_timesteps, callback=callbacks, progress_bar=progress)
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    venv.close()
    return out


def main(argv: list[str] | None = None) -> int:
    defaults = TrainConfig()
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--total-timesteps", type=cli.positive_int, default=defaults.total_timesteps)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument(
        "--n-envs",
        type=cli.positive_int,
        default=os.cpu_count() or 1,
        help="parallel environments (default: all cores)",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"))
    parser.add_argument("--tensorboard", action="store_true", help="write TensorBoard logs to OUT/tensorboard")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-evaluate", action="store_true", help="skip the evaluation after training")
    args = parser.parse_args(argv)
    if args.tensorboard:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            parser.error("--tensorboard needs the tensorboard package: pip install tensorboard")
    config = dataclasses.replace(defaults, total_timesteps=args.total_timesteps, seed=args.seed, n_envs=args.n_envs)
    out = train(config, args.out, tensorboard=args.tensorboard, progress=not args.no_progress)
    print(f"trained policy written to {out}")
    if not args.no_evaluate:
        from agents.evaluate import main as evaluate

        evaluate(["--policy", str(out)])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
