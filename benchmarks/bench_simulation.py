"""Speed and far-wake accuracy of ``Simulation.step`` (prints figures; not a test).

    python benchmarks/bench_simulation.py                 # speed table (about a minute)
    python benchmarks/bench_simulation.py --accuracy      # + far-wake treatments vs the uncut free wake (about 40 min)

Speed: steps per second of ``Simulation.step`` in a developed near-ground LCO (H = 0.5,
V = 1.95) or far from the ground (V = 2.15), medians of repeated timed blocks measured side by
side in one run, with the ratio to the default settings (turbulence on against off, too).
Accuracy: the critical speed from the small-amplitude damping and the LCO pitch amplitude at
V = V_c + 0.05, for each far-wake treatment against the uncut free wake (same protocol).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flutter_env import Flow, InitialState, Simulation, WakeSettings
from flutter_env.analysis import lco_amplitude
from flutter_env.params import Turbulence
from flutter_env.stability import critical_speed_from_damping


def steps_per_second(flow: Flow, wake: WakeSettings, warmup: int = 3000, block: int = 1000, repeats: int = 7) -> float:
    sim = Simulation(flow=flow, wake=wake, record_history=False)
    sim.run(warmup)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        sim.run(block)
        times.append(time.perf_counter() - start)
    return block / float(np.median(times))


def speed_table() -> None:
    print("== Simulation.step speed (median of 7 blocks of 1000 steps, after 3000 steps) ==")
    turbulence = Turbulence(0.02, scale_length=4.0)
    cases = [
        ("default (N=20, free 4 c, coarsened)", 20, WakeSettings(), None),
        ("von Karman turbulence, 2 %, L = 4 c", 20, WakeSettings(), turbulence),
        ("N=10", 10, WakeSettings(), None),
        ("N=40", 40, WakeSettings(), None),
        ("free wake 2 chords", 20, WakeSettings(free_length=2.0), None),
        ("free wake 8 chords", 20, WakeSettings(free_length=8.0), None),
        ("no coarsening, 40-chord wake", 20, WakeSettings(length=40.0, coarsening=0.0), None),
        ("uncut free wake (after 3000 steps)", 20, WakeSettings(free_length=None), None),
    ]
    print(f"{'case':40s} {'ground H=0.5':>14s} {'no ground':>12s}   ratio to default (ground, no ground)")
    base = None
    for label, n, wake, gust in cases:
        blocks = dict(block=200, repeats=3) if wake.free_length is None else {}
        ground = steps_per_second(Flow(reduced_speed=1.95, height=0.5, n_elements=n, gust=gust), wake, **blocks)
        far_flow = Flow(reduced_speed=2.15, n_elements=n, initial=InitialState(theta=0.2), gust=gust)
        far = steps_per_second(far_flow, wake, **blocks)
        base = base or (ground, far)
        print(f"{label:40s} {ground:14,.0f} {far:12,.0f}   {ground / base[0]:6.2f} {far / base[1]:6.2f}")


def lco_pitch_amplitude(v: float, height: float | None, wake: WakeSettings, steps: int = 8000) -> float:
    sim = Simulation(flow=Flow(reduced_speed=v, height=height, initial=InitialState(theta=0.2)), wake=wake)
    return lco_amplitude(sim.run(steps).theta)[0]


def accuracy_table() -> None:
    from tqdm.auto import tqdm

    print("\n== far-wake treatment vs the uncut free wake (N = 20) ==")
    treatments = [
        ("default (free 4 c, coarsened, 2000 c)", WakeSettings()),
        ("free 2 c, coarsened", WakeSettings(free_length=2.0)),
        ("free 4 c, no coarsening, 2000 c", WakeSettings(coarsening=0.0)),
        ("free 4 c, truncated at 44 c", WakeSettings(length=44.0, coarsening=0.0)),
    ]
    reference = WakeSettings(free_length=None)
    for height, speeds in ((None, [2.06, 2.08, 2.10, 2.12]), (0.5, [1.88, 1.90, 1.92])):
        label = "no ground" if height is None else f"H = {height}"
        with tqdm(total=len(treatments) + 1, desc=label, leave=False) as bar:
            v_ref = critical_speed_from_damping(speeds, height, wake=reference)[0].V_c
            a_ref = lco_pitch_amplitude(v_ref + 0.05, height, reference)
            bar.update()
            rows = []
            for name, wake in treatments:
                v_c = critical_speed_from_damping(speeds, height, wake=wake)[0].V_c
                amp = lco_pitch_amplitude(v_ref + 0.05, height, wake)
                rows.append((name, v_c, amp))
                bar.update()
        print(f"{label}: uncut free wake V_c = {v_ref:.5f}, LCO pitch amplitude at V_c + 0.05 = {a_ref:.5f}")
        for name, v_c, amp in rows:
            print(f"  {name:40s} V_c {v_c:.5f} ({v_c / v_ref - 1:+.4%})  LCO {amp:.5f} ({amp / a_ref - 1:+.3%})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--accuracy", action="store_true", help="also compare far-wake treatments with the uncut wake")
    args = parser.parse_args()
    speed_table()
    if args.accuracy:
        accuracy_table()


if __name__ == "__main__":
    main()
