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

Then the batched vector env itself (random actions, the env's own Python around every step: the
scheduler overlaps it with the physics of other plates) with its scheduler and with the
``prange`` engine in its place (:class:`PrangeBatch`).

Every engine meets the same moments, and the plates' states after the last round (every
array) are compared with the scheduler's, bit for bit. Rates are plate-steps per second, medians
of ``--repeats`` rounds, each round timing one block of every engine in turn, so that a shared
machine's changing load affects them alike. ``--out``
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
from flutter_env.state import state_arrays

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


class PrangeBatch:
    """The batched env's engine as one ``prange`` call a step: ``SimulationBatch``'s ``step`` and
    ``close``, without its scheduler (the plates are finished in order once all are stepped)."""

    def __init__(self, size: int, num_threads: int) -> None:
        self.size, self.num_threads = size, num_threads
        self._status, self._iterations = np.zeros(size, dtype=np.int64), np.zeros(size, dtype=np.int64)
        self._lists: tuple | None = None
        self._stored: list[tuple] = []

    def _typed_lists(self, sims) -> tuple:
        now = [(sim.config, sim.dynamic_state, sim.work_area) for sim in sims]
        if self._lists is None:
            self._lists = _typed(sims)
        else:  # a reset or a grown wake replaces a plate's objects
            for i, (old, new) in enumerate(zip(self._stored, now)):
                for k in range(3):
                    if new[k] is not old[k]:
                        self._lists[k][i] = new[k]
        self._stored = now
        return self._lists

    def step(self, sims, controls, active=None, on_finish=None) -> list:
        import numba

        from flutter_env.simulation import SimulationError

        active = np.ones(self.size, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        moments = np.array([sim.begin_step(c) if on else 0.0 for sim, c, on in zip(sims, controls, active)])
        numba.set_num_threads(self.num_threads)
        step_prange(*self._typed_lists(sims), moments, active, self._status, self._iterations)
        errors: list = []
        for i, sim in enumerate(sims):
            error = None
            if active[i]:
                try:
                    sim.end_step(float(moments[i]), int(self._status[i]), int(self._iterations[i]))
                except SimulationError as err:
                    error = err
                if on_finish is not None:
                    on_finish(i, error)
            errors.append(error)
        return errors

    def close(self) -> None:
        pass


def measure_env(plates: int = 16, steps: int = 100, repeats: int = 7) -> dict:
    """Env steps per second of the batched vector env (random actions, episodes reset as they
    end) with its scheduler and with :class:`PrangeBatch`, alternating rounds; and whether the
    two give the same observations, bit for bit."""
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    envs = {}
    for name in ("scheduler", "prange"):
        vector = PlateFlutterGroundVectorEnv(num_envs=plates, num_threads=THREADS)
        if name == "prange":
            vector.batch = PrangeBatch(plates, THREADS)
        vector.reset(seed=0)
        vector.step(np.zeros((plates, 1), dtype=np.float32))  # compile, warm up
        envs[name] = vector
    rng = np.random.default_rng(1)
    rates: dict[str, list[float]] = {name: [] for name in envs}
    last: dict[str, np.ndarray] = {}
    for round_ in range(repeats):
        actions = rng.uniform(-1, 1, (steps, plates, 1)).astype(np.float32)
        for name, vector in envs.items():
            start = time.perf_counter()
            for action in actions:
                last[name] = vector.step(action)[0]
            rates[name].append(steps * plates / (time.perf_counter() - start))
        print(f"env round {round_ + 1}/{repeats}: " + ", ".join(f"{k} {v[-1]:,.0f}" for k, v in rates.items()))
    return {
        "env_steps_per_second": {name: statistics.median(values) for name, values in rates.items()},
        "env_same_observations": bool(np.array_equal(last["scheduler"], last["prange"])),
    }


def measure(plates: int = 16, steps: int = 100, repeats: int = 7) -> dict:
    """Plate-steps per second of each engine (median of ``repeats`` alternating rounds); an engine
    that cannot be built is reported with the reason."""
    engines, refused, plates_of = {}, {}, {}
    for name, make in ENGINES.items():
        _, sims = _plates(plates)  # each engine its own plates, from the same start
        try:
            step = make(sims)
            step(np.zeros(plates))  # compile, warm up
        except Exception as err:  # noqa: BLE001 (a numba typing error is the finding)
            refused[name] = f"{type(err).__name__}: {str(err).splitlines()[0][:300]}"
            continue
        engines[name], plates_of[name] = step, sims
    rng = np.random.default_rng(0)
    rates: dict[str, list[float]] = {name: [] for name in engines}
    for round_ in range(repeats):
        controls = rng.uniform(-0.1, 0.1, (steps, plates))  # the same moments for every engine
        for name, step in engines.items():
            start = time.perf_counter()
            for row in controls:
                step(row)
            rates[name].append(steps * plates / (time.perf_counter() - start))
        print(f"round {round_ + 1}/{repeats}: " + ", ".join(f"{k} {v[-1]:,.0f}" for k, v in rates.items()), flush=True)

    # the same start and moments: every engine must leave every plate in the same state, to the bit
    def arrays(sim) -> dict[str, np.ndarray]:
        return state_arrays(sim.dynamic_state)

    reference = [arrays(sim) for sim in plates_of["scheduler"]]
    same = {
        name: all(
            all(np.array_equal(mine[key], theirs[key]) for key in theirs)
            for theirs, mine in zip(reference, (arrays(sim) for sim in sims))
        )
        for name, sims in plates_of.items()
    }
    return {
        "plates": plates,
        "threads": THREADS,
        "steps": steps,
        "repeats": repeats,
        "plate_steps_per_second": {name: statistics.median(values) for name, values in rates.items()},
        "refused": refused,
        "same_trajectories": same,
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
    result.update(measure_env(args.plates, args.steps, args.repeats))
    reference = result["plate_steps_per_second"].get("scheduler")
    for name, rate in result["plate_steps_per_second"].items():
        ratio = f" ({rate / reference:.2f} x the scheduler)" if reference else ""
        print(f"{name:>12s}: {rate:,.0f} plate-steps/s{ratio}")
    for name, why in result["refused"].items():
        print(f"{name:>12s}: not built: {why}")
    print("trajectories equal to the scheduler's, bit for bit: " + ", ".join(
        f"{name} {'yes' if same else 'NO'}" for name, same in result["same_trajectories"].items()))  # fmt: skip
    env = result["env_steps_per_second"]
    print(
        f"batched vector env: scheduler {env['scheduler']:,.0f} env steps/s, prange {env['prange']:,.0f} "
        f"({env['prange'] / env['scheduler']:.2f} x); the same observations: {result['env_same_observations']}"
    )
    print(f"({result['cores']} cores, load average {result['load']:.1f})")
    if args.out:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
