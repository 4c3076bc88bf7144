"""Benchmark the controllers on every tier: ``python -m agents.evaluate``.

For each tier (``ideal`` = PlateFlutterGround-v0, ``realistic``, ``disturbed``; see
:mod:`flutter_env.envs.tiers`) and every (V, H) cell of the grid, every controller plays the same
``--seeds`` episodes of ``--steps`` steps (same seeds: the same start phases, sensor noise and
gusts) from the tier's ``"auto"`` start: the developed LCO, or the switch-on state of the growing
oscillation where the open loop reaches the ground first, or a disturbance where it decays.
Reported per case (:mod:`agents.metrics`; mean, spread, min and max over the seeds): the episode
return under the env's reward, RMS pitch and plunge over the fixed window, the oscillation about
the mean and the static offset over its last 30 semichords, flutter periods to settle (about the
rest point) and to suppress (``|theta| < 0.01`` for good), RMS and peak moment, saturation and
ground strikes. Also:

* per tier and height, the closed-loop flutter speed of every controller
  (:func:`agents.episodes.closed_loop_flutter_speed`, to 0.01, up to V = 4; it switches gusts
  off, so the disturbed tier's would be the realistic tier's and is not run again);
* the held-out set :data:`HELD_OUT` (operating points, plates and seeds that training never draws)
  on the realistic and disturbed tiers;
* the gain-scheduled LQG's loop margins at its design points.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path

from joblib import delayed

from agents.controllers import LQG, Controller, GainScheduledLQG, OpenLoop, PPOController, VelocityFeedback
from agents.episodes import closed_loop_flutter_speed, run_episode
from agents.linear_model import OUTPUTS, identify
from agents.lqg import GainSchedule, LQGWeights, build_schedule, design_lqg, loop_margins
from agents.metrics import episode_metrics, summarize
from flutter_env import Plate, cli
from flutter_env.analysis import period_in_samples
from flutter_env.clusters import run_all
from flutter_env.envs.tiers import TIERS
from flutter_env.progress import duration
from flutter_env.registration import MAX_EPISODE_STEPS

__all__ = [
    "build_controllers",
    "evaluate_cell",
    "evaluate_tiers",
    "main",
    "DESIGN_POINT",
    "VELOCITY_GAINS",
    "HELD_OUT",
    "HeldOutCase",
    "SCHEDULE_WEIGHTS",
]

DESIGN_POINT = (1.95, 0.5)  # (V, H) where the single-point LQG's model is identified and the gains were tuned
VELOCITY_GAINS = (2.0, -4.0)  # pitch-rate and plunge-rate gains, tuned by tune_velocity_feedback()
# The gain-scheduled LQG's control weight: with the reward's 0.1 the linear design saturates the
# lagging, rate-limited actuator from a switch-on state and strikes the ground at V = 2.3,
# H = 0.25; 1.0 keeps it on the plate over the realistic envelope (docs/control.md, its design).
SCHEDULE_WEIGHTS = LQGWeights(control_weight=1.0)
# Pulse-response length of the schedule's identifications: about 2.5 flutter periods. Longer
# records let a strongly growing mode swamp the Hankel matrix (at V = 2.1, H = 0.25 a
# 1000-step record gives a spurious second unstable pair; 200 and 400 steps agree).
SCHEDULE_LENGTH = 400
DEFAULT_POLICY = Path(__file__).parent / "policy"
# An episode must span several flutter cycles (about 150 steps each) for periods and the tail
MIN_STEPS = 600
DEFAULT_SPEEDS = (1.95, 2.25)
DEFAULT_HEIGHTS = (0.3, 0.6, None)
FLUTTER_HEIGHTS = (None, 1.0, 0.5, 0.25)


@dataclass(frozen=True)
class HeldOutCase:
    """One test case training never draws: training draws V on a 0.01 grid, H on a 0.05 grid,
    the Table 1 plate and seeds from 0; these lie between the grid points, three use other
    plates, and the seeds start at 1000."""

    reduced_speed: float
    height: float | None
    plate: Plate
    seed: int


HELD_OUT = (
    HeldOutCase(2.005, 0.475, Plate(), 1000),
    HeldOutCase(2.255, 0.325, Plate(), 1001),
    HeldOutCase(2.375, 0.875, Plate(), 1002),
    HeldOutCase(2.145, None, Plate(), 1003),
    HeldOutCase(1.965, 0.275, Plate(), 1004),
    HeldOutCase(2.195, 0.625, Plate(mu=25.0), 1005),
    HeldOutCase(2.085, 0.425, Plate(x0=0.25), 1006),
    HeldOutCase(2.315, 0.775, Plate(sigma=0.5), 1007),
)

# What evaluation.json's nulls mean (standard JSON has no Infinity).
CONVENTIONS = {
    "H": "null: free air (no ground)",
    "cycles_to_suppress": "null: |theta| never stays below 0.01 rad to the end (or the episode ended early); "
    "in a summary, mean/std/min/max over the episodes where it does, 'never' counts the others",
    "cycles_to_settle": "null: as cycles_to_suppress, for |theta - rest pitch|",
    "flutter_speed": "null: the closed loop still damps the disturbance at V = 4",
}


def policy_directory(tier: str) -> Path:
    """Where the committed PPO policy of a tier lives (``agents/policy`` for the ideal tier)."""
    return DEFAULT_POLICY if tier == "ideal" else Path(__file__).parent / f"policy-{tier}"


def build_controllers(
    tier: str, policy: Path | None = None, schedule: GainSchedule | None = None
) -> dict[str, Controller]:
    """The baselines of a tier, and its PPO policy when ``policy`` holds one (``schedule``: the
    gain-scheduled LQG's designs when already built for the same actuator and sensors).

    The velocity feedback and the single-point LQG are reference rows designed for the ideal
    plant; they sense what the tier measures (no plunge rate outside the ideal tier: the
    velocity feedback drops that term). The gain-scheduled LQG is designed with the tier's
    actuator and sensors in the loop.
    """
    observations, measured = _channels(tier)
    pitch_gain, plunge_gain = VELOCITY_GAINS
    controllers: dict[str, Controller] = {
        "open_loop": OpenLoop(),
        "velocity_feedback": VelocityFeedback(
            pitch_gain, plunge_gain if "h_rate" in observations else 0.0, observations
        ),
        "lqg": LQG(design_lqg(identify(*DESIGN_POINT, length=1000), measured=measured), observations),
        "gain_scheduled_lqg": GainScheduledLQG(schedule or tier_schedule(tier), observations),
    }
    if policy is not None and (Path(policy) / "model.zip").exists():
        ppo = PPOController(policy)
        frames = len(observations) * ppo.frames
        if ppo.observation_shape != (frames,):
            raise ValueError(
                f"the PPO policy in {policy} takes observations of shape {ppo.observation_shape}; the {tier} tier "
                f"gives ({frames},) with its history: train one with `python train.py --task {tier}`"
            )
        controllers["ppo"] = ppo
    return controllers


def _channels(tier: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """What a tier observes, and which of it the identified models output (the LQGs' channels)."""
    observations = tuple(TIERS[tier].settings.get("observations", OUTPUTS))
    return observations, tuple(name for name in observations if name in OUTPUTS)


def tier_schedule(tier: str, n_jobs: int = 1) -> GainSchedule:
    """The gain-scheduled LQG's designs for a tier's actuator, sensors and measured channels."""
    settings = TIERS[tier].settings
    return build_schedule(
        settings.get("actuator"),
        settings.get("sensors"),
        _channels(tier)[1],
        weights=SCHEDULE_WEIGHTS,
        length=SCHEDULE_LENGTH,
        n_jobs=n_jobs,
    )


def evaluate_cell(
    controllers: dict[str, Controller],
    tier: str,
    reduced_speed: float,
    height: float | None,
    seeds: list[int],
    steps: int,
    plate: Plate | None = None,
) -> list[dict]:
    """Every controller over the same seeds at one operating point; one row per controller with
    its per-seed metrics and their summary. Cycles are counted in the open loop's period (of the
    start cycle, or measured on its decaying motion after a disturbance start)."""
    runs = {name: [run_episode(c, tier, reduced_speed, height, seed, steps, plate, start="auto") for seed in seeds]
            for name, c in controllers.items()}  # fmt: skip
    reference = runs["open_loop"][0]
    samples = reference["period"] or period_in_samples(reference["theta"])
    period = samples * 2.0 / reference["n_elements"]
    rows = []
    for name, episodes in runs.items():
        metrics = [episode_metrics(run, steps, period) for run in episodes]
        summary = summarize(metrics)
        for seed, m in zip(seeds, metrics):
            m["seed"] = seed
        rows.append(
            {
                "tier": tier,
                "controller": name,
                "V": reduced_speed,
                "H": height,
                "start": reference["start"],
                "open_loop_period": period,
                "episodes": metrics,
                "summary": summary,
            }
        )
    return rows


def evaluate_tiers(
    controllers: dict[str, dict[str, Controller]],
    speeds: list[float],
    heights: list[float | None],
    seeds: list[int],
    steps: int,
    flutter_heights: list[float | None],
    held_out: bool,
    n_jobs: int = -1,
    log_file: Path | None = None,
) -> dict[str, dict]:
    """The grid, the closed-loop flutter speeds and the held-out set of every tier of
    ``controllers`` (tier -> its controllers), all in one pool of workers so that none waits
    for another tier's stragglers (loky's pool is started afresh for them). The held-out set is for
    the tiers other than ideal; the flutter search switches gusts off, so it is not run again for
    the disturbed tier."""
    from joblib.externals.loky import get_reusable_executor

    # a fresh pool: loky's leak check measures a worker after its first job, and one that ran other
    # work first (the LCO starts before training, say) would be restarted, with a warning, when the
    # policies' torch (337 MB) arrives
    get_reusable_executor().shutdown(wait=True)
    jobs: list[tuple[str, str, object]] = []  # (tier, part, key), longest kinds first for the pool
    calls = []
    for tier, mine in controllers.items():
        for h in heights:
            for v in speeds:
                jobs.append((tier, "cases", None))
                calls.append(delayed(evaluate_cell)(mine, tier, v, h, seeds, steps))
    for tier, mine in controllers.items():
        for h in flutter_heights if tier != "disturbed" else ():
            for name in mine:
                jobs.append((tier, "flutter_speeds", (name, h)))
                calls.append(delayed(closed_loop_flutter_speed)(mine[name], tier, h))
    for tier, mine in controllers.items():
        for case in HELD_OUT if held_out and tier != "ideal" else ():
            jobs.append((tier, "held_out", case))
            calls.append(delayed(evaluate_cell)(mine, tier, case.reduced_speed, case.height, [case.seed], steps,
                                                case.plate))  # fmt: skip
    found = run_all(calls, n_jobs, "benchmark", unit="job", log_file=log_file)
    result = {tier: {"cases": [], "flutter_speeds": []} for tier in controllers}
    for (tier, part, key), value in zip(jobs, found):
        if part == "flutter_speeds":
            result[tier][part].append({"controller": key[0], "H": key[1], "flutter_speed": value})
        elif part == "cases":
            result[tier][part] += value
        else:
            result[tier].setdefault(part, []).extend({**row, "plate": _plate_changes(key.plate)} for row in value)
    return result


def _plate_changes(plate: Plate) -> dict:
    """The plate's differences from Table 1 (empty for the Table 1 plate)."""
    default = Plate()
    return {k: v for k, v in vars(plate).items() if v != getattr(default, k)}


def margins(schedule: GainSchedule) -> list[dict]:
    """Loop margins of a gain-scheduled LQG at each design point of its schedule."""
    rows = []
    for i, v in enumerate(schedule.speeds):
        for j, g in enumerate(schedule.inverse_heights):
            m = loop_margins(schedule.designs[i][j])
            rows.append({"V": v, "H": None if g == 0 else 1.0 / g, **m._asdict()})
    return rows


def tune_velocity_feedback(
    pitch_gains=(1.0, 2.0, 4.0, 8.0, 16.0), plunge_gains=(-4.0, -2.0, -1.0, 0.0), steps: int = 2000
):
    """Grid search of the velocity-feedback gains at the design point of the ideal tier: smallest
    final pitch oscillation, ties broken by the lower RMS moment. Returns ``(pitch_gain,
    plunge_gain, table)``."""
    table = []
    for kp in pitch_gains:
        for kh in plunge_gains:
            run = run_episode(VelocityFeedback(kp, kh), "ideal", *DESIGN_POINT, 0, steps)
            m = episode_metrics(run, steps, 15.0)
            table.append((kp, kh, m["pitch_oscillation"], m["rms_moment"]))
    best = min(table, key=lambda row: (round(row[2], 4), row[3]))
    return best[0], best[1], table


def _mean(summary: dict, key: str) -> str:
    value = summary[key]["mean"]
    return "-" if value is None else f"{value:.3g}" if abs(value) < 10 else f"{value:.0f}"


def _print_table(result: dict) -> None:
    for tier, part in result["tiers"].items():
        print(f"\n{tier} tier ({TIERS[tier].id}), means over {result['seeds']} seeds:")
        print(
            f"{'controller':19s} {'V':>5s} {'H':>5s} {'start':>11s} {'return':>7s} {'rms θ':>7s} {'osc. θ':>7s} "
            f"{'offset':>8s} {'cycles':>6s} {'never':>5s} {'rms M':>7s} {'sat.':>5s} {'strikes':>7s}"
        )
        for c in part["cases"]:
            s = c["summary"]
            height = "free" if c["H"] is None else f"{c['H']:g}"
            print(
                f"{c['controller']:19s} {c['V']:5.2f} {height:>5s} {c['start']:>11s} {_mean(s, 'return'):>7s} "
                f"{s['rms_pitch']['mean']:7.4f} {s['pitch_oscillation']['mean']:7.4f} "
                f"{s['pitch_offset']['mean']:+8.4f} "
                f"{_mean(s, 'cycles_to_suppress'):>6s} {s['cycles_to_suppress']['never']:5d} "
                f"{s['rms_moment']['mean']:7.4f} {s['saturation']['mean']:5.2f} {s['ground_strikes']:7d}"
            )
        print("closed-loop flutter speed (lowest V whose oscillation no longer decays; '> 4': none up to 4):")
        for f in part["flutter_speeds"]:
            height = "free air" if f["H"] is None else f"H = {f['H']:g}"
            print(
                f"  {f['controller']:19s} {height:>9s}: {'> 4' if f['flutter_speed'] is None else f['flutter_speed']}"
            )
        if "held_out" in part:
            print("held-out set: mean return (suppressed / ground strikes) over its cases")
            for name in dict.fromkeys(r["controller"] for r in part["held_out"]):
                mine = [r["summary"] for r in part["held_out"] if r["controller"] == name]
                mean = math.fsum(s["return"]["mean"] for s in mine) / len(mine)
                print(
                    f"  {name:19s} {mean:7.0f} ({sum(s['suppressed'] for s in mine)}/{len(mine)} suppressed, "
                    f"{sum(s['ground_strikes'] for s in mine)} strikes)"
                )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--tiers", nargs="+", choices=list(TIERS), default=list(TIERS))
    parser.add_argument(
        "--policy",
        type=Path,
        help="folder with a PPO model.zip for every tier evaluated (default: the committed "
        "policy of each tier: agents/policy, agents/policy-realistic, ...; none: no PPO row)",
    )
    parser.add_argument("--speeds", type=cli.speed, nargs="+", default=list(DEFAULT_SPEEDS))
    parser.add_argument(
        "--heights", type=cli.height, nargs="+", default=list(DEFAULT_HEIGHTS), help="chords; 'inf' for free air"
    )
    parser.add_argument(
        "--seeds", type=cli.positive_int, default=5, help="episodes (start phases, noise, gusts) per cell"
    )
    parser.add_argument(
        "--steps", type=cli.positive_int, default=MAX_EPISODE_STEPS, help="steps per episode (150 ~ one flutter cycle)"
    )
    parser.add_argument("--flutter-heights", type=cli.height, nargs="*", default=list(FLUTTER_HEIGHTS))
    parser.add_argument("--no-held-out", action="store_true", help="skip the held-out set")
    parser.add_argument("--jobs", type=cli.n_jobs, default=-1)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plots", action="store_true", help="write figures to --out")
    parser.add_argument("--out", type=Path, default=Path("runs/evaluation"))
    args = parser.parse_args(argv)
    if args.steps < MIN_STEPS:
        parser.error(f"--steps must be at least {MIN_STEPS} (the metrics need several flutter cycles)")
    if args.policy is not None and not (args.policy / "model.zip").exists():
        parser.error(f"--policy {args.policy}: no model.zip there (train one with train.py)")
    cli.output_folder(parser, args.out)
    start = time.perf_counter()
    seeds = list(range(args.seeds))
    result: dict = {"tiers": {}, "steps": args.steps, "seeds": args.seeds, "conventions": CONVENTIONS,
                    "design_point": {"V": DESIGN_POINT[0], "H": DESIGN_POINT[1]}}  # fmt: skip
    controllers, schedules = {}, {}
    for tier in args.tiers:
        settings = TIERS[tier].settings
        loop = tuple(repr(settings.get(k)) for k in ("actuator", "sensors", "observations"))  # what the design sees
        # designed here: the evaluation starts a fresh pool (evaluate_tiers), which would replace one warmed here
        schedules[loop] = schedules.get(loop) or tier_schedule(tier)
        controllers[tier] = build_controllers(tier, args.policy or policy_directory(tier), schedules[loop])
    result["tiers"] = evaluate_tiers(
        controllers,
        args.speeds,
        args.heights,
        seeds,
        args.steps,
        args.flutter_heights,
        held_out=not args.no_held_out,
        n_jobs=args.jobs,
        log_file=args.out / "evaluate.log",
    )
    for tier in args.tiers:
        result["tiers"][tier]["margins"] = margins(controllers[tier]["gain_scheduled_lqg"].schedule)
    if args.plots:
        from agents.figures import evaluation_figures

        evaluation_figures(result, controllers, args.out)
    (args.out / "evaluation.json").write_text(cli.to_json(result, indent=2))
    if args.json:
        print(cli.to_json(result))
    else:
        _print_table(result)
        print(f"({duration(time.perf_counter() - start)}; results in {args.out})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
