"""Figures of the benchmark (``python -m agents.evaluate --plots``), drawn from its result.

* ``performance_profiles``: per tier, the share of runs whose normalised score exceeds each
  threshold (rliable's score distributions), with 95 % intervals;
* ``control_histories``: pitch, plunge and delivered moment of the reference controllers on
  each tier's first validation case (the only figure that runs episodes: the result keeps
  scores, not histories);
* ``flutter_map`` (with ``--envelope``): per tier and height, the small-disturbance flutter
  speed and the large-disturbance recovery speed of every controller;
* ``lqg_loop``: the realistic tier's gain-scheduled LQG loop at one design point.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from agents.baselines import label
from agents.benchmark import BenchmarkResult
from agents.controllers import Controller
from agents.episodes import RECOVERY, SEARCH, run_case
from agents.lqg import loop_frequency_response, loop_margins
from agents.splits import split_cases
from flutter_env.plots import PAGE_WIDTH, figure, figure_legend, panel_handles, save, styled

__all__ = ["evaluation_figures", "LOOP_POINT", "HISTORY_CONTROLLERS", "PROFILE_THRESHOLDS"]

# The design point of the schedule whose loop is drawn: near the ground, above the flutter speed.
LOOP_POINT = (2.0, 0.5)
HISTORY_CONTROLLERS = ("open_loop", "velocity_feedback", "gain_scheduled_lqg", "ppo", "residual_ppo", "bc_ppo")
PROFILE_THRESHOLDS = np.linspace(0.0, 1.0, 51)
# one colour and marker per controller in every figure
COLOURS = {
    "open_loop": "black",
    "velocity_feedback": "C1",
    "lqg": "C4",
    "gain_scheduled_lqg": "C0",
    "gain_scheduled_lqg_told": "C9",
    "phased_lqg": "teal",
    "gain_scheduled_mpc": "navy",
    "mpc_bc_ppo": "limegreen",
    "informed_ppo": "deeppink",
    "ppo": "C3",
    "residual_ppo": "C5",
    "bc_ppo": "C6",
    "sac": "C2",
    "recurrent_ppo": "C8",
    "ppo_dr": "indigo",
    "residual_ppo_dr": "goldenrod",
    "ppo_full_dr": "darkslategray",
    "residual_ppo_full_dr": "olive",
    "phased_residual_ppo": "maroon",
}
MARKERS = {"open_loop": "o", "velocity_feedback": "s", "lqg": "v", "gain_scheduled_lqg": "D",
           "gain_scheduled_lqg_told": "d", "ppo": "^", "residual_ppo": "P",
           "bc_ppo": "X", "sac": "*", "recurrent_ppo": "h", "ppo_dr": "<",
           "residual_ppo_dr": ">", "ppo_full_dr": "8", "residual_ppo_full_dr": "H",
           "phased_residual_ppo": "p", "phased_lqg": "x", "informed_ppo": "1",
           "gain_scheduled_mpc": "+", "mpc_bc_ppo": "2"}  # fmt: skip


def _style(name: str) -> dict:
    base = name.split("@")[0].split(" (")[0]  # a seed or a group of seeds: its algorithm's style
    return {"color": COLOURS.get(base, "C7"), "marker": MARKERS.get(base, "p")}


def _height_label(h: float | None) -> str:
    return "free air" if h is None else f"H = {h:g} c"


@styled
def evaluation_figures(result: BenchmarkResult, controllers: dict[str, dict[str, Controller]], out: Path) -> list[Path]:
    """Write the figures of ``result`` (PNG + PDF); returns the PNGs' paths."""
    paths = [out / "performance_profiles.png", out / "control_histories.png"]
    _profiles(result, paths[0])
    _histories(result, controllers, paths[1])
    if result.envelope:
        paths.append(out / "flutter_map.png")
        _flutter_map(result, paths[-1])
    scheduled = controllers.get("realistic", {}).get("gain_scheduled_lqg")
    if scheduled is not None:
        paths.append(out / "lqg_loop.png")
        _loop(scheduled, paths[-1])
    return paths


