"""Figures of the benchmark (``python -m agents.evaluate --plots``), drawn from its result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from agents.controllers import Controller
from agents.episodes import SEARCH, run_episode
from agents.lqg import loop_frequency_response, loop_margins
from flutter_env.envs.tiers import TIERS
from flutter_env.plots import PAGE_WIDTH, figure, save, styled

__all__ = ["evaluation_figures", "LOOP_POINT"]

# The design point of the schedule whose loop is drawn: near the ground, above the flutter speed.
LOOP_POINT = (2.0, 0.5)
NAMES = {
    "open_loop": "open loop",
    "velocity_feedback": "velocity feedback",
    "lqg": "single-point LQG",
    "gain_scheduled_lqg": "gain-scheduled LQG",
    "ppo": "PPO",
}


def _height_label(h: float | None) -> str:
    return "free air" if h is None else f"H = {h:g}"


@styled
def evaluation_figures(result: dict, controllers: dict[str, dict[str, Controller]], out: Path) -> list[Path]:
    """Write ``control_histories``, ``tier_returns``, ``flutter_map`` and ``lqg_loop`` (PNG + PDF)."""
    paths = [out / "control_histories.png", out / "tier_returns.png", out / "flutter_map.png"]
    _histories(result, controllers, paths[0])
    _returns(result, paths[1])
    _flutter_map(result, paths[2])
    scheduled = controllers.get("realistic", {}).get("gain_scheduled_lqg")
    if scheduled is not None:
        paths.append(out / "lqg_loop.png")
        _loop(scheduled, paths[-1])
    return paths


def _histories(result: dict, controllers: dict, path: Path) -> None:
    tiers = list(result["tiers"])
    v, h = result["design_point"]["V"], result["design_point"]["H"]
    fig, axes = figure(PAGE_WIDTH, 5.0, 3, len(tiers), sharex=True, sharey="row")
    jobs = [(tier, name) for tier in tiers for name in controllers[tier]]
    episodes = Parallel(n_jobs=-1)(
        delayed(run_episode)(controllers[tier][name], tier, v, h, 0, result["steps"], start="auto")
        for tier, name in jobs
    )
    runs = dict(zip(jobs, episodes))
    for column, tier in enumerate(tiers):
        for name in controllers[tier]:
            run = runs[(tier, name)]
            s = np.arange(len(run["theta"])) * 2.0 / run["n_elements"]
            axes[0, column].plot(s, run["theta"], lw=0.8, label=NAMES[name])
            axes[1, column].plot(s, run["h"], lw=0.8)
            axes[2, column].plot(s[1:], run["moment"], lw=0.8)
        axes[0, column].set_title(f"{tier} tier, V = {v:g}, H = {h:g} c")
        axes[2, column].set_xlabel("reduced time $s$ (semichords)")
    axes[0, 0].set_ylabel(r"pitch $\theta$ (rad)")
    axes[1, 0].set_ylabel("plunge $h$ (chords)")
    axes[2, 0].set_ylabel("delivered moment $C_m$")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper center", ncols=len(labels))
    save(fig, path)


def _returns(result: dict, path: Path) -> None:
    tiers = list(result["tiers"])
    fig, axes = figure(PAGE_WIDTH, 1.2 + 1.1 * len(tiers), len(tiers), 1)
    image = None
    for ax, tier in zip(axes[:, 0], tiers):
        cases = result["tiers"][tier]["cases"]
        names = list(dict.fromkeys(c["controller"] for c in cases))
        cells = list(dict.fromkeys((c["V"], c["H"]) for c in cases))
        values = np.full((len(names), len(cells)), np.nan)
        for c in cases:
            values[names.index(c["controller"]), cells.index((c["V"], c["H"]))] = c["summary"]["return"]["mean"]
        ax.grid(False)
        image = ax.imshow(values, vmin=0, vmax=result["steps"], cmap="viridis", aspect="auto")
        for (i, j), value in np.ndenumerate(values):
            ax.text(
                j, i, f"{value:.0f}", ha="center", va="center", fontsize=6, color="white" if value < 1200 else "black"
            )
        ax.set_yticks(range(len(names)), [NAMES[n] for n in names])
        ax.set_xticks(range(len(cells)), [f"V = {v:g}\n{_height_label(h)}" for v, h in cells])
        ax.set(title=f"{tier} tier ({TIERS[tier].id})", xlabel="operating point", ylabel="controller")
    colorbar = fig.colorbar(image, ax=list(axes[:, 0]))
    colorbar.set_label(f"mean episode return ({result['seeds']} seeds, max {result['steps']})")
    save(fig, path)


def _flutter_map(result: dict, path: Path) -> None:
    tiers = [t for t in result["tiers"] if result["tiers"][t]["flutter_speeds"]]
    fig, axes = figure(PAGE_WIDTH, 2.8, 1, len(tiers), sharey=True)
    for ax, tier in zip(axes[0], tiers):
        rows = result["tiers"][tier]["flutter_speeds"]
        heights = list(dict.fromkeys(r["H"] for r in rows))
        x = np.array([0.0 if h is None else 1.0 / h for h in heights])
        order = np.argsort(x)
        for name in dict.fromkeys(r["controller"] for r in rows):
            speeds = [
                next(r["flutter_speed"] for r in rows if r["controller"] == name and r["H"] == h) for h in heights
            ]
            y = np.array([SEARCH.stop if v is None else v for v in speeds])
            style = {"color": "black", "ls": "--"} if name == "open_loop" else {}
            label = "open loop: $V_c(H)$" if name == "open_loop" else NAMES[name]
            (line,) = ax.plot(x[order], y[order], marker="o", ms=3, lw=1.0, label=label, **style)
            beyond = [i for i in order if speeds[i] is None]
            ax.plot(x[beyond], y[beyond], ls="none", marker="^", ms=6, color=line.get_color())
        ax.set_xticks(np.sort(x), [_height_label(heights[i]).replace("H = ", "") for i in order])
        ax.set(title=f"{tier} tier", xlabel="height $H$ (chords; axis linear in $1/H$)")
    axes[0, 0].set_ylabel("closed-loop flutter speed $V$")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    (beyond,) = axes[0, 0].plot([], [], ls="none", marker="^", ms=6, color="gray")
    handles.append(beyond)
    labels.append(f"still damped at V = {SEARCH.stop:g} (end of the search)")
    fig.legend(handles, labels, loc="outside upper center", ncols=3)
    save(fig, path)


def _loop(controller, path: Path) -> None:
    schedule = controller.schedule
    v, h = LOOP_POINT
    i, j = schedule.speeds.index(v), schedule.inverse_heights.index(1.0 / h)
    design = schedule.designs[i][j]
    margins = loop_margins(design)
    frequencies = np.geomspace(1e-3, np.pi / design.step, 2000)
    loop = loop_frequency_response(design, frequencies)
    fig, axes = figure(PAGE_WIDTH, 2.6, 1, 3)
    nyquist, magnitude, phase = axes[0]
    nyquist.plot(loop.real, loop.imag, lw=0.9, label=r"$L(e^{i\omega\Delta s})$, $\omega > 0$")
    nyquist.plot(loop.real, -loop.imag, lw=0.6, ls=":", color="C0", label=r"$\omega < 0$")
    nyquist.plot([-1], [0], "rx", label="critical point $-1$")
    reach = 1.1 * float(np.max(np.abs(loop)))
    nyquist.set(xlim=(-reach, reach), ylim=(-reach, reach), xlabel="real part", ylabel="imaginary part")
    nyquist.set_title("Nyquist")
    nyquist.set_aspect("equal")
    nyquist.legend(loc="lower right", fontsize=6)
    magnitude.semilogx(frequencies, 20 * np.log10(np.abs(loop)), lw=0.9)
    magnitude.axhline(0, color="gray", lw=0.6)
    magnitude.set(xlabel=r"frequency $\omega$ (rad per semichord)", ylabel="loop gain (dB)", title="Bode magnitude")
    phase.semilogx(frequencies, np.degrees(np.unwrap(np.angle(loop))), lw=0.9)
    phase.set(xlabel=r"frequency $\omega$ (rad per semichord)", ylabel="loop phase (degrees)", title="Bode phase")
    fig.suptitle(
        f"Gain-scheduled LQG, realistic tier, design point V = {v:g}, H = {h:g} c (loop broken at the plant input)\n"
        f"stable for loop gains {margins.gain_lower:.2f} to {margins.gain_upper:.2f}, phase margin "
        f"{margins.phase:.0f}°, delay margin {margins.delay:.2f} semichords"
    )
    save(fig, path)
