"""The batch engine against its simpler alternatives, side by side (prints figures).

    python benchmarks/bench_batch_engines.py [--plates 16] [--steps 100] [--repeats 7] [--out FILE]

Each engine advances the same ``--plates`` plates (the ideal tier's env, reset with seed 0, the
developed near-ground LCO start) by ``--steps`` steps of small random moments, with the
simulations' own bookkeeping around every compiled step (``Simulation.begin_step`` / ``end_step``,
as the batched env does), on 2 threads:

- **scheduler**: :class:`flutter_env.batch.SimulationBatch` (lock-free chunk claiming, workers
  that poll between steps, the calling thread finishing chunks while others compute);
- **thread pool**: a ``concurrent.futures.ThreadPoolExecutor`` of 2 threads, each step the two
  halves of the plates in one compiled, GIL-free call each (:func:`flutter_env.batch.step_batch`),
  then every plate finished in order;
- **prange**: one compiled call a step whose loop over plates is numba's ``prange``
  (``parallel=True``), if numba compiles it for the state's typed containers.

Rates are plate-steps per second, medians of ``--repeats`` rounds, each round timing one block of
every engine in turn, so that a shared machine's changing load affects them alike. ``--out``
writes the figures as JSON (``docs/design.md`` quotes them).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from numba import njit, prange, typeof
from numba.typed import List

from flutter_env import coupled

THREADS = 2  # the engines are compared where the batched env trains: 2 physics threads


def _plates(n: int):
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    vector = PlateFlutterGroundVectorEnv(num_envs=n)
    vector.reset(seed=0)
    return vector, [env.sim for env in vector.envs]


def _typed(sims) -> tuple:
    """Typed Lists of the plates' configurations, states and work areas (what the kernels take)."""
    items = [(sim.config, sim.dynamic_state, sim.work_area) for sim in sims]
    lists = tuple(List.empty_list(typeof(item)) for item in items[0])
    for triple in items:
        for values, item in zip(lists, triple):
            values.append(item)
    return lists


@njit(parallel=True)
def step_prange(configs, states, works, controls, active, status, iterations) -> None:
    """Every active plate one step, the plates shared among numba's threads."""
    for i in prange(len(configs)):
        if active[i]:
            status[i], iterations[i] = coupled.step(configs[i], states[i], works[i], controls[i], np.bool_(False))


def scheduler_engine(sims) -> Callable[[np.ndarray], None]:
    from flutter_env.batch import SimulationBatch

    batch = SimulationBatch(len(sims), num_threads=THREADS)

    def step(controls: np.ndarray) -> None:
        if any(batch.step(sims, controls)):
            raise RuntimeError("a plate failed")

    return step


def _kernel_engine(sims, advance: Callable) -> Callable[[np.ndarray], None]:
    """An engine around a compiled step of the typed Lists: ``advance(lists, moments, status,
    iterations)`` steps every plate once; the simulations' bookkeeping is done here. The Lists
    are built once: these plates never reset and the steps are too few for a wake to grow."""
    lists = _typed(sims)
    n = len(sims)
    status, iterations = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)

    def step(controls: np.ndarray) -> None:
        moments = np.array([sim.begin_step(c) for sim, c in zip(sims, controls.tolist())])
        advance(lists, moments, status, iterations)
        for i, sim in enumerate(sims):
            sim.end_step(float(moments[i]), int(status[i]), int(iterations[i]))

    return step


def pool_engine(sims) -> Callable[[np.ndarray], None]:
    from flutter_env.batch import step_batch

    n = len(sims)
    active = np.ones(n, dtype=np.bool_)
    pool = ThreadPoolExecutor(THREADS)
    bounds = np.linspace(0, n, THREADS + 1).round().astype(int)
    kernel = None

    def advance(lists, moments, status, iterations) -> None:
        nonlocal kernel
        if kernel is None:
            kernel = coupled.compiled(step_batch, *lists, moments, active, status, iterations, 0, n)
        jobs = [
            pool.submit(kernel, *lists, moments, active, status, iterations, int(a), int(b))
            for a, b in zip(bounds[:-1], bounds[1:])
        ]
        for job in jobs:
            job.result()

    return _kernel_engine(sims, advance)


def prange_engine(sims) -> Callable[[np.ndarray], None]:
    import numba

    numba.set_num_threads(THREADS)
    active = np.ones(len(sims), dtype=np.bool_)

    def advance(lists, moments, status, iterations) -> None:
        step_prange(*lists, moments, active, status, iterations)

    return _kernel_engine(sims, advance)


ENGINES = {"scheduler": scheduler_engine, "thread pool": pool_engine, "prange": prange_engine}


def measure(plates: int = 16, steps: int = 100, repeats: int = 7) -> dict:
    """Plate-steps per second of each engine (median of ``repeats`` alternating rounds); an engine
    that cannot be built is reported with the reason."""
    engines, refused = {}, {}
    for name, make in ENGINES.items():
        _, sims = _plates(plates)  # each engine its own plates, from the same start
        try:
            step = make(sims)
            step(np.zeros(plates))  # compile, warm up
        except Exception as err:  # noqa: BLE001 (a numba typing error is the finding)
            refused[name] = f"{type(err).__name__}: {str(err).splitlines()[0][:300]}"
            continue
        engines[name] = step
    rng = np.random.default_rng(0)
    rates: dict[str, list[float]] = {name: [] for name in engines}
    for round_ in range(repeats):
        for name, step in engines.items():
            controls = rng.uniform(-0.1, 0.1, (steps, plates))
            start = time.perf_counter()
            for row in controls:
                step(row)
            rates[name].append(steps * plates / (time.perf_counter() - start))
        print(f"round {round_ + 1}/{repeats}: " + ", ".join(f"{k} {v[-1]:,.0f}" for k, v in rates.items()), flush=True)
    return {
        "plates": plates,
        "threads": THREADS,
        "steps": steps,
        "repeats": repeats,
        "plate_steps_per_second": {name: statistics.median(values) for name, values in rates.items()},
        "refused": refused,
        "date": time.strftime("%Y-%m-%d"),
        "cores": os.cpu_count(),
        "load": os.getloadavg()[0],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python benchmarks/bench_batch_engines.py", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--plates", type=int, default=16, help="plates stepped together (default 16, as train.py)")
    parser.add_argument("--steps", type=int, default=100, help="steps of one block (default 100)")
    parser.add_argument("--repeats", type=int, default=7, help="rounds; the rates are their medians (default 7)")
    parser.add_argument("--out", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if min(args.plates, args.steps, args.repeats) < 1:
        parser.error("--plates, --steps and --repeats must be positive")
    result = measure(args.plates, args.steps, args.repeats)
    reference = result["plate_steps_per_second"].get("scheduler")
    for name, rate in result["plate_steps_per_second"].items():
        ratio = f" ({rate / reference:.2f} x the scheduler)" if reference else ""
        print(f"{name:>12s}: {rate:,.0f} plate-steps/s{ratio}")
    for name, why in result["refused"].items():
        print(f"{name:>12s}: not built: {why}")
    print(f"({result['cores']} cores, load average {result['load']:.1f})")
    if args.out:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
