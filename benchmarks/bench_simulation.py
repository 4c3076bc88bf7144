"""Speed and far-wake accuracy of ``Simulation.step`` (prints figures; not a test).

    python benchmarks/bench_simulation.py                 # speed table (1 min 27 s, 2 cores)
    python benchmarks/bench_simulation.py --accuracy      # + far-wake treatments vs the uncut wake (15 min, 2 cores)

Speed: steps per second of ``Simulation.step`` in a developed near-ground LCO (H = 0.5,
V = 1.95) or far from the ground (V = 2.15), medians of repeated timed blocks measured side by
side in one run, with the ratio to the default settings (turbulence on against off, too), and
the corrector's iterates per step, without control or under a random moment every step, with the
quasi-Newton corrector and with the plain one.
Accuracy: the critical speed from the small-amplitude damping and the LCO pitch amplitude at
V = V_c + 0.05, for each far-wake treatment against the uncut free wake (same protocol).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from joblib import delayed

from flutter_env import Flow, InitialState, Simulation, SolverSettings, WakeSettings
from flutter_env.analysis import lco_amplitude, zero_crossing
from flutter_env.cli import signed_percent
from flutter_env.clusters import run_all
from flutter_env.params import Turbulence
from flutter_env.stability import growth_rate_at

# Moment coefficients drawn uniformly from +-this every step: about the spread of an exploring
# PPO policy's moments (std 0.37 of the 0.1 limit), which restart the corrector off its guess.
RANDOM_CONTROL = 0.05


def stepper(flow: Flow, wake: WakeSettings, solver: SolverSettings, random_control: bool, warmup: int = 3000):
    """A developed simulation's timed block: ``block(steps)`` returns its seconds and corrector iterates."""
    sim = Simulation(flow=flow, wake=wake, solver=solver, record_history=False)
    sim.run(warmup)
    rng = np.random.default_rng(0)

    def block(steps: int) -> tuple[float, int]:
        controls = rng.uniform(-RANDOM_CONTROL, RANDOM_CONTROL, steps) * random_control
        iterations = 0
        start = time.perf_counter()
        for u in controls:
            sim.step(u)
            iterations += sim.last_iterations
        return time.perf_counter() - start, iterations

    return block


def speed_table(repeats: int = 7) -> str:
    """Markdown: steps per second near the ground and far from it (medians of ``repeats`` rounds),
    the ratio to the default and the corrector iterates per step."""
    turbulence = Turbulence(0.02, scale_length=4.0)
    plain = SolverSettings(acceleration=False)
    default = (WakeSettings(), SolverSettings())
    cases = [
        ("default (N_el = 20, free 4 c, moving to 32 c in free air, coarsened)", 20, *default, None, False),
        (f"default, random control +-{RANDOM_CONTROL} every step", 20, *default, None, True),
        ("plain corrector iteration", 20, WakeSettings(), plain, None, False),
        (f"plain corrector iteration, random control +-{RANDOM_CONTROL}", 20, WakeSettings(), plain, None, True),
        ("von Karman turbulence, 2 %, L = 4 c", 20, *default, turbulence, False),
        ("N_el = 10", 10, *default, None, False),
        ("N_el = 40", 40, *default, None, False),
        ("free wake 2 c", 20, WakeSettings(free_length=2.0), SolverSettings(), None, False),
        ("free wake 8 c", 20, WakeSettings(free_length=8.0), SolverSettings(), None, False),
        ("free wake 4 c, frozen behind it", 20, WakeSettings(moving_length=None), SolverSettings(), None, False),
        ("no coarsening, cut at 40 c", 20, WakeSettings(length=40.0, coarsening=0.0), SolverSettings(), None, False),
        ("uncut free wake (after 3000 steps)", 20, WakeSettings(free_length=None), SolverSettings(), None, False),
    ]
    blocks, sizes = [], []
    for _, n, wake, solver, gust, random_control in cases:
        near = Flow(reduced_speed=1.95, height=0.5, n_elements=n, gust=gust)
        far = Flow(reduced_speed=2.15, n_elements=n, initial=InitialState(theta=0.2), gust=gust)
        blocks += [stepper(flow, wake, solver, random_control) for flow in (near, far)]
        sizes += [100 if wake.free_length is None else 1000] * 2  # the uncut wake grows as it is timed
    # rounds, each timing one block of every case in turn: a shared machine's changing load
    # affects every case alike
    times = [[] for _ in blocks]
    iterations = [0] * len(blocks)
    for _ in range(repeats):
        for i, (block, size) in enumerate(zip(blocks, sizes)):
            seconds, count = block(size)
            times[i].append(seconds)
            iterations[i] += count
    rates = [size / float(np.median(t)) for size, t in zip(sizes, times)]
    per_step = [count / (size * repeats) for size, count in zip(sizes, iterations)]
    lines = [
        "| case | steps/s, H = 0.5 LCO (V = 1.95) | steps/s, no ground (V = 2.15) | ratio to default "
        "| corrector iterates per step |",
        "|---|---|---|---|---|",
    ]
    for k, (label, *_) in enumerate(cases):
        ground, free_air = rates[2 * k], rates[2 * k + 1]
        ratios = " / ".join(f"{r:.2f}" if r >= 0.1 else f"{r:.3f}" for r in (ground / rates[0], free_air / rates[1]))
        iterates = f"{per_step[2 * k]:.2f} / {per_step[2 * k + 1]:.2f}"
        lines.append(f"| {label} | {ground:,.0f} | {free_air:,.0f} | {ratios} | {iterates} |")
    return "\n".join(lines)


