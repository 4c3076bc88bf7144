"""Regenerate every table, quoted number and figure in docs/ from the code.

    python docs/regenerate.py                 # everything (the uncut-wake study takes most of it)
    python docs/regenerate.py --quick         # all but that long study (about 10 minutes)
    python docs/regenerate.py --check         # compare the checked blocks with the code, write nothing
    python docs/regenerate.py --only onset_sweep work_per_cycle
    python docs/regenerate.py --list

The Markdown files hold each generated block between ``<!-- generated: NAME -->`` and
``<!-- end: NAME -->``; only those lines are rewritten. Blocks are of three kinds:

* ``checked``: deterministic results; ``--check`` (and the slow test tests/test_docs.py) recompute
  them and fail on any difference in a printed digit;
* ``long``: deterministic too, but the studies take tens of minutes (``--check --long`` includes them);
* ``measured``: timings of this machine; regenerated, never compared (no two runs agree).

Figures are written (PNG and PDF) when their blocks are regenerated, never in ``--check``.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import re
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FIGURES = DOCS / "figures"
# The benchmark scripts' tables are reused here, imported as benchmarks.NAME: a name that worker
# processes started before this script changed sys.path (joblib reuses its workers) import too.
sys.path.insert(0, str(ROOT))

from flutter_env import Plate  # noqa: E402
from flutter_env.cli import signed_percent  # noqa: E402
from flutter_env.progress import duration  # noqa: E402

KINDS = ("checked", "long", "measured")
# The onset sweep of the figures and the table's first four rows, and the further heights of the
# table (the paper's Fig. 11 range).
FIGURE_HEIGHTS = (None, 1.0, 0.5, 0.25)
MORE_HEIGHTS = (2.0, 1.5, 0.75)
X0_VALUES = (0.1, 0.15, 0.2, 0.25, 0.3)  # the paper's Fig. 12 range of the centre of mass
WORK_HEIGHT = 0.5
LCO_OFFSET = 0.05
TRAINING = DOCS / "training"  # the training runs behind the learned controllers: TIER-ALGORITHM-SEED/
TIER_NAMES = ("ideal", "realistic", "disturbed", "hard")
BASELINES = ("open_loop", "velocity_feedback", "lqg", "gain_scheduled_lqg")
MACHINE = "the 2-core development machine"


@dataclass(frozen=True)
class Block:
    """One generated block: its name in the Markdown, the file, its kind and what makes its text."""

    name: str
    document: str
    kind: str
    make: Callable[[Run], str]


class Run:
    """Shared computations of one regeneration, each done once; ``figures`` says whether the
    blocks that have figures also write them."""

    def __init__(self, figures: bool, out: Path = FIGURES) -> None:
        self.figures, self.out = figures, out
        self.timings: dict[str, tuple[float, str]] = {}  # split -> (seconds, load) of the benchmark runs

    @functools.cached_property
    def onset(self) -> dict:
        from flutter_env.stability import SweepSettings, onset_sweep

        result = onset_sweep(Plate(), list(FIGURE_HEIGHTS), SweepSettings())
        if self.figures:
            from flutter_env import cli
            from flutter_env.onset import CONVENTIONS
            from flutter_env.plots import onset_figures

            result["conventions"] = CONVENTIONS
            (self.out / "onset.json").write_text(cli.to_json(result, indent=2))
            onset_figures(result, Plate(), self.out)
        return result

    @functools.cached_property
    def more_onset(self) -> dict:
        from flutter_env.stability import SweepSettings, onset_sweep

        return onset_sweep(Plate(), list(MORE_HEIGHTS), SweepSettings())

    @functools.cached_property
    def evaluation(self):
        """The benchmark's validation split on every tier (what the checked blocks show)."""
        return self._evaluate("validation", [])

    @functools.cached_property
    def test_evaluation(self):
        """The test split for every training run of docs/training (each seed a controller, grouped
        per algorithm), with the stability searches of the baselines and the runs each tier
        releases, and the figures (the long blocks)."""
        from agents.release import run_name, runs_of, select

        tiers = [tier for tier in TIER_NAMES if runs_of(TRAINING, tier)]
        runs = [str(run) for tier in TIER_NAMES for run in runs_of(TRAINING, tier)]
        released = sorted({run_name(select(TRAINING, tier)) for tier in tiers})
        options = ["--policy", *runs, "--envelope", "--envelope-for", *BASELINES, *released]
        return self._evaluate("test", [*options, *(["--plots"] if self.figures else [])])

    def _evaluate(self, split: str, options: list[str]):
        from agents.benchmark import BenchmarkResult
        from agents.evaluate import main as evaluate

        out = self.out if self.figures and options else Path(tempfile.mkdtemp(prefix="flutter-env-docs-"))
        load, began = _load(), time.perf_counter()
        evaluate(["--split", split, "--out", str(out), *options])
        self.timings[split] = (time.perf_counter() - began, load)
        return BenchmarkResult.load(out / "evaluation.json")


