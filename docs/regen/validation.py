"""The blocks of docs/validation.md: the physics against theory and the paper, convergence, speed."""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from docs.regen.engine import FIGURE_HEIGHTS, FIGURES, MACHINE, Block, Run, load_average, share
from flutter_env import Plate
from flutter_env.cli import signed_percent
from flutter_env.onset_figures import LCO_OFFSET, WORK_HEIGHT, X0_VALUES  # the figures' study points
from flutter_env.onset_results import LimitCycle
from flutter_env.progress import duration


def wagner(run: Run) -> str:
    from flutter_env.validation import WAGNER, WAGNER_ANGLE, fixed_plate, wagner_errors

    lines = ["| N_el | " + " | ".join(f"s = {s}" for s in WAGNER) + " |", "|---" * (len(WAGNER) + 1) + "|"]
    for n in (10, 20, 40):
        errors = wagner_errors(n)
        lines.append(f"| {n} | " + " | ".join(signed_percent(errors[s]) for s in WAGNER) + " |")
    history = fixed_plate(WAGNER_ANGLE, 20).run(2000)
    i1, i2 = np.searchsorted(history.s, [100.0, 200.0])
    s, cl = history.s, history.cn
    steady = (s[i2] * cl[i2] - s[i1] * cl[i1]) / (s[i2] - s[i1]) / (2 * math.pi * WAGNER_ANGLE)
    lines.append("")
    lines.append(
        "The steady lift extrapolated from s = 100 and 200 (C_l = C_∞ − B/s) is 2πα "
        f"{signed_percent(steady - 1)} (N_el = 20)."
    )
    return "\n".join(lines)


