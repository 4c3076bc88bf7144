"""The paper's figures, regenerated (matplotlib, PNG, off-screen).

``onset_figures`` draws what an onset sweep found and runs the few extra simulations the
figures need: response histories, phase planes, LCO amplitude against speed, V_c against height
and x0, loads and work over one near-ground LCO cycle against the same motion imposed far from
the ground, wake shapes and disturbance-velocity fields.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from flutter_env.analysis import last_cycle
from flutter_env.params import Flow, InitialState, Plate
from flutter_env.simulation import History, Simulation, recorded_motion
from flutter_env.stability import SweepSettings, critical_speeds, imposed_motion_comparison, limit_cycle
from flutter_env.theodorsen import flutter_solution

__all__ = ["onset_figures", "figure", "save"]

# What the figures simulate, following the paper's figures. Speeds are offsets from each height's
# damping-crossing V_c; lengths are semichords of travel.
HISTORY_OFFSETS = (-0.05, 0.03)  # Figs. 5, 6, 9, 10: a decaying and a growing response
HISTORY_LENGTH = 2500.0  # long enough for the growing response to settle on its LCO
LCO_OFFSET = 0.05  # Figs. 7, 13-17: a developed LCO clear of the onset
PHASE_PLANE_PITCHES = (0.05, 0.15, 0.225, 0.25)  # Fig. 7: initial pitches (rad) inside and near the cycle
PHASE_PLANE_LENGTH = 1500.0
AMPLITUDE_OFFSETS = (0.01, 0.02, 0.04, 0.06, 0.08)  # Fig. 8: LCO amplitude against speed
HEIGHT_STUDY_SPEED = 2.1  # Fig. 11: the paper's LCO at V = 2.1 against height
WORK_HEIGHT = 0.5  # Figs. 13-17 use the height nearest to the paper's H = 0.5
WAKE_STEPS = 12000  # steps run before the wake snapshots: a developed cycle and wake
X0_VALUES = (0.1, 0.15, 0.2, 0.25, 0.3)  # Fig. 12: centre-of-mass positions (semichords)


def figure(width: float = 8.0, height: float = 4.5, rows: int = 1, cols: int = 1, sharex: bool = False):
    """An off-screen figure (no pyplot state) and its ``(rows, cols)`` axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, sharex=sharex)
    return fig, axes


def save(fig, path: Path) -> None:
    """Write ``path`` (PNG, or the suffix given) and a vector PDF beside it."""
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path.with_suffix(path.suffix or ".png"))
    fig.savefig(path.with_suffix(".pdf"))


def _label(h: float | None) -> str:
    return "no ground" if h is None else f"H = {h:g}"


def _run(plate: Plate, v: float, h: float | None, theta0: float, steps: int, n: int) -> History:
    sim = Simulation(plate, Flow(reduced_speed=v, height=h, n_elements=n, initial=InitialState(theta=theta0)))
    return sim.run(steps)


def _velocity_grid(sim: Simulation, ground: bool) -> tuple[np.ndarray, ...]:
    x, z = np.meshgrid(np.linspace(-0.6, 2.5, 26), np.linspace(0.02, 1.1, 12))
    if not ground:  # the same box around the plate
        z = z - 0.56 + sim.plate_points(2)[:, 1].mean()
    u, w = sim.induced_velocity(x, z)
    return x, z, u, w


