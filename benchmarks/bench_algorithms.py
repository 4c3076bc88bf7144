"""Training throughput of each algorithm of ``train.py --algo``: env steps per second, end to end
(collection and updates), on the batched vector env with train.py's settings (prints figures).

    python benchmarks/bench_algorithms.py [--task disturbed] [--repeats 5] [--out FILE.json]

Each algorithm is train.py's model (``TrainConfig.for_task(task, algo)``: its policy, network,
hyperparameters, 16 plates on 2 threads), warmed up (compiled, SAC's replay buffer past its
random start, expert-guided PPO's clone skipped: its fine-tuning is what runs most of a budget),
then timed on blocks of 4,096 env steps. Rates are medians of ``--repeats`` rounds, each round
timing one block of every algorithm in turn, so that a shared machine's changing load affects
them alike; ratios are to PPO's rate in the same rounds.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # train.py sits at the repository root

BLOCK = 4096  # env steps a block: two of PPO's updates (2,048 samples each)


def algorithm_block(algo: str, task: str):
    """A model of ``algo`` on ``task``'s training env, warmed up; returns ``run()``, which trains
    one block and returns the env steps it took."""
    from agents.config import TrainConfig
    from train import controller_factory, make_model

    config = TrainConfig.for_task(task, algo)
    if algo == "sac":  # its random start is not what a run spends its time on
        config = dataclasses.replace(config, learning_starts=BLOCK)
    _, schedule, regulation = controller_factory(config)
    model = make_model(config, schedule, regulation=regulation)
    model.learn(total_timesteps=BLOCK)  # warm-up: compile, caches, SAC's first updates

    def run() -> int:
        before = model.num_timesteps
        model.learn(total_timesteps=BLOCK, reset_num_timesteps=False)
        return model.num_timesteps - before

    return run


def algorithm_rates(task: str = "disturbed", repeats: int = 5) -> dict[str, float]:
    """Env steps/s of every algorithm of ``train.py``, medians of ``repeats`` interleaved rounds."""
    import torch

    from agents.config import ALGORITHMS, TrainConfig
    from flutter_env.envs.tiers import warm_starts

    torch.set_num_threads(1)  # as train.py: the cores belong to the environments
    warm_starts(TrainConfig.for_task(task).env_arguments())
    blocks = {algo: algorithm_block(algo, task) for algo in ALGORITHMS}
    rates: dict[str, list[float]] = {algo: [] for algo in ALGORITHMS}
    for k in range(repeats):
        for algo, run in blocks.items():
            start = time.perf_counter()
            steps = run()
            rates[algo].append(steps / (time.perf_counter() - start))
        print(f"round {k + 1}/{repeats} done", file=sys.stderr, flush=True)
    return {algo: float(np.median(values)) for algo, values in rates.items()}


def main(argv: list[str] | None = None) -> int:
    from flutter_env import cli
    from flutter_env.envs.tiers import TIERS

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=list(TIERS), default="disturbed", help="the tier (default disturbed)")
    parser.add_argument("--repeats", type=cli.positive_int, default=5, help="rounds (default 5)")
    parser.add_argument("--out", type=Path, help="also write the rates as JSON here")
    args = parser.parse_args(argv)
    print(f"cores: {os.cpu_count()}; {args.task} tier, 16 plates on 2 threads; medians of {args.repeats} rounds "
          f"of {BLOCK:,} env steps")  # fmt: skip
    load = os.getloadavg()[0]  # before the measurement, which loads the machine itself
    rates = algorithm_rates(args.task, args.repeats)
    width = max(map(len, rates))
    for algo, rate in rates.items():
        print(f"{algo:{width}s} {rate:8,.0f} env steps/s  {rate / rates['ppo']:5.2f} x PPO")
    if args.out is not None:
        record = {"task": args.task, "repeats": args.repeats, "cores": os.cpu_count(), "load": load,
                  "date": time.strftime("%Y-%m-%d"), "steps_per_second": rates}  # fmt: skip
        args.out.write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
