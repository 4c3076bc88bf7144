"""Training throughput of PPO on Stable-Baselines3 (train.py) and on Ray RLlib (agents.rllib), side
by side on this machine: env steps per second of training end to end (sampling and updates).

    pip install -e ".[distributed]"
    python benchmarks/bench_rllib.py [--repeats 5] [--task ideal] [--out docs/figures/rllib_throughput.json]

Every case trains on the tier's training envelope with train.py's observations (its LCO starts
computed first, as train.py does) and PPO settings (2048 samples an update, minibatch 512, 10
epochs). SB3 is train.py's PPO on its batched env of 16 plates; RLlib runs with 2 env runners of
1 plate each, with 2 runners of 8 batched plates each (the id's vector entry point), and sampling
in the driver on 16 batched plates. Each round trains every case for one block of 4 updates in
turn (SB3's ``learn``, RLlib's iterations), after one block of warm-up each, so that a shared
machine's changing load affects all alike; the rates are the medians of ``--repeats`` rounds.
Ray gets 8 logical CPUs so that every case's runners stay up between their rounds (only one case
runs at a time).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

UPDATES = 4  # PPO updates of 2048 samples in one timed block: a few seconds of training
RLLIB_CASES = {  # name -> (env runners, plates per runner)
    "RLlib PPO, 2 env runners x 1 plate": (2, 1),
    "RLlib PPO, 2 env runners x 8 batched plates": (2, 8),
    "RLlib PPO, in the driver, 16 batched plates": (0, 16),
}


def sb3_case(task: str):
    """train.py's PPO on its batched env; returns a function that trains one block, giving its steps."""
    import torch

    from agents.config import TrainConfig
    from train import make_model

    torch.set_num_threads(1)  # as train.py: the cores belong to the environments
    config = TrainConfig.for_task(task)  # seed 0
    model = make_model(config)
    block = UPDATES * config.n_steps * config.n_envs

    def train() -> int:
        model.learn(total_timesteps=block, reset_num_timesteps=False)
        return block

    return train


def rllib_case(task: str, runners: int, plates: int):
    """agents.rllib's PPO; returns a function that trains one block of iterations, giving the steps trained."""
    from agents.config import TrainConfig
    from agents.rllib import build

    config = TrainConfig.for_task(task)
    env_config = {**config.env_arguments(), "max_episode_steps": config.episode_steps}
    algo = build(task, env_runners=runners, envs_per_runner=plates, env_config=env_config, rest_mask=config.rest_mask())

    from agents.rllib import sampled_steps

    counted = [0]  # the lifetime count at the end of the last block

    def train() -> int:
        for _ in range(UPDATES):
            result = algo.train()
        # remote runners' counts may trail by an iteration: block after block, the lag cancels
        steps, counted[0] = sampled_steps(result) - counted[0], sampled_steps(result)
        return steps

    return train


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, help="timed rounds (default 5)")
    parser.add_argument("--task", default="ideal", help="the tier trained on (default: ideal, the main job's)")
    parser.add_argument("--out", type=Path, help="also write the figures as JSON here")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats {args.repeats}: must be at least 1")
    import logging
    import warnings

    import ray

    from agents.config import TrainConfig
    from flutter_env.envs.tiers import warm_starts

    warnings.filterwarnings("ignore", category=DeprecationWarning)
    print(f"bench_rllib.py: the {args.task} tier's starts, then Ray and the cases' warm-up", flush=True)
    warm_starts(TrainConfig.for_task(args.task).env_arguments())
    ray.init(num_cpus=8, log_to_driver=False, include_dashboard=False, logging_level=logging.ERROR)
    try:
        cases = {"SB3 PPO (train.py), 16 batched plates": sb3_case(args.task)}
        cases.update({name: rllib_case(args.task, *shape) for name, shape in RLLIB_CASES.items()})
        for train in cases.values():  # compilation, runner start-up, the first episodes' resets
            train()
        rates: dict[str, list[float]] = {name: [] for name in cases}
        load = []
        for round_ in range(1, args.repeats + 1):
            for name, train in cases.items():
                began = time.perf_counter()
                steps = train()
                rates[name].append(steps / (time.perf_counter() - began))
            load.append(os.getloadavg()[0])
            print(f"round {round_}/{args.repeats}: " + ", ".join(f"{r[-1]:,.0f}" for r in rates.values())
                  + " steps/s", flush=True)  # fmt: skip
    finally:
        ray.shutdown()
    medians = {name: statistics.median(r) for name, r in rates.items()}
    reference = next(iter(medians.values()))
    print(f"\nPPO training throughput on the {args.task} tier, median of {args.repeats} rounds "
          f"({os.cpu_count()} cores, load average {statistics.mean(load):.1f}):")  # fmt: skip
    for name, rate in medians.items():
        print(f"  {name:48s} {rate:8,.0f} steps/s  {rate / reference:5.2f} x SB3")
    if args.out:
        record = {"date": time.strftime("%Y-%m-%d"), "cores": os.cpu_count(), "load": statistics.mean(load),
                  "task": args.task, "repeats": args.repeats, "steps_per_second": medians}  # fmt: skip
        args.out.write_text(json.dumps(record, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
