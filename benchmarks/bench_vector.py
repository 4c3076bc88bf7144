"""Training throughput: env steps per second of the single env, SB3's SubprocVecEnv and the batched
vector env, and SB3 PPO's end-to-end rate (collection + update) on each (prints figures).

    python benchmarks/bench_vector.py [--repeats 5] [--plates 1 2 8 16 32] [--batch-size 256]

Every case steps plates from the developed near-ground LCO (V = 1.95, H = 0.5, cached first)
with random actions; rates are medians of ``--repeats`` timed blocks, all cases in one run so
that a shared machine's load affects them alike. PPO is train.py's (``TrainConfig``: the resting
policy, its network and hyperparameters) with 2048 samples per update whatever the number of
environments; ``--batch-size`` changes its minibatch (larger ones run faster but learn less per
sample: see the note in docs/validation.md).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

DEFAULT_PLATES = (1, 2, 8, 16, 32)


def _median_rate(run, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        count = run()
        rates.append(count / (time.perf_counter() - start))
    return float(np.median(rates))


def single_env_rate(repeats: int, steps: int = 600) -> float:
    from flutter_env.envs import PlateFlutterGroundEnv

    env = PlateFlutterGroundEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run() -> int:
        for _ in range(steps):
            *_, terminated, _, _ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
            if terminated:
                env.reset()
        return steps

    return _median_rate(run, repeats)


def sb3_rate(venv, repeats: int, steps: int) -> float:
    rng = np.random.default_rng(0)
    venv.seed(0)
    venv.reset()

    def run() -> int:
        for _ in range(steps):
            venv.step(rng.uniform(-1, 1, (venv.num_envs, 1)).astype(np.float32))
        return steps * venv.num_envs

    return _median_rate(run, repeats)


def subproc(n_envs: int = 2):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    return make_vec_env("flutter_env:PlateFlutterGround-v0", n_envs=n_envs, vec_env_cls=SubprocVecEnv)


def batched(plates: int, threads: int):
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv, SB3VecEnv

    return SB3VecEnv(PlateFlutterGroundVectorEnv(num_envs=plates, num_threads=threads))


def ppo_rate(venv, repeats: int, batch_size: int | None = None) -> float:
    import dataclasses

    import torch
    from stable_baselines3 import PPO

    from agents.config import TrainConfig

    torch.set_num_threads(1)  # as train.py: the cores belong to the environments
    config = TrainConfig()
    config = dataclasses.replace(
        config,
        n_steps=max(config.n_steps * config.n_envs // venv.num_envs, 16),  # 2048 samples per update
        batch_size=batch_size or config.batch_size,
    )
    model = PPO(env=venv, seed=0, **config.ppo_arguments())
    model.learn(total_timesteps=config.n_steps * venv.num_envs)  # warm-up: compile, caches

    def run() -> int:
        before = model.num_timesteps
        model.learn(total_timesteps=2 * config.n_steps * venv.num_envs, reset_num_timesteps=False)
        return model.num_timesteps - before

    return _median_rate(run, repeats)


def throughput_rows(
    repeats: int = 5, plates: tuple[int, ...] = DEFAULT_PLATES, ppo: bool = True, batch_size: int | None = None
):
    """Yield ``(case, env steps/s, PPO steps/s or None)`` for every case, as each is measured."""
    from flutter_env.envs import PlateFlutterGroundEnv

    PlateFlutterGroundEnv().reset(seed=0)  # the LCO start, computed and cached once
    cores = os.cpu_count() or 1
    cases: list[tuple[str, object]] = [("single env (one process)", None), ("SB3 SubprocVecEnv, 2 workers", subproc)]
    for threads in sorted({1, min(2, cores)}):
        for n in plates:
            cases.append((f"batched, {n} plates, {threads} thread{'s' if threads > 1 else ''}", (n, threads)))
    for label, make in cases:
        if make is None:
            from stable_baselines3.common.env_util import make_vec_env

            env_rate = single_env_rate(repeats)
            venv = make_vec_env("flutter_env:PlateFlutterGround-v0", 1) if ppo else None
        else:
            venv = make() if callable(make) else batched(*make)
            env_rate = sb3_rate(venv, repeats, steps=max(1200 // venv.num_envs, 40))
        ppo_value = ppo_rate(venv, repeats, batch_size) if ppo else None
        if venv is not None:
            venv.close()
        yield label, env_rate, ppo_value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--plates", type=int, nargs="+", default=list(DEFAULT_PLATES))
    parser.add_argument("--no-ppo", action="store_true", help="env rates only")
    parser.add_argument("--batch-size", type=int, help="PPO minibatch (default: train.py's)")
    args = parser.parse_args(argv)
    if args.repeats < 1 or any(p < 1 for p in args.plates) or (args.batch_size is not None and args.batch_size < 2):
        parser.error("--repeats and --plates must be positive, --batch-size at least 2")
    print(f"cores: {os.cpu_count()}; medians of {args.repeats} blocks; random actions from the H = 0.5, V = 1.95 LCO")
    print(f"{'case':34s} {'env steps/s':>12s} {'PPO steps/s':>12s}")
    for label, env_rate, ppo in throughput_rows(args.repeats, tuple(args.plates), not args.no_ppo, args.batch_size):
        ppo_text = "-" if ppo is None else f"{ppo:,.0f}"
        print(f"{label:34s} {env_rate:12,.0f} {ppo_text:>12s}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