def lco_pitch_amplitude(v: float, height: float | None, wake: WakeSettings, steps: int = 8000) -> float:
    sim = Simulation(flow=Flow(reduced_speed=v, height=height, initial=InitialState(theta=0.2)), wake=wake)
    return lco_amplitude(sim.run(steps).theta)[0]


def accuracy_table() -> str:
    """Markdown: V_c and the LCO pitch amplitude of each far-wake treatment against the uncut
    free wake (the same protocol for every treatment; the uncut runs take most of its 15 minutes)."""
    frozen = {"moving_length": None}  # the wake frozen right behind its free part (before the moving wake)
    treatments = [
        ("**default**: free 4 c, moving to 32 c, coarsened, 2000 c", WakeSettings()),
        ("free 2 c, moving to 32 c", WakeSettings(free_length=2.0)),
        ("free 8 c, moving to 32 c", WakeSettings(free_length=8.0)),
        ("free 4 c, moving to 24 c", WakeSettings(moving_length=24.0)),
        ("free 4 c, moving to 48 c", WakeSettings(moving_length=48.0)),
        ("free 4 c, moving to 32 c, refreshed every step", WakeSettings(moving_refresh=1)),
        ("free 4 c, frozen behind it", WakeSettings(**frozen)),
        ("free 8 c, frozen behind it", WakeSettings(free_length=8.0, **frozen)),
        ("free 12 c, frozen behind it", WakeSettings(free_length=12.0, **frozen)),
        ("free 16 c, frozen behind it", WakeSettings(free_length=16.0, **frozen)),
        ("free 4 c, not coarsened (2000 c)", WakeSettings(coarsening=0.0)),
        ("free 4 c, frozen, cut at 44 c (residual beyond)", WakeSettings(length=44.0, coarsening=0.0, **frozen)),
    ]
    reference = WakeSettings(free_length=None)
    speeds = {None: [2.06, 2.08, 2.10, 2.12], 0.5: [1.88, 1.90, 1.92]}
    wakes = {None: reference, **dict(treatments)}
    # every growth-rate run, then every LCO run, as parallel jobs: the uncut ones dominate
    rate_jobs = [(h, name, v) for h, grid in speeds.items() for name in wakes for v in grid]
    rates = run_all(
        [delayed(growth_rate_at)(v, h, wake=wakes[name]) for h, name, v in rate_jobs], desc="far-wake growth rates"
    )
    v_c = {}
    for h, grid in speeds.items():
        for name in wakes:
            own = [r for (hh, nn, _), r in zip(rate_jobs, rates) if hh == h and nn == name]
            v_c[h, name] = zero_crossing(np.array(grid), np.array(own)).V_c
    lco_jobs = [(h, name) for h in speeds for name in wakes]
    lcos = [delayed(lco_pitch_amplitude)(v_c[h, None] + 0.05, h, wakes[name]) for h, name in lco_jobs]
    amplitudes = dict(zip(lco_jobs, run_all(lcos, desc="far-wake LCOs")))
    found = {key: (v_c[key], amplitudes[key]) for key in lco_jobs}
    (v_far, a_far), (v_near, a_near) = found[None, None], found[0.5, None]
    lines = [
        f"| treatment | V_c, no ground | V_c, H = 0.5 | LCO, no ground (V = {v_far + 0.05:.4f}) "
        f"| LCO, H = 0.5 (V = {v_near + 0.05:.4f}) |",
        "|---|---|---|---|---|",
        f"| uncut free wake | {v_far:.5f} | {v_near:.5f} | {a_far:.5f} | {a_near:.5f} |",
    ]
    for name, _ in treatments:
        cells = []
        for height in speeds:
            speed, _ = found[height, name]
            cells.append(signed_percent(speed / found[height, None][0] - 1, 4))
        for height in speeds:
            _, amplitude = found[height, name]
            cells.append(signed_percent(amplitude / found[height, None][1] - 1, 2))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--accuracy", action="store_true", help="also compare far-wake treatments with the uncut wake")
    args = parser.parse_args(argv)
    print("Simulation.step speed (medians of 7 rounds of blocks of 1000 steps, after 3000 steps of development)\n")
    print(speed_table())
    if args.accuracy:
        print("\nFar-wake treatment against the uncut free wake (N_el = 20)\n")
        print(accuracy_table())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