def harmonic(run: Run) -> str:
    from joblib import Parallel, delayed

    from flutter_env.validation import harmonic_errors

    cases = [(kind, k) for kind in ("pitch", "plunge") for k in (0.1, 0.5, 1.0)]
    errors = Parallel(n_jobs=-1)(delayed(harmonic_errors)(kind, k, n) for kind, k in cases for n in (20, 40))
    lines = [
        "| motion | k | N_el | C_l amp. | C_l phase | C_m amp. | C_m phase |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, (kind, k) in enumerate(cases):
        coarse, fine = errors[2 * i], errors[2 * i + 1]
        cells = []
        for j in range(4):
            if j % 2 == 0:
                cells.append(f"{signed_percent(coarse[j])} / {signed_percent(fine[j])}")
            else:
                cells.append(f"{coarse[j]:+.2f} / {fine[j]:+.2f}°".replace("-", "−"))
        lines.append(f"| {kind} | {k:g} | 20 / 40 | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ground_effect(run: Run) -> str:
    from flutter_env.validation import LINEAR_IMAGE_THEORY, steady_lift_ratio

    lines = ["| h/c | N_el = 20 | N_el = 40 | linear image theory | difference |", "|---|---|---|---|---|"]
    for h in (0.25, 0.5, 1.0, 2.0):
        coarse, fine = steady_lift_ratio(h, 20), steady_lift_ratio(h, 40)
        theory = LINEAR_IMAGE_THEORY.get(h)
        extra = f" {theory:.4f} | {signed_percent(coarse / theory - 1)} |" if theory else " | |"
        lines.append(f"| {h:g} | {coarse:.4f} | {fine:.4f} |{extra}")
    return "\n".join(lines)


def structure(run: Run) -> str:
    from flutter_env.analysis import lco_amplitude
    from flutter_env.params import Flow, InitialState, SolverSettings
    from flutter_env.simulation import Simulation
    from flutter_env.validation import energy_drift, in_vacuo_frequencies

    fitted, expected, _ = in_vacuo_frequencies(Plate())
    error = float(np.max(np.abs(fitted / expected - 1)))
    drift = {(c, n): energy_drift(Plate(plunge_cubic=c, pitch_cubic=c), n) for c in (0.0, 3.0) for n in (20, 40)}
    sim = Simulation(flow=Flow(reduced_speed=1.95, height=0.5, initial=InitialState(theta=0.05)))
    sim.run(8000)
    iterations = []
    for _ in range(2000):
        sim.step()
        iterations.append(sim.last_iterations)
    amplitudes = {}
    for tolerance in (1e-7, 1e-12):
        flow = Flow(reduced_speed=1.95, height=0.5, initial=InitialState(theta=0.05))
        history = Simulation(flow=flow, solver=SolverSettings(tolerance=tolerance)).run(10000)
        amplitudes[tolerance] = lco_amplitude(history.theta)[0]
    change = abs(amplitudes[1e-7] / amplitudes[1e-12] - 1)
    return "\n".join(
        [
            f"- In vacuo, the motion oscillates at the coupled natural frequencies of the mass and stiffness "
            f"matrices ({expected[0]:.5f} and {expected[1]:.5f} per semichord at V = 2: largest relative error "
            f"{error:.0e}) with no damping.",
            f"- Mechanical energy in vacuo at θ0 = 0.4 rad (nonlinear terms kept) drifts by {drift[0.0, 20]:.1e} "
            f"over 2000 semichords at N_el = 20 and {drift[0.0, 40]:.1e} at N_el = 40 ({drift[3.0, 20]:.1e} and "
            f"{drift[3.0, 40]:.1e} with cubic springs of coefficient 3).",
            f"- The corrector takes {np.mean(iterations):.2f} iterations a step on average in the LCO at V = 1.95, "
            f"H = 0.5; the LCO pitch amplitude changes by {change:.0e} relative between corrector tolerances "
            "1e-7 and 1e-12.",
        ]
    )


def theodorsen_point(run: Run) -> str:
    from flutter_env.theodorsen import flutter_solution

    sol = flutter_solution(Plate())
    return (
        f"Theodorsen (this code, Hankel-function C(k)): **V_c = {sol.V_c:.4f}, k = {sol.k:.4f}, "
        f"ω_θ/ω_f = {sol.omega_ratio:.4f}**"
    )


def convergence(run: Run) -> str:
    from benchmarks import convergence as study

    return study.table(study.rows())


def extrapolated(run: Run) -> str:
    from flutter_env.stability import SweepSettings, extrapolated_critical_speeds
    from flutter_env.theodorsen import flutter_solution

    v_t = flutter_solution(Plate()).V_c
    entries = extrapolated_critical_speeds(Plate(), list(FIGURE_HEIGHTS), SweepSettings(), levels=2)
    lines = [
        "| H | V_c, N_el = 20 | V_c, N_el = 40 | extrapolated (order 1) | error estimate | vs Theodorsen |",
        "|---|---|---|---|---|---|",
    ]
    for e in entries:
        h = "∞" if e.height is None else f"{e.height:g}"
        coarse, fine = (level.critical_speed for level in e.levels)
        # the documented plate flutters at every height, on both lattices
        assert None not in (coarse, fine, e.extrapolated, e.error_estimate)
        rel = signed_percent(e.extrapolated / v_t - 1, 3) if e.height is None else ""
        lines.append(f"| {h} | {coarse:.4f} | {fine:.4f} | {e.extrapolated:.4f} | ± {e.error_estimate:.4f} | {rel} |")
    return "\n".join(lines)


def paper_comparison(run: Run) -> str:
    from flutter_env.analysis import critical_speed_eq12
    from flutter_env.stability import critical_speed_from_damping, limit_cycle
    from flutter_env.theodorsen import flutter_solution

    v_t = flutter_solution(Plate()).V_c
    far = critical_speed_from_damping([2.06, 2.08, 2.10, 2.12], None)[0].V_c
    near = critical_speed_from_damping([1.88, 1.90, 1.92, 1.94], 0.5)[0].V_c
    eq12_speeds = (2.13, 2.15)
    eq12_cycles = [limit_cycle(v, None) for v in eq12_speeds]
    eq12 = critical_speed_eq12(
        eq12_speeds[0], eq12_cycles[0].pitch_amplitude, eq12_speeds[1], eq12_cycles[1].pitch_amplitude
    )
    above = [limit_cycle(far + d, None) for d in (0.03, 0.04)]
    near_cycles = [limit_cycle(v, 0.5) for v in (1.94, 1.95)]
    at_210 = limit_cycle(2.10, 0.5)
    at_211 = limit_cycle(2.11, None)
    at_202 = limit_cycle(2.02, None)
    return "\n".join(
        [
            f"Eq. (12) from the LCOs at V = {eq12_speeds[0]:g} and {eq12_speeds[1]:g} (N_el = 20, pitch amplitudes "
            f"{eq12_cycles[0].pitch_amplitude:.4f} and {eq12_cycles[1].pitch_amplitude:.4f}) gives V_c = {eq12:.4f}, "
            f"{signed_percent(eq12 / far - 1)} from the damping crossing ({far:.4f}).",
            "",
            "| quantity | this project (N_el = 20) | paper | Theodorsen |",
            "|---|---|---|---|",
            f"| V_c, no ground | {far:.4f} (damping), {eq12:.4f} (Eq. 12) | 2.07 (Eq. 12) | {v_t:.4f} |",
            f"| V_c, H = 0.5 | {near:.4f} | 1.89 | |",
            f"| LCO pitch at V_c + 0.03 / + 0.04, no ground | {above[0].pitch_amplitude:.4f} / "
            f"{above[1].pitch_amplitude:.4f} (V = {far + 0.03:.4f} / {far + 0.04:.4f}) | 0.233 / 0.268 "
            "(V = 2.10 / 2.11) | |",
            f"| LCO pitch at V = 1.94 / 1.95, H = 0.5 | {near_cycles[0].pitch_amplitude:.4f} / "
            f"{near_cycles[1].pitch_amplitude:.4f} | LCOs (Fig. 10) | |",
            f"| LCO pitch at V = 2.10, H = 0.5 | {at_210.pitch_amplitude:.3f} (plunge {at_210.plunge_amplitude:.3f} c) "
            "| Fig. 11 | |",
            f"| LCO pitch at V = 2.11, no ground | {at_211.pitch_amplitude:.4f} (V_c + {2.11 - far:.3f}) "
            "| 0.268 (V_c + 0.04) | |",
            f"| decay at V = 2.02, no ground | {'decays' if at_202.pitch_amplitude < 1e-3 else 'does not decay'} "
            "| decays | |",
        ]
    )


def far_wake(run: Run) -> str:
    from benchmarks import bench_simulation

    return bench_simulation.accuracy_table()


def speed(run: Run) -> str:
    from benchmarks import bench_simulation

    load = load_average()  # before the measurement, which loads the machine itself
    return bench_simulation.speed_table() + f"\n\n(measured {time.strftime('%Y-%m-%d')}, {load})"


def throughput(run: Run) -> str:
    from benchmarks import bench_vector

    load = load_average()
    rows = list(bench_vector.throughput_rows())
    rates = {label: (env, ppo) for label, env, ppo in rows}
    lines = ["| case | env steps/s | PPO steps/s, end to end |", "|---|---|---|"]
    lines += [f"| {label} | {env:,.0f} | {'-' if ppo is None else f'{ppo:,.0f}'} |" for label, env, ppo in rows]
    one, two = rates["batched, 16 plates, 1 thread"], rates.get("batched, 16 plates, 2 threads")
    subproc = rates["SB3 SubprocVecEnv, 2 workers"]
    if two is not None:
        alone = rates["physics alone, 16 plates, 2 threads"][0] / rates["physics alone, 16 plates, 1 thread"][0]
        lines += [
            "",
            f"Batched, 16 plates: 2 threads over 1 thread {two[0] / one[0]:.2f}× (the physics alone: "
            f"{alone:.2f}×); over SubprocVecEnv {two[0] / subproc[0]:.2f}× (env) and {two[1] / subproc[1]:.2f}× (PPO).",
        ]
    return "\n".join(lines) + f"\n\n(measured {time.strftime('%Y-%m-%d')}, {load})"


def batch_engines(run: Run) -> str:
    """The batch engine against a thread pool and prange, as ``benchmarks/bench_batch_engines.py``
    measured them (``--out docs/figures/batch_engines.json``)."""
    import json

    record = FIGURES / "batch_engines.json"
    if not record.exists():
        return (
            "(not measured yet: run `python benchmarks/bench_batch_engines.py --out docs/figures/batch_engines.json`)"
        )
    result = json.loads(record.read_text())
    rates, env = result["plate_steps_per_second"], result["env_steps_per_second"]
    same = result["same_trajectories"]
    lines = ["| engine | physics and bookkeeping, plate-steps/s | relative | same states, bit for bit |",
             "|---|---|---|---|"]  # fmt: skip
    lines += [f"| {name} | {rate:,.0f} | {rate / rates['scheduler']:.2f} | {'yes' if same[name] else 'no'} |"
              for name, rate in rates.items()]  # fmt: skip
    lines += [f"| {name} | not built: {why} | | |" for name, why in result["refused"].items()]
    lines += [
        "",
        "| engine in the batched vector env | env steps/s | relative |",
        "|---|---|---|",
        *(f"| {name} | {rate:,.0f} | {rate / env['scheduler']:.2f} |" for name, rate in env.items()),
        "",
        f"({result['plates']} plates, {result['threads']} threads, medians of {result['repeats']} alternating rounds "
        f"of {result['steps']} steps; the two envs' observations are "
        f"{'the same' if result['env_same_observations'] else 'NOT the same'} bit for bit; measured {result['date']} "
        f"on {MACHINE}, load average {result['load']:.1f})",
    ]
    return "\n".join(lines)


def gust_tables(run: Run) -> str:
    from benchmarks import gust_validation

    parts = [
        "**Küssner** (sharp-edged gust, front at the leading edge at s = 0), C_l / (2π w_g/U) − ψ(s):",
        gust_validation.kussner_table(),
        "**Sears** (sinusoidal gust, phase at the mid-chord), lift against 2π (w_g/U) S(k):",
        gust_validation.sears_table(),
        "**Near the ground** (sinusoidal gust, level plate), lift amplitude over free air's at the same k:",
        gust_validation.ground_table(),
    ]
    if run.figures:
        gust_validation.response_figure(run.out)
    return "\n\n".join(parts)


def _lco_cells(cycle: LimitCycle, k: bool) -> str:
    text = f"{cycle.pitch_amplitude:.3f}, {cycle.plunge_amplitude:.3f}"
    if k:
        text += f", {cycle.frequency:.3f}"
    return text + (" (ground)" if cycle.ground_strike else "")


def onset_sweep(run: Run) -> str:
    from flutter_env.stability import limit_cycle

    rows = sorted(
        run.onset.heights + run.more_onset.heights, key=lambda r: -math.inf if r.height is None else -r.height
    )
    lines = [
        "| H | V_c (damping) | V_c (Eq. 12) | LCO at V_c + 0.03: pitch, plunge (c), k | LCO at V_c + 0.06 "
        "| LCO at V = 2.1 |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        h = "∞" if r.height is None else f"{r.height:g}"
        if r.critical_speed is None or r.critical_speed_uncertainty is None:
            lines.append(f"| {h} | {r.note} | | | | |")
            continue
        if r.critical_speed > 2.1:
            at21 = "decays (below V_c)"
        else:
            cycle = limit_cycle(2.1, r.height)
            at21 = "strikes the ground" if cycle.ground_strike else f"{cycle.pitch_amplitude:.3f}"
        eq12 = "−" if r.critical_speed_eq12 is None else f"{r.critical_speed_eq12:.4f}"
        lines.append(
            f"| {h} | {r.critical_speed:.4f} ± {r.critical_speed_uncertainty:.4f} | {eq12} | "
            f"{_lco_cells(r.lco[0], True)} | {_lco_cells(r.lco[1], False)} | {at21} |"
        )
    far = next(r for r in rows if r.height is None)
    low, highest = rows[-1], rows[1]
    assert None not in (far.critical_speed, low.critical_speed, highest.critical_speed, low.height)  # all flutter
    lines += [
        "",
        f"V_c falls monotonically from {far.critical_speed:.3f} without ground to {low.critical_speed:.3f} at "
        f"H = {low.height:g}, already {share(1 - highest.critical_speed / far.critical_speed)} below its "
        f"far-field value at H = {highest.height:g}. Near the ground the flutter frequency rises (k = "
        f"{far.lco[0].frequency:.3f} → {low.lco[0].frequency:.3f}).",
    ]
    return "\n".join(lines)


def onset_time(run: Run) -> str:
    import subprocess

    load = load_average()
    out = Path(tempfile.mkdtemp(prefix="flutter-env-onset-"))
    command = [sys.executable, "-m", "flutter_env.onset", "--heights", "inf", "1", "0.5", "0.25", "--out", str(out)]
    times = []
    for extra in ([], ["--plots"]):
        start = time.perf_counter()
        subprocess.run(command + extra, check=True, capture_output=True)
        times.append(time.perf_counter() - start)
    return (
        f"`python -m flutter_env.onset --heights inf 1 0.5 0.25` (N_el = 20, both cores): **{duration(times[0])}** "
        f"for the first four rows of the table below; with `--plots`, which runs the figures' extra "
        f"simulations, {duration(times[1])} ({time.strftime('%Y-%m-%d')}, {load})."
    )


def work_per_cycle(run: Run) -> str:
    from flutter_env.stability import imposed_motion_comparison

    v_c = run.onset.at(WORK_HEIGHT).critical_speed
    assert v_c is not None  # the plate flutters at every documented height
    v = v_c + LCO_OFFSET
    _, _, _, (near, far) = imposed_motion_comparison(Plate(), v, WORK_HEIGHT)
    return "\n".join(
        [
            f"**Work per cycle** (paper, Sec. V.C) at V = {v:.3f} (V_c + {LCO_OFFSET:g}), H = {WORK_HEIGHT:g}, and the "
            "same recorded motion imposed on the plate far from the ground (per ½ρU²c², h in chords):",
            "",
            "| case | lift | moment | net |",
            "|---|---|---|---|",
            f"| near the ground (LCO) | {near.lift:+.4f} | {near.moment:+.4f} | {near.net:+.4f} |",
            f"| same motion, far from the ground | {far.lift:+.4f} | {far.moment:+.4f} | {far.net:+.4f} |",
            "| paper, near / far | +0.136 / +0.078 | −0.136 / −0.119 | 0 / −0.041 |",
            "",
            f"Far over near: lift work {far.lift / near.lift:.2f} (paper 0.57), moment work "
            f"{far.moment / near.moment:.2f} (paper 0.88); the LCO's net work is "
            f"{share(abs(near.net / near.lift))} of its lift work.",
        ]
    ).replace("-0.", "−0.")


def x0_table(run: Run) -> str:
    from flutter_env.stability import SweepSettings, boundary_map

    result = boundary_map(Plate(), "x0", list(X0_VALUES), list(FIGURE_HEIGHTS), SweepSettings())
    if run.figures:
        from flutter_env.plots import boundary_map_figure

        boundary_map_figure(result, run.out / "boundary_map.png")
    lines = ["| x0 | " + " | ".join(f"{x:.2f}" for x in X0_VALUES) + " |", "|---" * (len(X0_VALUES) + 1) + "|"]
    lines.append("| Theodorsen | " + " | ".join("−" if v is None else f"{v:.4f}" for v in result.theodorsen) + " |")
    for j, h in enumerate(FIGURE_HEIGHTS):
        name = "no ground" if h is None else f"H = {h:g}"
        cells = ["−" if row[j] is None else f"{row[j]:.4f}" for row in result.critical_speeds]
        lines.append(f"| time domain, {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


BLOCKS = [
    Block("wagner", "validation.md", "checked", wagner),
    Block("harmonic", "validation.md", "checked", harmonic),
    Block("ground_effect", "validation.md", "checked", ground_effect),
    Block("structure", "validation.md", "checked", structure),
    Block("theodorsen_point", "validation.md", "checked", theodorsen_point),
    Block("convergence", "validation.md", "checked", convergence),
    Block("extrapolated", "validation.md", "checked", extrapolated),
    Block("paper_comparison", "validation.md", "checked", paper_comparison),
    Block("far_wake", "validation.md", "long", far_wake),
    Block("speed", "validation.md", "measured", speed),
    Block("throughput", "validation.md", "measured", throughput),
    Block("batch_engines", "design.md", "measured", batch_engines),
    Block("gust_tables", "validation.md", "checked", gust_tables),
    Block("onset_time", "validation.md", "measured", onset_time),
    Block("onset_sweep", "validation.md", "checked", onset_sweep),
    Block("work_per_cycle", "validation.md", "checked", work_per_cycle),
    Block("x0", "validation.md", "checked", x0_table),
]