def _share(x: float, digits: int = 1) -> str:
    """A fraction as an unsigned percentage, ``"99.7 %"``."""
    return f"{100 * x:.{digits}f} %"


# -- validation.md ---------------------------------------------------------------------------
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
        h = "∞" if e["H"] is None else f"{e['H']:g}"
        coarse, fine = (level["V_c"] for level in e["V_c_levels"])
        rel = signed_percent(e["V_c_extrapolated"] / v_t - 1, 3) if e["H"] is None else ""
        lines.append(
            f"| {h} | {coarse:.4f} | {fine:.4f} | {e['V_c_extrapolated']:.4f} | ± {e['error_estimate']:.4f} | {rel} |"
        )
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

    load = _load()  # before the measurement, which loads the machine itself
    return bench_simulation.speed_table() + f"\n\n(measured {time.strftime('%Y-%m-%d')}, {load})"


def throughput(run: Run) -> str:
    from benchmarks import bench_vector

    load = _load()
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


def _load() -> str:
    import os

    one, five, _ = os.getloadavg()
    return f"{os.cpu_count()} cores, load average {one:.1f} over the minute before"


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


def _lco_cells(cycle: dict, k: bool) -> str:
    text = f"{cycle['pitch_amplitude']:.3f}, {cycle['plunge_amplitude']:.3f}"
    if k:
        text += f", {cycle['frequency']:.3f}"
    return text + (" (ground)" if cycle["ground_strike"] else "")


def onset_sweep(run: Run) -> str:
    from flutter_env.stability import limit_cycle

    rows = sorted(
        run.onset["results"] + run.more_onset["results"], key=lambda r: -math.inf if r["H"] is None else -r["H"]
    )
    lines = [
        "| H | V_c (damping) | V_c (Eq. 12) | LCO at V_c + 0.03: pitch, plunge (c), k | LCO at V_c + 0.06 "
        "| LCO at V = 2.1 |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        h = "∞" if r["H"] is None else f"{r['H']:g}"
        if r["V_c_damping"] is None:
            lines.append(f"| {h} | {r['note']} | | | | |")
            continue
        if r["V_c_damping"] > 2.1:
            at21 = "decays (below V_c)"
        else:
            cycle = limit_cycle(2.1, r["H"])
            at21 = "strikes the ground" if cycle.ground_strike else f"{cycle.pitch_amplitude:.3f}"
        eq12 = "−" if r["V_c_eq12"] is None else f"{r['V_c_eq12']:.4f}"
        lines.append(
            f"| {h} | {r['V_c_damping']:.4f} ± {r['V_c_damping_uncertainty']:.4f} | {eq12} | "
            f"{_lco_cells(r['lco'][0], True)} | {_lco_cells(r['lco'][1], False)} | {at21} |"
        )
    far = next(r for r in rows if r["H"] is None)
    low = rows[-1]
    highest = rows[1]
    lines += [
        "",
        f"V_c falls monotonically from {far['V_c_damping']:.3f} without ground to {low['V_c_damping']:.3f} at "
        f"H = {low['H']:g}, already {_share(1 - highest['V_c_damping'] / far['V_c_damping'])} below its "
        f"far-field value at H = {highest['H']:g}. Near the ground the flutter frequency rises (k = "
        f"{far['lco'][0]['frequency']:.3f} → {low['lco'][0]['frequency']:.3f}).",
    ]
    return "\n".join(lines)


def onset_time(run: Run) -> str:
    import subprocess

    load = _load()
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

    row = next(r for r in run.onset["results"] if r["H"] == WORK_HEIGHT)
    v = row["V_c_damping"] + LCO_OFFSET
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
            f"{_share(abs(near.net / near.lift))} of its lift work.",
        ]
    ).replace("-0.", "−0.")


