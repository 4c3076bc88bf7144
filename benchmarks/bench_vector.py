"""Training throughput: env steps per second of the single env, SB3's SubprocVecEnv and the batched
vector env, and SB3 PPO's end-to-end rate (collection + update) on each (prints figures), beside
the rate of the physics alone of 16 plates on 1 and 2 threads (what the machine's cores allow).

    python benchmarks/bench_vector.py [--repeats 5] [--plates 1 2 8 16 32] [--batch-size 256]

Every case steps plates from the developed near-ground LCO (V = 1.95, H = 0.5, cached first)
with random actions; rates are medians of ``--repeats`` rounds, each round timing one block of
every case in turn, so that a shared machine's changing load affects all cases alike. PPO is
train.py's (``TrainConfig``: the resting policy, its network and hyperparameters) with 2048
samples per update whatever the number of environments; ``--batch-size`` changes its minibatch
(larger ones run faster but learn less per sample).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

DEFAULT_PLATES = (1, 2, 8, 16, 32)


def _timed(run) -> float:
    """Rate of one block: ``run()`` returns the steps it took."""
    start = time.perf_counter()
    count = run()
    return count / (time.perf_counter() - start)


def single_env_block(steps: int = 600):
    """A block of steps of one env in this process (random actions)."""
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

    return run


def sb3_block(venv, steps: int):
    """A block of steps of an SB3 ``VecEnv`` (random actions)."""
    rng = np.random.default_rng(0)
    venv.seed(0)
    venv.reset()

    def run() -> int:
        for _ in range(steps):
            venv.step(rng.uniform(-1, 1, (venv.num_envs, 1)).astype(np.float32))
        return steps * venv.num_envs

    return run


def subproc(n_envs: int = 2):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    return make_vec_env("flutter_env:PlateFlutterGround-v0", n_envs=n_envs, vec_env_cls=SubprocVecEnv)


def batched(plates: int, threads: int):
    from flutter_env.envs.sb3 import SB3VecEnv
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    return SB3VecEnv(PlateFlutterGroundVectorEnv(num_envs=plates, num_threads=threads))


def kernel_blocks(plates: int = 16, steps: int = 40):
    """Blocks of the physics alone of ``plates`` plates (the compiled steps, no Python between
    them): ``(one, two)``, all plates on one thread, and the two halves on two threads at once.
    Their ratio is what this machine's cores allow the batched env on 2 threads (a second core
    shared with other work gives less than 2x)."""
    from concurrent.futures import ThreadPoolExecutor

    from flutter_env import coupled
    from flutter_env.batch import step_batch
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    vector = PlateFlutterGroundVectorEnv(num_envs=plates)
    vector.reset(seed=0)
    sims = [env.sim for env in vector.envs]
    lists = vector.batch.typed_lists(sims)  # the typed Lists the batch steps
    status, iterations = np.zeros(plates, dtype=np.int64), np.zeros(plates, dtype=np.int64)
    active = np.ones(plates, dtype=np.bool_)
    kernel = coupled.compiled(step_batch, *lists, np.zeros(plates), active, status, iterations, 0, plates)
    rng = np.random.default_rng(0)
    pool = ThreadPoolExecutor(2)

    def advance(controls: np.ndarray, start: int, stop: int) -> None:
        for row in controls:
            kernel(*lists, row, active, status, iterations, start, stop)

    def checked() -> int:
        # stepped without the simulations' bookkeeping: nothing may fail, no wake may fill up
        full = [sim.wake_size >= sim.dynamic_state.wake.x.shape[0] - 1 for sim in sims]
        if status.any() or any(full):
            raise RuntimeError("kernel_blocks: a plate failed or its wake filled; use fewer steps")
        return steps * plates

    def one() -> int:
        advance(rng.uniform(-0.1, 0.1, (steps, plates)), 0, plates)
        return checked()

    def two() -> int:
        controls = rng.uniform(-0.1, 0.1, (steps, plates))
        halves = [pool.submit(advance, controls, 0, plates // 2), pool.submit(advance, controls, plates // 2, plates)]
        for half in halves:
            half.result()
        return checked()

    return one, two


def ppo_block(venv, batch_size: int | None = None):
    """A block of PPO training (two updates of 2048 samples) on ``venv``, after a warm-up."""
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

    return run


def throughput_rows(
    repeats: int = 5, plates: tuple[int, ...] = DEFAULT_PLATES, ppo: bool = True, batch_size: int | None = None
) -> list[tuple[str, float, float | None]]:
    """``(case, env steps/s, PPO steps/s or None)`` for every case: medians of ``repeats``
    rounds, each round timing one block of every case in turn, so that a change of the machine's
    load affects all cases alike."""
    from stable_baselines3.common.env_util import make_vec_env

    from flutter_env.envs import PlateFlutterGroundEnv

    PlateFlutterGroundEnv().reset(seed=0)  # the LCO start, computed and cached once
    cores = os.cpu_count() or 1
    labels = ["single env (one process)", "SB3 SubprocVecEnv, 2 workers"]
    venvs = [make_vec_env("flutter_env:PlateFlutterGround-v0", 1), subproc()]
    for threads in sorted({1, min(2, cores)}):
        for n in plates:
            count = f"{n} plate{'s' if n > 1 else ''}"
            labels.append(f"batched, {count}, {threads} thread{'s' if threads > 1 else ''}")
            venvs.append(batched(n, threads))
    env_blocks = [single_env_block()] + [sb3_block(v, max(1200 // v.num_envs, 40)) for v in venvs[1:]]
    ceiling = ["physics alone, 16 plates, 1 thread"]
    if cores >= 2:  # what the cores allow: the same physics without the Python around it
        env_blocks += kernel_blocks()
        ceiling.append("physics alone, 16 plates, 2 threads")
    else:
        env_blocks.append(kernel_blocks()[0])
    env_rates = _rounds(env_blocks, repeats, "env steps")
    ppo_rates = _rounds([ppo_block(v, batch_size) for v in venvs], repeats, "PPO") if ppo else [None] * len(venvs)
    for venv in venvs:
        venv.close()
    return list(zip(labels + ceiling, env_rates, ppo_rates + [None] * len(ceiling)))


def _rounds(blocks: list, repeats: int, what: str) -> list[float]:
    for block in blocks:  # warm-up
        block()
    rates = []
    for k in range(repeats):
        rates.append([_timed(block) for block in blocks])
        print(f"{what}: round {k + 1}/{repeats} done", file=sys.stderr, flush=True)
    return [float(np.median(column)) for column in zip(*rates)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--plates", type=int, nargs="+", default=list(DEFAULT_PLATES))
    parser.add_argument("--no-ppo", action="store_true", help="env rates only")
    parser.add_argument("--batch-size", type=int, help="PPO minibatch (default: train.py's)")
    args = parser.parse_args(argv)
    if args.repeats < 1 or any(p < 1 for p in args.plates) or (args.batch_size is not None and args.batch_size < 2):
        parser.error("--repeats and --plates must be positive, --batch-size at least 2")
    print(f"cores: {os.cpu_count()}; medians of {args.repeats} rounds; random actions from the H = 0.5, V = 1.95 LCO")
    print(f"{'case':34s} {'env steps/s':>12s} {'PPO steps/s':>12s}")
    for label, env_rate, ppo in throughput_rows(args.repeats, tuple(args.plates), not args.no_ppo, args.batch_size):
        ppo_text = "-" if ppo is None else f"{ppo:,.0f}"
        print(f"{label:34s} {env_rate:12,.0f} {ppo_text:>12s}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