def _wake_snapshots(plate: Plate, v: float, height: float, n: int, steps: int, phases: int = 8) -> list:
    """Plate, wake and disturbance velocity at ``phases`` instants of one cycle, near the ground
    and with the same motion imposed far from it."""
    near = Simulation(plate, Flow(reduced_speed=v, height=height, n_elements=n))
    history = near.run(steps)
    cycle = last_cycle(history.theta)
    period = cycle.stop - cycle.start - 1
    replay = [
        Simulation(plate, Flow(reduced_speed=v, height=height, n_elements=n)),
        Simulation(plate, Flow(reduced_speed=v, height=None, n_elements=n), motion=recorded_motion(history)),
    ]
    for sim in replay:
        sim.run(cycle.start)
    shots = []
    for _ in range(phases):
        shots.append(
            [
                (sim.plate_points(2), sim.wake_positions, sim.wake_circulation, _velocity_grid(sim, i == 0))
                for i, sim in enumerate(replay)
            ]
        )
        for sim in replay:
            sim.run(period // phases)
    return shots


def onset_figures(result: dict, plate: Plate, out: Path, n_jobs: int = -1) -> list[Path]:
    """Write the figures for an onset sweep's ``result`` into ``out``; return their paths."""
    n = int(result["settings"]["n_elements"])
    out = Path(out)
    paths: list[Path] = []
    found = [r for r in result["results"] if r["V_c_damping"] is not None]

    # damping against speed, with the fitted crossings
    fig, ax = figure()
    for r in result["results"]:
        pts = r["coarse"] + r.get("growth_rates", [])
        pts = sorted((p["V"], p["rate"]) for p in pts if math.isfinite(p["rate"]))
        ax[0, 0].plot(*zip(*pts), "o-", label=_label(r["H"]))
    ax[0, 0].axhline(0.0, color="black", lw=0.8)
    ax[0, 0].axvline(result["theodorsen"]["V_c"], color="gray", ls="--", label="Theodorsen V_c")
    ax[0, 0].set(xlabel="reduced speed V", ylabel="growth rate per semichord", title="Small-amplitude damping")
    ax[0, 0].legend()
    save(fig, out / "damping.png")
    paths.append(out / "damping.png")

    # response histories below and above onset (Figs. 5, 6, 9, 10)
    cases = [(r["H"], r["V_c_damping"] + HISTORY_OFFSETS[0], r["V_c_damping"] + HISTORY_OFFSETS[1]) for r in found]
    steps = int(HISTORY_LENGTH * n / 2)
    runs = Parallel(n_jobs=n_jobs)(delayed(_run)(plate, v, h, 0.05, steps, n) for h, lo, hi in cases for v in (lo, hi))
    fig, axes = figure(10, 2.6 * len(cases), len(cases), 2)
    for i, (h, lo, hi) in enumerate(cases):
        for j, (v, hist) in enumerate(((lo, runs[2 * i]), (hi, runs[2 * i + 1]))):
            a = axes[i, j]
            a.plot(hist.s, hist.theta, label="theta (rad)", lw=0.8)
            a.plot(hist.s, hist.h, label="h (chords)", lw=0.8)
            a.set(title=f"{_label(h)}, V = {v:.3f}", xlabel="s (semichords)")
            a.legend(loc="upper right", fontsize=7)
    save(fig, out / "histories.png")
    paths.append(out / "histories.png")

    # phase planes from several initial pitches reaching the same LCO (Fig. 7)
    first = found[0]
    v7 = first["V_c_damping"] + LCO_OFFSET
    thetas0 = PHASE_PLANE_PITCHES
    steps = int(PHASE_PLANE_LENGTH * n / 2)
    runs = Parallel(n_jobs=n_jobs)(delayed(_run)(plate, v7, first["H"], t0, steps, n) for t0 in thetas0)
    fig, axes = figure(10, 2.6, 1, 4)
    for a, t0, hist in zip(axes[0], thetas0, runs):
        a.plot(hist.theta, hist.theta_rate, lw=0.4)
        a.set(title=f"theta0 = {t0}", xlabel="theta", ylabel="d theta / ds")
    fig.suptitle(f"Phase planes, {_label(first['H'])}, V = {v7:.3f}")
    save(fig, out / "phase_planes.png")
    paths.append(out / "phase_planes.png")

    # LCO amplitude against speed (Fig. 8) with the supercritical parabola through V_c
    grid = [(r["H"], r["V_c_damping"] + d) for r in found for d in AMPLITUDE_OFFSETS]
    cycles = Parallel(n_jobs=n_jobs)(delayed(limit_cycle)(v, h, plate, n) for h, v in grid)
    fig, ax = figure()
    for r in found:
        pts = [
            (c.reduced_speed, c.pitch_amplitude)
            for (h, _), c in zip(grid, cycles)
            if h == r["H"] and not c.ground_strike
        ]
        line = ax[0, 0].plot(*zip(*pts), "o", label=_label(r["H"]))[0] if pts else None
        if pts and r["V_c_eq12"] is not None:
            v_fit = np.linspace(r["V_c_damping"], max(p[0] for p in pts), 50)
            a2 = np.polyfit([p[0] - r["V_c_damping"] for p in pts[:2]], [p[1] ** 2 for p in pts[:2]], 1)[0]
            ax[0, 0].plot(
                v_fit, np.sqrt(np.maximum(a2 * (v_fit - r["V_c_damping"]), 0)), "--", color=line.get_color(), lw=0.8
            )
    ax[0, 0].set(
        xlabel="reduced speed V",
        ylabel="LCO pitch amplitude (rad)",
        title="Limit-cycle amplitude (dashed: a^2 ~ V - V_c)",
    )
    ax[0, 0].legend()
    save(fig, out / "lco_amplitude.png")
    paths.append(out / "lco_amplitude.png")

    # V_c and the LCO pitch amplitude at V = 2.1 against height (Fig. 11)
    grounded = [r for r in found if r["H"] is not None]
    if grounded:
        at21 = Parallel(n_jobs=n_jobs)(delayed(limit_cycle)(HEIGHT_STUDY_SPEED, r["H"], plate, n) for r in grounded)
        fig, axes = figure(10, 3.5, 1, 2)
        hs = [r["H"] for r in grounded]
        axes[0, 0].plot(hs, [r["V_c_damping"] for r in grounded], "o-", label="time domain")
        far = [r for r in found if r["H"] is None]
        if far:
            axes[0, 0].axhline(far[0]["V_c_damping"], color="gray", ls="--", label="no ground")
        axes[0, 0].set(xlabel="H (chords)", ylabel="V_c", title="Critical speed")
        axes[0, 0].legend()
        axes[0, 1].plot(hs, [c.pitch_amplitude for c in at21], "o-")
        for hh, c in zip(hs, at21):
            if c.ground_strike:
                axes[0, 1].annotate("ground strike", (hh, c.pitch_amplitude), fontsize=7)
        axes[0, 1].set(xlabel="H (chords)", ylabel="pitch amplitude (rad)", title=f"LCO at V = {HEIGHT_STUDY_SPEED:g}")
        save(fig, out / "height.png")
        paths.append(out / "height.png")

    # loads over one cycle near the ground and imposed far from it; work per cycle (Figs. 13, 14)
    near_h = min((r["H"] for r in grounded), default=None, key=lambda x: abs(x - WORK_HEIGHT))
    if near_h is not None:
        v_w = next(r["V_c_damping"] for r in grounded if r["H"] == near_h) + LCO_OFFSET
        near, far, cycle, works = imposed_motion_comparison(plate, v_w, near_h, n)
        fig, axes = figure(10, 6, 2, 2)
        for col, (hist, w, name) in enumerate(
            ((near, works[0], f"near ground (H = {near_h:g})"), (far, works[1], "far, same motion"))
        ):
            axes[0, col].plot(hist.s[cycle] - hist.s[cycle][0], hist.cn[cycle], label="C_n")
            axes[0, col].plot(hist.s[cycle] - hist.s[cycle][0], hist.cm[cycle], label="C_m")
            axes[0, col].set(title=name, xlabel="s over one cycle")
            axes[0, col].legend()
            axes[1, col].plot(
                hist.h[cycle],
                hist.cn[cycle] * np.cos(hist.theta[cycle]),
                label=f"C_n cos(theta) vs h: W = {w.lift:+.4f}",
            )
            axes[1, col].plot(hist.theta[cycle], hist.cm[cycle], label=f"C_m vs theta: W = {w.moment:+.4f}")
            axes[1, col].set(title=f"net work {w.net:+.4f}", xlabel="h (chords) / theta (rad)")
            axes[1, col].legend(fontsize=7)
        save(fig, out / "work_per_cycle.png")
        paths.append(out / "work_per_cycle.png")

        # wake shapes over one cycle (Fig. 15) and disturbance velocity (Fig. 17)
        shots = _wake_snapshots(plate, v_w, near_h, n, WAKE_STEPS)
        fig, axes = figure(10, 1.4 * len(shots), len(shots), 2)
        for k, pair in enumerate(shots):
            for col, (plate_xy, wake, gamma, _) in enumerate(pair):
                a = axes[k, col]
                a.scatter(wake[:, 0], wake[:, 1], s=3, c=np.where(gamma >= 0, "tab:blue", "tab:red"), linewidths=0)
                a.plot(plate_xy[:, 0], plate_xy[:, 1], "k", lw=2)
                if col == 0:
                    a.axhline(0.0, color="saddlebrown")
                a.set_xlim(-0.5, 6.0)
                a.set_aspect("equal", adjustable="datalim")
                a.set_xticks([])
        axes[0, 0].set_title(f"near the ground (H = {near_h:g}, V = {v_w:.3f}), eighths of a cycle")
        axes[0, 1].set_title("same motion, far from the ground")
        save(fig, out / "wake_shapes.png")
        paths.append(out / "wake_shapes.png")

        fig, axes = figure(10, 6, 2, 2)
        for row, k in enumerate((len(shots) // 4, 3 * len(shots) // 4)):
            for col, (plate_xy, _, _, (x, z, u, w)) in enumerate(shots[k]):
                axes[row, col].quiver(x, z, u, w, scale=3.0, width=0.002)
                axes[row, col].plot(plate_xy[:, 0], plate_xy[:, 1], "k", lw=2)
                if col == 0:
                    axes[row, col].axhline(0.0, color="saddlebrown")
                axes[row, col].set_aspect("equal")
                axes[row, col].set_title(
                    ("near ground" if col == 0 else "far") + f", {'1/4' if row == 0 else '3/4'} cycle"
                )
        save(fig, out / "velocity_field.png")
        paths.append(out / "velocity_field.png")

    # V_c against x0, time domain beside Theodorsen (Fig. 12)
    x0s = X0_VALUES
    heights = [r["H"] for r in found][:2]
    fig, ax = figure()
    settings = SweepSettings(n_elements=n)
    plates = [Plate(**{**_plate_dict(plate), "x0": x}) for x in x0s]
    speeds = [critical_speeds(p, heights, settings, n_jobs=n_jobs) for p in plates]
    for j, h in enumerate(heights):
        ax[0, 0].plot(
            x0s,
            [fits[j].V_c if j in fits else np.nan for _, _, fits, *_ in speeds],
            "o-",
            label=f"time domain, {_label(h)}",
        )
    ax[0, 0].plot(x0s, [flutter_solution(p).V_c for p in plates], "k--", label="Theodorsen")
    ax[0, 0].set(
        xlabel="x0 (semichords aft of the elastic axis)",
        ylabel="V_c",
        title="Critical speed against the centre of mass",
    )
    ax[0, 0].legend()
    save(fig, out / "x0.png")
    paths.append(out / "x0.png")
    return paths


def _plate_dict(plate: Plate) -> dict:
    import dataclasses

    return dataclasses.asdict(plate)