def x0_table(run: Run) -> str:
    from flutter_env.stability import SweepSettings, boundary_map

    result = boundary_map(Plate(), "x0", list(X0_VALUES), list(FIGURE_HEIGHTS), SweepSettings())
    if run.figures:
        from flutter_env.plots import boundary_map_figure

        boundary_map_figure(result, run.out / "boundary_map.png")
    lines = ["| x0 | " + " | ".join(f"{x:.2f}" for x in X0_VALUES) + " |", "|---" * (len(X0_VALUES) + 1) + "|"]
    lines.append("| Theodorsen | " + " | ".join(f"{v:.4f}" for v in result["theodorsen"]) + " |")
    for j, h in enumerate(FIGURE_HEIGHTS):
        name = "no ground" if h is None else f"H = {h:g}"
        cells = ["−" if row[j] is None else f"{row[j]:.4f}" for row in result["V_c"]]
        lines.append(f"| time domain, {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# -- control.md ------------------------------------------------------------------------------
PROBE_NAMES = {"bang_bang": "bang-bang (probe)", "constant_moment": "constant moment (probe)",
               "biased_loop": "biased loop (probe)", "biased_lqg": "gain-scheduled LQG + 0.1 (probe)"}  # fmt: skip


def _name(name: str) -> str:
    from agents.baselines import label

    return PROBE_NAMES.get(name) or label(name)


def identified_model(run: Run) -> str:
    from agents.linear_model import identify
    from flutter_env.analysis import zero_crossing

    below, design = identify(1.90, 0.5, length=1000), identify(1.95, 0.5, length=1000)
    model_vc = zero_crossing(np.array([1.90, 1.95]), np.array([below.growth_rate, design.growth_rate])).V_c
    uvlm_vc = next(r["V_c_damping"] for r in run.onset["results"] if r["H"] == 0.5)
    return (
        f"The identified model's least-damped growth rate at V = 1.90 and 1.95 ({below.growth_rate:+.5f} and "
        f"{design.growth_rate:+.5f} per semichord) puts its flutter speed at {model_vc:.3f}, against the UVLM's "
        f"{uvlm_vc:.4f} at H = 0.5 (a test checks them within 3 %)."
    ).replace("-0.", "−0.")


def _height(h: float | None) -> str:
    return "free air" if h is None else f"{h:g}"


SPECTRA = {"von_karman": "von Kármán", "dryden": "Dryden"}


def tiers_table(run: Run) -> str:
    from flutter_env.envs.tiers import TIERS

    lines = [
        "| tier | id | actuator (lag, rate limit, delay) | measured (noise), delay | V | H | air |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, tier in TIERS.items():
        env = tier.training_arguments()
        actuator, sensors = env.get("actuator"), env.get("sensors")
        act = "ideal"
        if actuator is not None:
            unit = "semichord" if actuator.time_constant == 1 else "semichords"
            act = f"{actuator.time_constant:g} {unit}, {actuator.rate_limit:g} per semichord, {actuator.delay} steps"
        names = (*env.get("observations", ("h", "h_rate", "theta", "theta_rate")), "reduced_speed", "height")
        noise = {} if sensors is None else sensors.noise
        measured = ", ".join(f"{n} ({noise[n]:g})" if n in noise else n for n in names)
        measured += f"; {0 if sensors is None else sensors.delay} steps"
        (v0, v1), (h0, h1) = env["speed_range"], env["height_range"]
        h = f"{h0:g}–{h1:g}"
        if env.get("free_air_probability"):
            h += f", free air {env['free_air_probability']:.0%}"
        gust = env.get("gust")
        air = "still"
        if gust is not None:
            air = f"{SPECTRA[gust.spectrum]} turbulence, σ_w/U = {gust.intensity:g}, L = {gust.scale_length:g} c"
        lines.append(f"| {name} | `{tier.id}` | {act} | {measured} | {v0:g}–{v1:g} | {h} | {air} |")
    return "\n".join(lines)


def splits_table(run: Run) -> str:
    from agents.splits import CATEGORIES, SPLITS

    lines = ["| tier | split | " + " | ".join(c.replace("_", " ") for c in CATEGORIES) + " | seeds per case |",
             "|---" * (len(CATEGORIES) + 3) + "|"]  # fmt: skip
    for tier in SPLITS["test"]:
        for split in ("validation", "test"):
            cases = SPLITS[split][tier]
            counts = [sum(c.category == k for c in cases) for k in CATEGORIES]
            lines.append(f"| {tier} | {split} | " + " | ".join(map(str, counts)) + f" | {len(cases[0].seeds)} |")
    return "\n".join(lines)


def _mean(values) -> float:
    values = list(values)
    return float(np.mean(values)) if values else math.nan


def gaming_probes(run: Run) -> str:
    from agents.baselines import build_controllers, tier_schedule
    from agents.benchmark import evaluate_case
    from agents.probes import probes
    from agents.splits import split_cases

    blocks = []
    for tier in ("ideal", "realistic"):
        schedule = tier_schedule(tier)
        controllers = {**build_controllers(tier, [], schedule), **probes(tier, schedule)}
        for name in ("velocity_feedback", "lqg", "gain_scheduled_lqg_told"):
            controllers.pop(name)
        case = split_cases("validation", tier)[0]
        result = evaluate_case(controllers, tier, case, 2000)
        lines = [
            f"{tier} tier, {case.describe()}, from the {result.start.replace('_', '-')} start, seeds "
            f"{', '.join(map(str, case.seeds))} (means):",
            "",
            "| controller | normalised | success | RMS pitch, last half (rad) | static offset (rad) | RMS moment "
            "| saturated |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, scores in result.scores.items():
            lines.append(
                f"| {_name(name)} | {_mean(s.normalised for s in scores):.3f} | "
                f"{sum(s.success for s in scores)}/{len(scores)} | "
                f"{_mean(s.regulation.rms_pitch for s in scores):.4f} | "
                f"{_mean(s.regulation.pitch_offset for s in scores):+.4f} | "
                f"{_mean(s.effort.rms_moment for s in scores):.4f} | "
                f"{_share(_mean(s.effort.saturation for s in scores), 0)} |"
            )
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks).replace("+-", "−").replace("| -", "| −").replace("−0.000 |", "0.000 |")


def _results(result) -> str:
    blocks = []
    for tier in result.tiers:
        cases = [c for c in result.cases if c.tier == tier]
        flutter = [c for c in cases if c.fluttering]
        seeds = len(flutter[0].scores["open_loop"])
        lines = [
            f"**{tier}** ({len(flutter)} fluttering cases × {seeds} seeds; "
            f"{len(cases) - len(flutter)} do-no-harm cases):",
            "",
            "| controller | IQM [95 % CI] | mean | median | P(> GS-LQG) [95 % CI] | success | ended early "
            "| do no harm | RMS moment | saturated | rate-limited |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for name, agg in result.aggregates[tier].items():
            episodes = result.episodes(tier, name)
            harm = result.do_no_harm[tier][name]
            poi = agg.probability_of_improvement
            better = "reference" if poi is None else f"{poi.value:.2f} [{poi.low:.2f}, {poi.high:.2f}]"
            lines.append(
                f"| {_name(name)} | {agg.iqm.value:.3f} [{agg.iqm.low:.3f}, {agg.iqm.high:.3f}] | "
                f"{agg.mean.value:.3f} | {agg.median.value:.3f} | {better} | "
                f"{sum(s.success for s in episodes)}/{len(episodes)} | {sum(s.terminated for s in episodes)} | "
                f"{harm.harmless}/{harm.episodes} | {_mean(s.effort.rms_moment for s in episodes):.4f} | "
                f"{_share(_mean(s.effort.saturation for s in episodes), 0)} | "
                f"{_share(_mean(s.effort.rate_limited for s in episodes), 0)} |"
            )
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks).replace("−0.000", "0.000").replace("-0.000", "0.000")


def validation_results(run: Run) -> str:
    return _results(run.evaluation)


def test_results(run: Run) -> str:
    return _results(run.test_evaluation)


def test_categories(run: Run) -> str:
    """IQM of the normalised score per category of the test split."""
    from rliable import metrics

    from agents.benchmark import score_matrix

    result = run.test_evaluation
    blocks = []
    for tier in result.tiers:
        cases = [c for c in result.cases if c.tier == tier and c.fluttering]
        categories = list(dict.fromkeys(c.category for c in cases))
        lines = [f"| {tier} | " + " | ".join(f"{k} ({sum(c.category == k for c in cases)})" for k in categories) + " |",
                 "|---" * (len(categories) + 1) + "|"]  # fmt: skip
        for name in result.controllers(tier):
            cells = [f"{metrics.aggregate_iqm(score_matrix([c for c in cases if c.category == k], name)):.3f}"
                     for k in categories]  # fmt: skip
            lines.append(f"| {_name(name)} | " + " | ".join(cells) + " |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks).replace("-0.000", "0.000")


def equal_information(run: Run) -> str:
    from agents.aggregates import difference
    from agents.benchmark import score_matrix

    result = run.evaluation
    parts = []
    for tier in result.tiers:
        cases = [c for c in result.cases if c.tier == tier]
        gap = difference(score_matrix(cases, "gain_scheduled_lqg"), score_matrix(cases, "gain_scheduled_lqg_told"))
        parts.append(f"{tier} {_signed(gap.value)} [{_signed(gap.low)}, {_signed(gap.high)}]")
    return (
        "IQM of the gain-scheduled LQG scheduled on its measurements minus that of the one told V and H "
        "(validation split, 95 % interval): " + "; ".join(parts) + "."
    )


def _signed(x: float, digits: int = 4) -> str:
    """``+0.0123``, ``−0.0123`` (a true minus), and ``0.0000`` for what rounds to zero."""
    text = f"{x:+.{digits}f}"
    return text[1:] if float(text) == 0 else text.replace("-", "−")


def hard_tier(run: Run) -> str:
    result = run.evaluation
    cases = [c for c in result.cases if c.tier == "hard" and c.fluttering]
    lines = []
    for name in ("gain_scheduled_lqg", "velocity_feedback"):
        episodes = [s for c in cases for s in c.scores[name]]
        strikes = sum(s.recovery.ground_strike for s in episodes)
        ended = sum(s.terminated for s in episodes)
        lines.append(
            f"the {_name(name)} ends {ended} of its {len(episodes)} episodes early ({strikes} at the ground), "
            f"saturates {_share(_mean(s.effort.saturation for s in episodes), 0)} of its commands and meets the "
            f"rate limit in {_share(_mean(s.effort.rate_limited for s in episodes), 0)} of the steps"
        )
    return "On the hard tier's validation cases " + "; ".join(lines) + "."


def envelope_table(run: Run) -> str:
    from agents.episodes import RECOVERY, SEARCH

    result = run.test_evaluation
    blocks = []
    for tier in dict.fromkeys(e.tier for e in result.envelope):
        rows = [e for e in result.envelope if e.tier == tier]
        names = list(dict.fromkeys(e.controller for e in rows))
        lines = [f"| {tier}: H | " + " | ".join(_name(n) for n in names) + " |", "|---" * (len(names) + 1) + "|"]
        for h in dict.fromkeys(e.height for e in rows):
            found = {e.controller: e for e in rows if e.height == h}
            cells = []
            for n in names:
                e = found[n]
                flutter = f"> {SEARCH.stop:g}" if e.flutter_speed is None else f"{e.flutter_speed:.2f}"
                recovery = f"< {RECOVERY.start:g}" if e.recovery_speed is None else f"{e.recovery_speed:.2f}"
                cells.append(f"{flutter} / {recovery}")
            lines.append(f"| {_height(h)} | " + " | ".join(cells) + " |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def learning_curves(run: Run) -> str:
    """The learning-curve figure and a table of the runs behind it."""
    from agents.learning import curves_by_run, learning_figure
    from agents.release import runs_of

    runs = curves_by_run(TRAINING)
    references = {tier: _mean(s.normalised for s in run.evaluation.episodes(tier, "gain_scheduled_lqg"))
                  for tier in run.evaluation.tiers}  # fmt: skip
    if run.figures:
        learning_figure(runs, references, FIGURES / "learning_curves.png")
    lines = ["| tier | algorithm | training seeds | steps each | kept policy's validation score, per seed | "
             "gain-scheduled LQG |", "|---|---|---|---|---|---|"]  # fmt: skip
    for (tier, algorithm), curves in runs.items():
        kept = []
        for seed in sorted(curves):
            folder = next(r for r in runs_of(TRAINING, tier) if r.name == f"{tier}-{algorithm}-{seed}")
            validation = json.loads((folder / "policy.json").read_text())["training"]["validation"]
            kept.append(f"{validation['mean_score']:.3f} ({validation['successes']}/{validation['episodes']})")
        steps = max(v.steps for curve in curves.values() for v in curve)
        lines.append(f"| {tier} | {_name(algorithm)} | {len(curves)} | {steps:,} | {', '.join(kept)} | "
                     f"{references[tier]:.3f} |")  # fmt: skip
    return "\n".join(lines)


def released_models(run: Run) -> str:
    """Per tier, the run the validation split selects, released with its model card."""
    from agents.release import model_card, release, run_name, runs_of, select

    result = run.test_evaluation
    lines = ["| tier | released | test IQM [95 % CI] | gain-scheduled LQG | P(> GS-LQG) | its model card |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for tier in result.tiers:
        if not runs_of(TRAINING, tier):
            continue
        chosen = select(TRAINING, tier)
        name = run_name(chosen)
        out = release(chosen, tier, model_card(chosen, tier, result, MACHINE)) if run.figures else None
        agg, reference = result.aggregates[tier][name], result.aggregates[tier][result.reference]
        folder = out.relative_to(ROOT) if out is not None else Path("agents") / chosen.name
        lines.append(f"| {tier} | {_name(name)} ({chosen.name}) | {agg.iqm} | {reference.iqm} | "
                     f"{agg.probability_of_improvement} | [{folder}/README.md](../{folder}/README.md) |")  # fmt: skip
    return "\n".join(lines)


def targets(run: Run) -> str:
    """Issue 27's targets on the test split: the best learned algorithm (all its seeds) against the
    gain-scheduled LQG."""
    from agents.aggregates import difference

    result = run.test_evaluation
    lines = ["| tier | best learned (all seeds) | IQM − GS-LQG's [95 % CI] | P(> GS-LQG) | strikes where the LQG "
             "has none | cases within 2 % of the LQG |", "|---|---|---|---|---|---|"]  # fmt: skip
    for tier in result.tiers:
        groups = [n for n in result.aggregates[tier] if n.endswith(" (seeds)")]
        if not groups:
            continue
        best = max(groups, key=lambda n: result.aggregates[tier][n].iqm.value)
        gap = difference(result.matrix(tier, best), result.matrix(tier, result.reference))
        cases = [c for c in result.cases if c.tier == tier and c.fluttering]
        members = [m for m in result.controllers(tier) if m.startswith(best.split(" (")[0] + "@")]
        lqg_struck = {c.case: any(s.recovery.ground_strike for s in c.scores[result.reference]) for c in cases}
        struck = sum(any(s.recovery.ground_strike for m in members for s in c.scores[m]) and not lqg_struck[c.case]
                     for c in cases)  # fmt: skip
        reference = {c.case: np.mean([s.normalised for s in c.scores[result.reference]]) for c in cases}
        close = sum(np.mean([s.normalised for m in members for s in c.scores[m]]) >= reference[c.case]
                    - 0.02 * abs(reference[c.case]) for c in cases)  # fmt: skip
        lines.append(f"| {tier} | {_name(best)} | {_signed(gap.value, 3)} [{_signed(gap.low, 3)}, "
                     f"{_signed(gap.high, 3)}] | {result.aggregates[tier][best].probability_of_improvement} | "
                     f"{struck} of {len(cases)} | {close / len(cases):.0%} |")  # fmt: skip
    return "\n".join(lines)


def training_time(run: Run) -> str:
    """What the training runs took (their policy files record it), and the newcomer's timings
    (``benchmarks/newcomer.py``), cold and warm."""
    from agents.release import runs_of

    lines = []
    for tier in TIER_NAMES:
        for folder in runs_of(TRAINING, tier):
            training = json.loads((folder / "policy.json").read_text())["training"]
            lines.append(f"{folder.name}: {training['env_steps']:,} steps in {duration(training['wall_seconds'])}")
    text = (f"Training runs on {MACHINE}, two or three sharing it at a time (so slower than alone): "
            + "; ".join(lines) + ".") if lines else ""  # fmt: skip
    record = FIGURES / "newcomer.json"
    if record.exists():
        data = json.loads(record.read_text())
        rows = ["| command | first run (cold caches) | again (warm) |", "|---|---|---|"]
        for name, times in data["timings"].items():
            rows.append(
                f"| {name} | {duration(times['cold'])} | {duration(times['warm']) if 'warm' in times else '–'} |"
            )
        text += (f"\n\nA newcomer's path in a fresh clone, measured by `python benchmarks/newcomer.py` ({data['date']},"
                 " "
                 f"{data['cores']} cores, load average {data['load_after']:.1f} at the end, pip's cache "
                 f"{data['pip_cache']}; cold: numba's and the LCO cache empty):\n\n" + "\n".join(rows))  # fmt: skip
    return text.strip()


def lqg_margins(run: Run) -> str:
    rows = run.evaluation.margins
    heights = list(dict.fromkeys(r["height"] for r in rows))
    lines = [
        "| V | " + " | ".join(f"H = {_height(h)}" for h in heights) + " |",
        "|---" * (len(heights) + 1) + "|",
    ]
    for v in dict.fromkeys(r["reduced_speed"] for r in rows):
        cells = []
        for h in heights:
            m = next(r for r in rows if r["reduced_speed"] == v and r["height"] == h)
            cells.append(f"{m['gain_lower']:.2f}–{m['gain_upper']:.2f}, {m['phase']:.0f}°, {m['delay']:.2f}")
        lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# Cells of the realistic tier where the gain-scheduled LQG's design choices were compared
DESIGN_CELLS = ((2.2, 0.5), (2.4, 0.5), (2.1, 0.25), (2.3, 0.25), (2.4, 1.0), (2.4, None))


def schedule_design(run: Run) -> str:
    from agents.baselines import SCHEDULE_LENGTH
    from agents.controllers import LQG
    from agents.episodes import run_episode
    from agents.linear_model import identify
    from agents.lqg import LQGWeights, design_lqg
    from flutter_env.envs.tiers import TIERS

    unstable = {}
    for length in (200, SCHEDULE_LENGTH, 1000):
        model = identify(2.1, 0.25, length=length)
        unstable[length] = (int(np.sum(np.abs(np.linalg.eigvals(model.A)) > 1)), model.growth_rate)
    settings = TIERS["realistic"].settings
    measured = settings["observations"]
    lines = [
        "Unstable eigenvalues and growth rate (per semichord) of the model identified at V = 2.1, H = 0.25 from "
        "pulse responses of " + ", ".join(f"{n} steps: {k}, {g:+.4f}" for n, (k, g) in unstable.items()) + ".",
        "",
        "Returns of the LQG designed at each cell itself (realistic tier, seed 0, 2000 steps; G: ended early), "
        "by control weight:",
        "",
        "| control weight | " + " | ".join(f"V = {v:g}, {_height(h)}" for v, h in DESIGN_CELLS) + " |",
        "|---" * (len(DESIGN_CELLS) + 1) + "|",
    ]
    models = {cell: identify(*cell, length=SCHEDULE_LENGTH) for cell in DESIGN_CELLS}
    for weight in (0.1, 1.0):
        cells = []
        for cell in DESIGN_CELLS:
            design = design_lqg(models[cell], settings["actuator"], settings["sensors"], measured,
                                LQGWeights(control_weight=weight))  # fmt: skip
            episode = run_episode(LQG(design, measured), "realistic", *cell, 0, 2000)
            cells.append(f"{np.sum(episode.rewards):.0f}" + (" G" if episode.termination else ""))
        lines.append(f"| {weight:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def evaluate_time(run: Run) -> str:
    _ = run.evaluation  # the timed run (the one the result blocks use, when they are regenerated with it)
    seconds, load = run.timings["validation"]
    return (
        f"`python -m agents.evaluate` (the validation split, every tier) took {duration(seconds)} here "
        f"({time.strftime('%Y-%m-%d')}, {load}, numba's and the LCO cache warm)."
    )


def test_time(run: Run) -> str:
    _ = run.test_evaluation
    seconds, load = run.timings["test"]
    return (
        f"`python -m agents.evaluate --split test --envelope --plots` took {duration(seconds)} here "
        f"({time.strftime('%Y-%m-%d')}, {load}, numba's and the LCO cache warm)."
    )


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
    Block("gust_tables", "validation.md", "checked", gust_tables),
    Block("onset_time", "validation.md", "measured", onset_time),
    Block("onset_sweep", "validation.md", "checked", onset_sweep),
    Block("work_per_cycle", "validation.md", "checked", work_per_cycle),
    Block("x0", "validation.md", "checked", x0_table),
    Block("identified_model", "control.md", "checked", identified_model),
    Block("released_models", "control.md", "long", released_models),
    Block("tiers", "control.md", "checked", tiers_table),
    Block("splits", "control.md", "checked", splits_table),
    Block("gaming_probes", "control.md", "checked", gaming_probes),
    Block("validation_results", "control.md", "checked", validation_results),
    Block("equal_information", "control.md", "checked", equal_information),
    Block("hard_tier", "control.md", "checked", hard_tier),
    Block("test_results", "control.md", "long", test_results),
    Block("targets", "control.md", "long", targets),
    Block("learning_curves", "control.md", "long", learning_curves),
    Block("test_categories", "control.md", "long", test_categories),
    Block("envelope", "control.md", "long", envelope_table),
    Block("lqg_margins", "control.md", "checked", lqg_margins),
    Block("schedule_design", "control.md", "checked", schedule_design),
    Block("evaluate_time", "control.md", "measured", evaluate_time),
    Block("training_time", "control.md", "measured", training_time),
    Block("test_time", "control.md", "measured", test_time),
]


def _pattern(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- generated: {name} -->\n)(.*?)(\n<!-- end: {name} -->)", re.S)


def read_block(block: Block, docs: Path = DOCS) -> str:
    """The text of ``block`` as it stands in its document; a missing marker is an error."""
    text = (docs / block.document).read_text()
    match = _pattern(block.name).search(text)
    if match is None:
        raise ValueError(f"{block.document}: no '<!-- generated: {block.name} -->' ... '<!-- end: {block.name} -->'")
    return match.group(2)


def write_block(block: Block, content: str, docs: Path = DOCS) -> None:
    path = docs / block.document
    text = path.read_text()
    read_block(block, docs)
    path.write_text(_pattern(block.name).sub(lambda m: m.group(1) + content + m.group(3), text, count=1))


def check(blocks: list[Block], run: Run | None = None) -> list[str]:
    """Recompute ``blocks`` and return a description of each that differs from its document."""
    run = run or Run(figures=False)
    differences = []
    for block in blocks:
        expected, found = block.make(run), read_block(block)
        if expected != found:
            lines = [
                f"  docs: {a}\n  code: {b}" for a, b in zip(found.splitlines(), expected.splitlines()) if a != b
            ] or ["  (lines added or removed)"]
            differences.append(f"{block.document} block {block.name!r} differs from the code:\n" + "\n".join(lines))
    return differences


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python docs/regenerate.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--check", action="store_true", help="compare the checked blocks; write nothing")
    parser.add_argument("--long", action="store_true", help="with --check: the long studies too")
    parser.add_argument("--quick", action="store_true", help="skip the long studies")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="only these blocks")
    parser.add_argument("--list", action="store_true", help="list the blocks and their kinds")
    args = parser.parse_args(argv)
    names = {b.name for b in BLOCKS}
    unknown = sorted(set(args.only or ()) - names)
    if unknown:
        parser.error(f"unknown block(s) {', '.join(unknown)}; choose from {', '.join(sorted(names))}")
    if args.list:
        for b in BLOCKS:
            print(f"{b.name:18s} {b.kind:9s} {b.document}")
        return 0
    chosen = [b for b in BLOCKS if args.only is None or b.name in args.only]
    if args.check:
        kinds = ("checked", "long") if args.long else ("checked",)
        chosen = [b for b in chosen if b.kind in kinds]
        differences = check(chosen)
        print("\n".join(differences) or f"{len(chosen)} blocks match the code")
        return 1 if differences else 0
    if args.quick:
        chosen = [b for b in chosen if b.kind != "long"]
    run = Run(figures=True)
    start = time.perf_counter()
    for i, block in enumerate(chosen, 1):
        began = time.perf_counter()
        write_block(block, block.make(run))
        print(
            f"[{i}/{len(chosen)}] {block.document}: {block.name} ({duration(time.perf_counter() - began)})", flush=True
        )
    print(f"regenerated {len(chosen)} blocks in {duration(time.perf_counter() - start)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
