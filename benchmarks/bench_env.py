"""Speed of PlateFlutterGround-v0 against the bare simulation (prints figures; not a test).

    python benchmarks/bench_env.py

1. Overhead: ``env.step`` against ``Simulation.step`` on identical states (the env's simulation
   restored into a bare one), zero action, alternating blocks of 200 steps; medians of 15 blocks.
2. ``gymnasium.utils.performance.benchmark_step`` (random actions, which also cost the sampler's
   time and more corrector iterations per step) from a disturbance and from an LCO start.
3. The first LCO reset (computing and caching the cycle) and a cached one.
4. ``render()`` in ``rgb_array`` mode (640 x 240): median time of a frame over 100 steps of an
   LCO episode, near the ground, with turbulence and in free air; and a 150-step episode recorded
   by Gymnasium's ``RecordVideo`` (needs moviepy, in the ``video`` extra), encoding included.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from gymnasium.utils.performance import benchmark_step

from flutter_env import Flow, Simulation
from flutter_env.envs import PlateFlutterGroundEnv
from flutter_env.params import Turbulence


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


def frame_time(frames: int = 100, **kwargs) -> float:
    """Median seconds of one ``rgb_array`` frame, rendered after each step of an LCO episode."""
    env = PlateFlutterGroundEnv(render_mode="rgb_array", **kwargs)
    env.reset(seed=0)
    env.render()  # the first frame also draws the background
    times = []
    for _ in range(frames):
        env.step(env.action_space.sample())
        start = time.perf_counter()
        env.render()
        times.append(time.perf_counter() - start)
    env.close()
    return float(np.median(times))


def video_time(steps: int = 150) -> float | None:
    """Seconds to record a ``steps``-step episode with ``RecordVideo`` (``None`` without moviepy)."""
    try:
        import moviepy  # noqa: F401
    except ImportError:
        return None
    import gymnasium as gym
    from gymnasium.wrappers import RecordVideo

    folder = Path(tempfile.mkdtemp(prefix="flutter-env-video-")) / "videos"
    start = time.perf_counter()
    env = RecordVideo(
        gym.make("flutter_env:PlateFlutterGround-v0", render_mode="rgb_array", max_episode_steps=steps),
        folder,
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args(argv)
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
    print("\n== render (rgb_array, 640 x 240), median of 100 frames ==")
    for label, kwargs in (
        ("H = 0.5", {}),
        ("H = 0.5, turbulence", {"gust": Turbulence(0.02, scale_length=4.0)}),
        ("no ground", {"height": None, "reduced_speed": 2.15}),
    ):
        seconds = frame_time(**kwargs)
        print(f"{label:22s} {seconds * 1e3:5.1f} ms a frame   {1 / seconds:5.0f} frames/s")
    seconds = video_time()
    print("RecordVideo, 150 steps: " + ("moviepy not installed" if seconds is None else f"{seconds:.1f} s"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
