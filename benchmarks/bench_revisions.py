"""Speed of ``Simulation.step`` and of the batched vector env in two source trees, or the time
they take to compile, measured side by side (prints figures).

    python benchmarks/bench_revisions.py OLD_TREE [NEW_TREE] [--rounds 7] [--compile]

Each tree is a checkout of this repository (``git worktree add /tmp/old main`` makes one;
``NEW_TREE`` defaults to this one). Every round runs each tree once, in alternating order, in a
fresh subprocess that imports that tree's ``flutter_env``, compiles, warms up 3000 steps and
times blocks of 1000 steps in a developed near-ground LCO (V = 1.95, H = 0.5) and far from the
ground (V = 2.15), then blocks of 75 steps of the batched vector env (16 plates, 2 threads, random
actions, from its default LCO starts). The table gives the medians over rounds and the ratio
new/old, so a shared, noisy machine affects both alike.

With ``--compile`` each run starts from an empty numba cache of its own and times, in seconds,
what a first use compiles: the first step of a simulation near the ground (its construction
included), the first of a prescribed-motion one, and the first of the batched vector env
(16 plates, 2 threads); the LCO starts come from the user's cache as usual.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

_PROBE = r"""
import json, os, time
import numpy as np
from flutter_env import Flow, InitialState, Simulation
out = {}
for name, flow in (("ground", Flow(reduced_speed=1.95, height=0.5)),
                   ("far", Flow(reduced_speed=2.15, initial=InitialState(theta=0.2)))):
    sim = Simulation(flow=flow, record_history=False)
    sim.run(3000)
    times = []
    for _ in range(5):
        start = time.perf_counter()
        sim.run(1000)
        times.append(time.perf_counter() - start)
    out[name] = 1000 / float(np.median(times))
from flutter_env.envs.vector import PlateFlutterGroundVectorEnv
vec = PlateFlutterGroundVectorEnv(num_envs=16, num_threads=min(2, os.cpu_count() or 1))
vec.reset(seed=0)
rng = np.random.default_rng(0)
for _ in range(50):
    vec.step(rng.uniform(-1, 1, (16, 1)))
times = []
for _ in range(5):
    start = time.perf_counter()
    for _ in range(75):
        vec.step(rng.uniform(-1, 1, (16, 1)))
    times.append(time.perf_counter() - start)
out["batched"] = 16 * 75 / float(np.median(times))
vec.close()
print(json.dumps(out))
"""


_COMPILE_PROBE = r"""
import json, os, time
import numpy as np
from flutter_env import Flow, Simulation, harmonic_motion
out = {}
start = time.perf_counter()
Simulation(flow=Flow(reduced_speed=1.95, height=0.5)).step()
out["step"] = time.perf_counter() - start
start = time.perf_counter()
Simulation(flow=Flow(reduced_speed=1.95, height=0.5), motion=harmonic_motion(0.3, pitch=0.05)).step()
out["prescribed"] = time.perf_counter() - start
from flutter_env.envs.vector import PlateFlutterGroundVectorEnv
vec = PlateFlutterGroundVectorEnv(num_envs=16, num_threads=min(2, os.cpu_count() or 1))
vec.reset(seed=0)
start = time.perf_counter()
vec.step(np.zeros((16, 1)))
out["batched"] = time.perf_counter() - start
vec.close()
print(json.dumps(out))
"""
CASES = {False: ("ground", "far", "batched"), True: ("step", "prescribed", "batched")}


def measure(tree: Path, compile_time: bool = False) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cold = tempfile.TemporaryDirectory(prefix="numba-cold-") if compile_time else contextlib.nullcontext()
    with cold as cache:
        if compile_time:
            env["NUMBA_CACHE_DIR"] = cache
        result = subprocess.run(
            [sys.executable, "-c", _COMPILE_PROBE if compile_time else _PROBE],
            env=env, cwd=tree, capture_output=True, text=True, check=True,
        )  # fmt: skip
    return json.loads(result.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("old", type=Path, help="source tree of the reference revision")
    parser.add_argument("new", type=Path, nargs="?", default=Path(__file__).resolve().parents[1])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--compile", action="store_true", help="time a first use's compilation instead")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    for tree in (args.old, args.new):
        if not (tree / "flutter_env" / "__init__.py").exists():
            parser.error(f"{tree} holds no flutter_env package")
    results: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    for k in range(args.rounds):
        order = ("old", "new") if k % 2 == 0 else ("new", "old")
        for which in order:
            results[which].append(measure(getattr(args, which), args.compile))
        print(f"round {k + 1}/{args.rounds} done", file=sys.stderr, flush=True)
    if args.compile:
        print(f"seconds to compile a first use, median of {args.rounds} alternating rounds (empty caches)")
    else:
        print(f"steps/s, median of {args.rounds} alternating rounds (each a median of 5 blocks)")
    print(f"{'case':10s} {'old':>10s} {'new':>10s} {'new/old':>8s}")
    digits = 1 if args.compile else 0
    for case in CASES[args.compile]:
        old = float(np.median([r[case] for r in results["old"]]))
        new = float(np.median([r[case] for r in results["new"]]))
        print(f"{case:10s} {old:10,.{digits}f} {new:10,.{digits}f} {new / old:8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
