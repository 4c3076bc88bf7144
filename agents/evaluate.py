"""Evaluate controllers on the same seeds and starting LCOs: ``python -m agents.evaluate``.

For every controller and every (V, H) of the grid where the open-loop plate settles on a limit
cycle, each episode starts from the same developed LCO (same seed, same phase) and runs
``--steps`` steps with the controller. Reported (``--json`` prints one object):

* ``pitch_amplitude``, ``plunge_amplitude``: half the peak-to-peak over the last fifth of the run;
* ``pitch_reduction``, ``plunge_reduction``: 1 - amplitude / open-loop amplitude;
* ``time_to_suppress``: semichords (and ``cycles_to_suppress``: open-loop flutter periods) until
  |theta| stays below 5 % of the open-loop pitch amplitude; ``None`` if it never does;
* ``rms_moment``, ``peak_moment`` (control moment coefficients), ``saturation`` (fraction of steps
  at the action bound), ``ground_strike``, ``termination``;
* per height, ``flutter_speed``: the lowest V of ``--flutter-speeds`` at which the closed loop,
  started from a 0.05 rad disturbance, no longer returns to rest (|theta| < 0.005 at the end).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from joblib import delayed

from agents.controllers import LQG, Controller, OpenLoop, PPOController, VelocityFeedback
from agents.linear_model import identify
from flutter_env import InitialState, cli
from flutter_env.analysis import period_in_samples
from flutter_env.clusters import run_all
from flutter_env.envs import PlateFlutterGroundEnv
from flutter_env.envs.lco_cache import NoLimitCycle
from flutter_env.plots import PAGE_WIDTH, figure, save, styled
from flutter_env.progress import duration

__all__ = ["build_controllers", "episode_metrics", "evaluate_grid", "main", "DESIGN_POINT", "VELOCITY_GAINS"]

DESIGN_POINT = (1.95, 0.5)  # (V, H) where the LQG's model is identified and the gains were tuned
VELOCITY_GAINS = (2.0, -4.0)  # pitch-rate and plunge-rate gains, tuned by tune_velocity_feedback()
DEFAULT_POLICY = Path(__file__).parent / "policy"
# An episode must span several flutter cycles (about 150 steps each) for amplitudes and periods
MIN_STEPS = 600


# What evaluation.json's nulls mean (standard JSON has no Infinity).
CONVENTIONS = {
    "cycles_to_suppress": "null: the pitch never stays below 5 % of the open-loop amplitude",
    "time_to_suppress": "null: as cycles_to_suppress",
    "flutter_speed": "null: the closed loop returns to rest at every speed of the grid",
}


def build_controllers(policy: Path | None) -> dict[str, Controller]:
    """The baselines, and the PPO policy when ``policy`` holds one."""
    controllers: dict[str, Controller] = {
        "open_loop": OpenLoop(),
        "velocity_feedback": VelocityFeedback(*VELOCITY_GAINS),
        "lqg": LQG(identify(*DESIGN_POINT, length=1000)),
    }
    if policy is not None and (Path(policy) / "model.zip").exists():
        controllers["ppo"] = PPOController(policy)
    return controllers


def run_episode(
    controller: Controller,
    v: float,
    h: float,
    seed: int,
    steps: int,
    start: str = "lco",
    initial: InitialState | None = None,
) -> dict:
    """One controlled episode; the raw histories."""
    env = PlateFlutterGroundEnv(reduced_speed=v, height=h, start=start)
    options = {"initial_state": initial} if initial is not None else None
    obs, info = env.reset(seed=seed, options=options)
    controller.reset()
    theta, plunge, moment, saturated = [info["theta"]], [info["h"]], [], 0
    termination = None
    for _ in range(steps):
        action = controller.predict(obs)
        obs, _, terminated, _, info = env.step(action)
        theta.append(info["theta"])
        plunge.append(info["h"])
        moment.append(info["control_moment"])
        saturated += abs(float(action[0])) >= 0.999
        if terminated:
            termination = info["termination"]
            break
    return {
        "theta": np.array(theta),
        "h": np.array(plunge),
        "moment": np.array(moment),
        "saturated": saturated,
        "termination": termination,
        "n_elements": env.n_elements,
    }


def _amplitude(x: np.ndarray) -> float:
    tail = x[-max(len(x) // 5, 2) :]
    return 0.5 * float(tail.max() - tail.min())


def episode_metrics(run: dict, reference_pitch: float, reference_plunge: float, period: float) -> dict:
    """Metrics of one episode against the open-loop LCO (amplitudes and period in semichords)."""
    theta, moment = run["theta"], run["moment"]
    ds = 2.0 / run["n_elements"]
    above = np.nonzero(np.abs(theta) >= 0.05 * reference_pitch)[0]
    suppressed = above.size == 0 or above[-1] < len(theta) - 1 - max(int(period / ds), 1)
    time = (0.0 if above.size == 0 else (above[-1] + 1) * ds) if suppressed and run["termination"] is None else None
    pitch, plunge = _amplitude(theta), _amplitude(run["h"])
    return {
        "pitch_amplitude": pitch,
        "plunge_amplitude": plunge,
        "pitch_reduction": 1.0 - pitch / reference_pitch,
        "plunge_reduction": 1.0 - plunge / reference_plunge,
        "time_to_suppress": time,
        "cycles_to_suppress": None if time is None else time / period,
        "rms_moment": float(np.sqrt(np.mean(moment**2))) if moment.size else 0.0,
        "peak_moment": float(np.max(np.abs(moment))) if moment.size else 0.0,
        "saturation": run["saturated"] / max(moment.size, 1),
        "ground_strike": run["termination"] == "ground",
        "termination": run["termination"],
    }


def _cell(controllers: dict[str, Controller], v: float, h: float, seed: int, steps: int) -> list[dict]:
    """All controllers from the same developed LCO; where the open-loop motion reaches the ground
    before a cycle forms (or its cycle ends the episode), from the same 0.05 rad disturbance."""
    start, initial = "lco", None
    try:
        reference = run_episode(OpenLoop(), v, h, seed, steps)
    except NoLimitCycle as missing:
        if missing.reason == "decays":  # stable open loop: nothing to suppress
            return [{"V": v, "H": h, "controller": name, "skipped": str(missing)} for name in controllers]
        reference = None  # the growing motion fails before a cycle forms: start from a disturbance
    if reference is None or reference["termination"] is not None:
        start, initial = "disturbance", InitialState(theta=0.05)
        reference = run_episode(OpenLoop(), v, h, seed, steps, start=start, initial=initial)
    if reference["termination"] is None:
        ref_pitch, ref_plunge = _amplitude(reference["theta"]), _amplitude(reference["h"])
    else:  # measure against the open-loop motion up to its end
        ref_pitch = 0.5 * float(np.ptp(reference["theta"]))
        ref_plunge = 0.5 * float(np.ptp(reference["h"]))
    period = period_in_samples(reference["theta"]) * 2.0 / reference["n_elements"]
    rows = []
    for name, controller in controllers.items():
        run = (
            reference
            if name == "open_loop"
            else run_episode(controller, v, h, seed, steps, start=start, initial=initial)
        )
        rows.append(
            {
                "controller": name,
                "V": v,
                "H": h,
                "start": start,
                "open_loop_pitch_amplitude": ref_pitch,
                "open_loop_period": period,
                **episode_metrics(run, ref_pitch, ref_plunge, period),
            }
        )
    return rows


def _returns_to_rest(controller: Controller, v: float, h: float, steps: int) -> bool:
    run = run_episode(controller, v, h, 0, steps, start="disturbance", initial=InitialState(theta=0.05))
    return run["termination"] is None and float(np.max(np.abs(run["theta"][-max(len(run["theta"]) // 5, 2) :]))) < 0.005


def closed_loop_flutter_speed(controller: Controller, h: float, speeds: list[float], steps: int) -> float | None:
    """Lowest speed of ``speeds`` (ascending) at which the closed loop does not return to rest."""
    for v in speeds:
        if not _returns_to_rest(controller, v, h, steps):
            return v
    return None


def evaluate_grid(
    controllers: dict[str, Controller],
    speeds: list[float],
    heights: list[float],
    steps: int,
    flutter_speeds: list[float],
    seed: int = 0,
    n_jobs: int = -1,
    log_file: Path | None = None,
) -> dict:
    """Every controller at every (V, H) from its start, and each one's closed-loop flutter speed
    per height; progress on stderr (a bar in a terminal, lines elsewhere) and in ``log_file``."""
    grid = [delayed(_cell)(controllers, v, h, seed, steps) for h in heights for v in speeds]
    cells = run_all(grid, n_jobs, "evaluation grid", unit="cell", log_file=log_file)
    cases = [row for cell in cells for row in cell]
    jobs = [(name, h) for h in heights for name in controllers]
    searches = [delayed(closed_loop_flutter_speed)(controllers[name], h, flutter_speeds, steps) for name, h in jobs]
    found = run_all(searches, n_jobs, "closed-loop flutter speeds", unit="search", log_file=log_file)
    flutter = [{"controller": name, "H": h, "flutter_speed": v} for (name, h), v in zip(jobs, found)]
    return {
        "cases": cases,
        "flutter_speeds": flutter,
        "steps": steps,
        "seed": seed,
        "design_point": {"V": DESIGN_POINT[0], "H": DESIGN_POINT[1]},
        "velocity_gains": {"pitch": VELOCITY_GAINS[0], "plunge": VELOCITY_GAINS[1]},
    }


def tune_velocity_feedback(
    pitch_gains=(1.0, 2.0, 4.0, 8.0, 16.0), plunge_gains=(-4.0, -2.0, -1.0, 0.0), steps: int = 2000
):
    """Grid search of the velocity-feedback gains at the design point: smallest final pitch
    amplitude, ties broken by the lower RMS moment. Returns ``(pitch_gain, plunge_gain, table)``."""
    v, h = DESIGN_POINT
    table = []
    for kp in pitch_gains:
        for kh in plunge_gains:
            run = run_episode(VelocityFeedback(kp, kh), v, h, 0, steps)
            table.append((kp, kh, _amplitude(run["theta"]), float(np.sqrt(np.mean(run["moment"] ** 2)))))
    best = min(table, key=lambda row: (round(row[2], 4), row[3]))
    return best[0], best[1], table


def _print_table(result: dict) -> None:
    print(
        f"{'controller':18s} {'V':>5s} {'H':>4s} {'start':>11s} {'pitch red.':>10s} {'plunge red.':>11s} "
        f"{'cycles':>7s} {'rms M':>7s} {'peak M':>7s} {'sat.':>5s}  end"
    )
    for c in result["cases"]:
        if "skipped" in c:
            continue
        cycles = "-" if c["cycles_to_suppress"] is None else f"{c['cycles_to_suppress']:.1f}"
        print(
            f"{c['controller']:18s} {c['V']:5.2f} {c['H']:4.1f} {c['start']:>11s} "
            f"{c['pitch_reduction']:10.1%} {c['plunge_reduction']:11.1%} {cycles:>7s} "
            f"{c['rms_moment']:7.4f} {c['peak_moment']:7.4f} {c['saturation']:5.2f}  {c['termination'] or ''}"
        )
    skipped = sorted({(c["V"], c["H"], c["skipped"].split(";")[0]) for c in result["cases"] if "skipped" in c})
    for v, h, reason in skipped:
        print(f"skipped (V = {v:g}, H = {h:g}): {reason}")
    print("closed-loop flutter speed (lowest V that no longer returns to rest):")
    for f in result["flutter_speeds"]:
        found = "> grid" if f["flutter_speed"] is None else f["flutter_speed"]
        print(f"  {f['controller']:18s} H = {f['H']:g}: {found}")


@styled
def _plots(result: dict, controllers: dict[str, Controller], out: Path) -> None:
    v, h = DESIGN_POINT
    fig, grid = figure(PAGE_WIDTH, 5.0, 3, 1, sharex=True)
    axes = grid[:, 0]
    for name, controller in controllers.items():
        run = run_episode(controller, v, h, 0, result["steps"])
        s = np.arange(len(run["theta"])) * 2.0 / run["n_elements"]
        axes[0].plot(s, run["theta"], lw=0.8, label=name)
        axes[1].plot(s, run["h"], lw=0.8, label=name)
        axes[2].plot(s[1:], run["moment"], lw=0.8, label=name)
    axes[0].set(ylabel=r"pitch $\theta$ (rad)", title=f"Control from a developed LCO, V = {v}, H = {h} c")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center", ncols=len(controllers))
    axes[1].set(ylabel="plunge $h$ (chords)")
    axes[2].set(ylabel="control moment $C_m$", xlabel="reduced time $s$ (semichords)")
    save(fig, out / "control_histories.png")

    names = [n for n in controllers if n != "open_loop"]
    cases = [c for c in result["cases"] if "skipped" not in c]
    skipped = {(c["V"], c["H"]): c["skipped"].split(";")[0] for c in result["cases"] if "skipped" in c}
    speeds = sorted({c["V"] for c in result["cases"]})
    heights = sorted({c["H"] for c in result["cases"]})
    fig, grid = figure(PAGE_WIDTH, 2.4, 1, len(names), sharey=True)
    axes = grid[0]
    for ax, name in zip(axes, names):
        ax.grid(False)
        values = np.full((len(heights), len(speeds)), np.nan)
        for c in cases:
            if c["controller"] == name:
                values[heights.index(c["H"]), speeds.index(c["V"])] = 100 * c["pitch_reduction"]
        image = ax.imshow(values, origin="lower", vmin=0, vmax=100, cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(speeds)), [f"{x:g}" for x in speeds])
        ax.set_yticks(range(len(heights)), [f"{x:g}" for x in heights])
        ax.set(title=name, xlabel="reduced speed $V$")
        for (i, j), value in np.ndenumerate(values):
            if math.isfinite(value):
                text, colour = f"{value:.1f}", "white" if value < 60 else "black"
            else:
                text, colour = "no\nLCO", "gray"  # the open loop settles on no cycle there: no case to run
            ax.text(j, i, text, ha="center", va="center", fontsize=6, color=colour)
    axes[0].set_ylabel("height $H$ (chords)")
    colorbar = fig.colorbar(image, ax=list(axes))
    colorbar.set_label("pitch-amplitude reduction (%)")
    if skipped:
        fig.suptitle("Pitch-amplitude reduction from the developed LCO (no LCO: the open loop decays, not run)")
    save(fig, out / "reduction_maps.png")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--policy", type=Path, default=DEFAULT_POLICY, help="folder with model.zip (default: the committed policy)"
    )
    parser.add_argument("--speeds", type=cli.speed, nargs="+", default=[1.9, 1.95, 2.0, 2.1, 2.2])
    parser.add_argument("--heights", type=cli.positive_float, nargs="+", default=[0.3, 0.5, 1.0])
    parser.add_argument(
        "--steps", type=cli.positive_int, default=3000, help="steps per episode (150 steps ~ one flutter cycle)"
    )
    parser.add_argument(
        "--flutter-speeds", type=cli.speed, nargs="+", default=[round(1.9 + 0.05 * i, 2) for i in range(15)]
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=cli.n_jobs, default=-1)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plots", action="store_true", help="write figures to --out")
    parser.add_argument("--out", type=Path, default=Path("runs/evaluation"))
    args = parser.parse_args(argv)
    if args.steps < MIN_STEPS:
        parser.error(f"--steps must be at least {MIN_STEPS} (the metrics need several flutter cycles)")
    if not (args.policy / "model.zip").exists():
        parser.error(f"--policy {args.policy}: no model.zip there (train one with train.py)")
    start = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    controllers = build_controllers(args.policy)
    result = evaluate_grid(
        controllers,
        args.speeds,
        args.heights,
        args.steps,
        sorted(args.flutter_speeds),
        seed=args.seed,
        n_jobs=args.jobs,
        log_file=args.out / "evaluate.log",
    )
    result["conventions"] = CONVENTIONS
    if args.plots:
        _plots(result, controllers, args.out)
    (args.out / "evaluation.json").write_text(cli.to_json(result, indent=2))
    if args.json:
        print(cli.to_json(result))
    else:
        _print_table(result)
        print(f"({duration(time.perf_counter() - start)}; results in {args.out})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
