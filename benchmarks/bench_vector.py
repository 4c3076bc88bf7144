"""Training throughput: env steps per second of the single env, SB3's SubprocVecEnv and the batched
vector env, and SB3 PPO's end-to-end rate (collection + update) on each (prints figures).

    python benchmarks/bench_vector.py [--repeats 5] [--plates 1 2 8 16 32]

Every case steps plates from the developed near-ground LCO (V = 1.95, H = 0.5, cached first)
with random actions; rates are medians of ``--repeats`` timed blocks, all cases in one run so
that a shared machine's load affects them alike. PPO uses train.py's settings but for the
number of environments (n_steps x n_envs = 2048 samples per update).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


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


def ppo_rate(venv, repeats: int) -> float:
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    n_steps = max(2048 // venv.num_envs, 16)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=256, n_epochs=10, seed=0, device="cpu")
    model.learn(total_timesteps=n_steps * venv.num_envs)  # warm-up: compile, caches

    def run() -> int:
        before = model.num_timesteps
        model.learn(total_timesteps=2 * n_steps * venv.num_envs, reset_num_timesteps=False)
        return model.num_timesteps - before

    return _median_rate(run, repeats)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--plates", type=int, nargs="+", default=[1, 2, 8, 16, 32])
    parser.add_argument("--no-ppo", action="store_true", help="env rates only")
    args = parser.parse_args(argv)
    if args.repeats < 1 or any(p < 1 for p in args.plates):
        parser.error("--repeats and --plates must be positive")
    from flutter_env.envs import PlateFlutterGroundEnv

    PlateFlutterGroundEnv().reset(seed=0)  # the LCO start, computed and cached once
    cores = os.cpu_count() or 1
    print(f"cores: {cores}; medians of {args.repeats} blocks; random actions from the H = 0.5, V = 1.95 LCO")
    print(f"{'case':34s} {'env steps/s':>12s} {'PPO steps/s':>12s}")
    rows = [("single env (one process)", None)]
    rows.append(("SB3 SubprocVecEnv, 2 workers", subproc))
    for threads in sorted({1, min(2, cores)}):
        for plates in args.plates:
            rows.append((f"batched, {plates:2d} plates, {threads} thread(s)", (plates, threads)))
    for label, make in rows:
        if make is None:
            env_rate = single_env_rate(args.repeats)
            from stable_baselines3.common.env_util import make_vec_env

            ppo = None if args.no_ppo else ppo_rate(make_vec_env("flutter_env:PlateFlutterGround-v0", 1), args.repeats)
        else:
            factory = make if callable(make) else (lambda p=make: batched(*p))
            venv = factory()
            env_rate = sb3_rate(venv, args.repeats, steps=max(1200 // venv.num_envs, 40))
            ppo = None if args.no_ppo else ppo_rate(venv, args.repeats)
            venv.close()
        ppo_text = "-" if ppo is None else f"{ppo:,.0f}"
        print(f"{label:34s} {env_rate:12,.0f} {ppo_text:>12s}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