def _profiles(result: BenchmarkResult, path: Path) -> None:
    from agents.aggregates import performance_profile

    tiers = list(result.tiers)
    fig, axes = figure(PAGE_WIDTH, 3.2, 1, len(tiers), sharey=True)
    for ax, tier in zip(axes[0], tiers):
        names = [n for n in result.summary_names(tier) if n != "open_loop"]
        profiles = performance_profile({n: result.matrix(tier, n) for n in names}, PROFILE_THRESHOLDS)
        for name in names:
            profile, low, high = profiles[name]
            style = _style(name)
            ax.plot(PROFILE_THRESHOLDS, profile, color=style["color"], lw=1.0, label=label(name))
            ax.fill_between(PROFILE_THRESHOLDS, low, high, color=style["color"], alpha=0.15, lw=0)
        ax.set(title=f"{tier} tier", xlabel="normalised score $\\tau$", xlim=(0, 1), ylim=(0, 1.02))
    axes[0, 0].set_ylabel(r"share of runs with score $> \tau$")
    figure_legend(fig, *panel_handles(axes))  # each tier's panel shows its own learned algorithms
    save(fig, path)


def _histories(result: BenchmarkResult, controllers: dict, path: Path) -> None:
    tiers = list(result.tiers)
    fig, axes = figure(PAGE_WIDTH, 5.0, 3, len(tiers), sharex=True)
    jobs = []
    for tier in tiers:
        case = next(c for c in split_cases("validation", tier) if c.category != "no_flutter")
        learned: dict[str, str] = {}  # the first policy of each learned algorithm
        for name in controllers[tier]:
            learned.setdefault(name.split("@")[0], name)
        for base in HISTORY_CONTROLLERS:
            if base in learned:
                jobs.append((tier, learned[base], case))
    runs = Parallel(n_jobs=-1)(
        delayed(run_case)(controllers[tier][name], tier, case, case.seeds[0], result.steps) for tier, name, case in jobs
    )
    for (tier, name, case), run in zip(jobs, runs):
        column = tiers.index(tier)
        s = np.arange(len(run.theta)) * run.step
        colour = _style(name)["color"]
        axes[0, column].plot(s, run.theta, lw=0.7, color=colour, label=label(name))
        axes[1, column].plot(s, run.h, lw=0.7, color=colour)
        axes[2, column].plot(s[1:], run.moment, lw=0.7, color=colour)
        axes[0, column].set_title(f"{tier}: {case.describe()}", fontsize=7)
    fig.supxlabel("reduced time $s$ (semichords)")  # the columns share their time axis
    for column in range(len(tiers)):  # each column has its own scale, so each its own labels
        axes[0, column].set_ylabel(r"pitch $\theta$ (rad)")
        axes[1, column].set_ylabel("plunge $h$ (chords)")
        axes[2, column].set_ylabel("delivered moment $C_m$")
    handles, labels = panel_handles(axes[0])  # each tier's column shows its own learned policies
    figure_legend(fig, handles, labels, most=len(labels))
    save(fig, path)


