"""Speed of PlateFlutterGround-v0 against the bare simulation (prints figures; not a test).

    python benchmarks/bench_env.py

1. Overhead: ``env.step`` against ``Simulation.step`` on identical states (the env's simulation
   restored into a bare one), zero action, alternating blocks of 200 steps; medians of 15 blocks.
2. ``gymnasium.utils.performance.benchmark_step`` (random actions, which also cost the sampler's
   time and more corrector iterations per step) from a disturbance and from an LCO start.
3. The first LCO reset (computing and caching the cycle) and a cached one.
"""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np
from gymnasium.utils.performance import benchmark_step

from flutter_env import Flow, Simulation
from flutter_env.envs import PlateFlutterGroundEnv


def overhead(env: PlateFlutterGroundEnv, blocks: int = 15, block: int = 200) -> tuple[float, float]:
    sim = Simulation(
        flow=Flow(reduced_speed=env.sim.flow.reduced_speed, height=env.sim.flow.height), record_history=False
    )
    sim.restore(env.sim.snapshot())
    action = np.zeros(1, dtype=np.float32)
    env_times, sim_times = [], []
    for _ in range(blocks):
        start = time.perf_counter()
        for _ in range(block):
            env.step(action)
        env_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        for _ in range(block):
            sim.step(0.0)
        sim_times.append(time.perf_counter() - start)
    return block / float(np.median(env_times)), block / float(np.median(sim_times))


def main() -> None:
    os.environ["FLUTTER_ENV_CACHE"] = tempfile.mkdtemp(prefix="flutter-env-bench-")
    env = PlateFlutterGroundEnv(start="lco")
    start = time.perf_counter()
    env.reset(seed=0)
    first = time.perf_counter() - start
    start = time.perf_counter()
    env.reset(seed=1)
    cached = time.perf_counter() - start
    env_rate, sim_rate = overhead(env)
    print("== env overhead over Simulation.step (identical states, zero action, H = 0.5, V = 1.95, LCO) ==")
    print(f"env {env_rate:,.0f} steps/s   simulation {sim_rate:,.0f} steps/s   overhead {sim_rate / env_rate - 1:.1%}")
    print("\n== gymnasium benchmark_step (random actions), 3 s each ==")
    for label, start_mode in (("disturbance start", "disturbance"), ("LCO start", "lco")):
        rate = benchmark_step(PlateFlutterGroundEnv(start=start_mode), target_duration=3, seed=0)
        print(f"{label:20s} {rate:,.0f} steps/s")
    print("\n== LCO reset ==")
    print(f"first (computes the cycle): {first:.3f} s   cached: {cached * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