def _flutter_map(result: BenchmarkResult, path: Path) -> None:
    tiers = list(dict.fromkeys(e.tier for e in result.envelope))
    fig, axes = figure(PAGE_WIDTH, 2.9, 1, len(tiers), sharey=True)
    for ax, tier in zip(axes[0], tiers):
        rows = [e for e in result.envelope if e.tier == tier]
        heights = list(dict.fromkeys(e.height for e in rows))
        x = {h: 0.0 if h is None else 1.0 / h for h in heights}
        names = list(dict.fromkeys(e.controller for e in rows))
        for k, name in enumerate(names):
            mine = sorted((e for e in rows if e.controller == name), key=lambda e: x[e.height])
            shift = 0.03 * (k - (len(names) - 1) / 2)  # side by side, so that equal values stay visible
            xs = np.array([x[e.height] for e in mine]) + shift
            style = _style(name)
            recovery = np.array([RECOVERY.start if e.recovery_speed is None else e.recovery_speed for e in mine])
            flutter = np.array([SEARCH.stop if e.flutter_speed is None else e.flutter_speed for e in mine])
            # by algorithm: each tier shows its own released seed, in its algorithm's style
            algorithm = name.split("@")[0]
            ax.plot(xs, recovery, color=style["color"], marker=style["marker"], ms=3.5, lw=1.0, label=label(algorithm))
            ax.plot(xs, flutter, color=style["color"], marker=style["marker"], ms=3.5, lw=0.7, ls=":",
                    mfc="none")  # fmt: skip
        ax.set_xticks(sorted(x.values()), [_height_label(h).replace("H = ", "") for h in sorted(x, key=lambda h: x[h])])
        ax.set(title=f"{tier} tier", xlabel="height $H$ (chords; axis linear in $1/H$)")
        ax.set_ylim(RECOVERY.start - 0.1, SEARCH.stop + 0.15)
    axes[0, 0].set_ylabel("reduced speed $V$")
    legend: dict[str, object] = {}  # every panel's controllers, each once: label -> handle
    for ax in axes[0]:
        legend.update(zip(*reversed(ax.get_legend_handles_labels())))
    labels, handles = list(legend), list(legend.values())
    (solid,) = axes[0, 0].plot([], [], color="gray", lw=1.0)
    (dotted,) = axes[0, 0].plot([], [], color="gray", lw=0.7, ls=":", marker="o", mfc="none", ms=3.5)
    handles += [solid, dotted]
    labels += ["recovery speed (0.2 rad, 10 periods)", f"flutter speed (0.02 rad; {SEARCH.stop:g}: none below)"]
    figure_legend(fig, handles, labels, most=3)
    save(fig, path)


def _loop(controller, path: Path) -> None:
    schedule = controller.schedule
    v, h = LOOP_POINT
    i, j = schedule.speeds.index(v), schedule.inverse_heights.index(1.0 / h)
    design = schedule.designs[i][j]
    margins = loop_margins(design)
    frequencies = np.geomspace(1e-3, np.pi / design.step, 2000)
    loop = loop_frequency_response(design, frequencies)
    fig, axes = figure(PAGE_WIDTH, 2.9, 1, 3)
    nyquist, magnitude, phase = axes[0]
    nyquist.plot(loop.real, loop.imag, lw=0.9, label=r"$L(e^{i\omega\Delta s})$, $\omega > 0$")
    nyquist.plot(loop.real, -loop.imag, lw=0.6, ls=":", color="C0", label=r"$\omega < 0$")
    nyquist.plot([-1], [0], "rx", label="critical point $-1$")
    reach = 1.1 * float(np.max(np.abs(loop)))
    nyquist.set(xlim=(-reach, reach), ylim=(-reach, reach), xlabel="real part", ylabel="imaginary part")
    nyquist.set_title("Nyquist")
    nyquist.set_aspect("equal")
    fig.legend(*nyquist.get_legend_handles_labels(), loc="outside lower center", ncols=3)
    magnitude.semilogx(frequencies, 20 * np.log10(np.abs(loop)), lw=0.9)
    magnitude.axhline(0, color="gray", lw=0.6)
    magnitude.set(xlabel=r"frequency $\omega$ (1/semichord)", ylabel="loop gain (dB)", title="Bode magnitude")
    phase.semilogx(frequencies, np.degrees(np.angle(loop)), lw=0.9)  # wrapped to (-180, 180]
    phase.set(xlabel=r"frequency $\omega$ (1/semichord)", ylabel="loop phase (degrees)", title="Bode phase",
              ylim=(-180, 180), yticks=(-180, -90, 0, 90, 180))  # fmt: skip
    fig.suptitle(
        f"Gain-scheduled LQG, realistic tier, design point V = {v:g}, H = {h:g} c (loop broken at the plant input)\n"
        f"stable for loop gains {margins.gain_lower:.2f} to {margins.gain_upper:.2f}, phase margin "
        f"{margins.phase:.0f}°, delay margin {margins.delay:.2f} semichords"
    )
    save(fig, path)
