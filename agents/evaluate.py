"""Benchmark the controllers on every tier: ``python -m agents.evaluate``.

Every controller (:mod:`agents.baselines`: open loop, velocity feedback, single-point LQG,
gain-scheduled LQG on measured and on told operating points, and the learned policies) plays
every case of a split (:mod:`agents.splits`: ``validation`` for model selection, ``test`` for
reporting) over the case's fixed seeds, from the tier's ``"auto"`` start. Each episode is
scored (:mod:`agents.scores`): recovery, regulation and effort, apart, and one normalised
score, 0 for the open loop and 1 for perfect regulation at zero effort. Per tier and controller
the fluttering cases' scores are aggregated (:mod:`agents.aggregates`): interquartile mean,
mean and median with 95 % bootstrap intervals and the probability of improvement over the
gain-scheduled LQG; cases where the open loop decays are reported apart ("do no harm").
``--envelope`` adds, per height, the small-disturbance flutter speed and the large-disturbance
recovery envelope of every controller (long: every speed of the 0.01 grid is tried).

Writes ``OUT/evaluation.json`` (standard JSON, keys documented in docs/control.md),
``OUT/evaluate.log`` and, with ``--plots``, the figures.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from flutter_env import cli
from flutter_env.envs.tiers import TIERS
from flutter_env.progress import duration
from flutter_env.registration import MAX_EPISODE_STEPS

__all__ = ["main", "tier_controllers", "MIN_STEPS", "DEFAULT_OUT"]

# An episode must span several flutter cycles (about 155 steps each) in each of its two windows.
MIN_STEPS = 600
DEFAULT_OUT = Path("runs/evaluation")


def _policies(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, list[Path]]:
    """The learned policies per tier, each checked before any work: its files load (no pickle),
    and it was trained on a tier that is evaluated."""
    from agents.baselines import committed_policies
    from agents.policy_file import load_policy

    if args.no_policy:
        return {tier: [] for tier in args.tiers}
    if not args.policy:
        return {tier: committed_policies(tier) for tier in args.tiers}
    found: dict[str, list[Path]] = {tier: [] for tier in args.tiers}
    for directory in args.policy:
        try:
            spec = load_policy(directory).spec
        except (OSError, ValueError) as err:
            parser.error(f"--policy {directory}: {err}")
        if spec.tier not in found:
            parser.error(
                f"--policy {directory}: trained on the {spec.tier} tier, which is not evaluated "
                f"(--tiers {' '.join(args.tiers)}); add --tiers {spec.tier}"
            )
        found[spec.tier].append(directory)
    return found


def _print(result) -> None:
    from agents.baselines import label

    for tier in result.tiers:
        rows = result.aggregates[tier]
        cases = [c for c in result.cases if c.tier == tier]
        flutter = [c for c in cases if c.fluttering]
        print(
            f"\n{tier} tier ({TIERS[tier].id}), {result.split} split: {len(flutter)} fluttering cases x "
            f"{len(flutter[0].scores['open_loop'])} seeds; normalised score (0: open loop, 1: perfect "
            "regulation at zero effort), IQM [95 % interval]"
        )
        print(f"{'controller':34s} {'IQM':>22s} {'mean':>7s} {'P(> ref)':>9s} {'success':>8s} {'ended early':>11s} "
              f"{'do no harm':>10s}")  # fmt: skip
        for name, agg in rows.items():
            episodes = result.episodes(tier, name)
            harm = result.do_no_harm[tier][name]
            poi = "ref" if agg.probability_of_improvement is None else f"{agg.probability_of_improvement.value:.2f}"
            successes, ended = sum(s.success for s in episodes), sum(s.terminated for s in episodes)
            print(
                f"{label(name):34s} {str(agg.iqm):>22s} {agg.mean.value:7.3f} {poi:>9s} "
                f"{successes:>4d}/{len(episodes):<3d} {ended:>11d} {harm.harmless:>5d}/{harm.episodes:<4d}"
            )
    if result.envelope:
        print("\nper height: small-disturbance flutter speed / large-disturbance recovery speed")
        for e in result.envelope:
            height = "free air" if e.height is None else f"H = {e.height:g}"
            speed = "> 4" if e.flutter_speed is None else f"{e.flutter_speed:.2f}"
            recovers = "< 1.5" if e.recovery_speed is None else f"{e.recovery_speed:.2f}"
            print(f"  {e.tier:9s} {label(e.controller):34s} {height:>9s}: {speed:>5s} / {recovers:>5s}")


def tier_controllers(tiers: list[str], policies: dict[str, list[Path]]) -> dict[str, dict[str, Any]]:
    """Every controller of the benchmark per tier (:func:`agents.baselines.build_controllers`),
    with ``policies[tier]``'s learned ones; tiers with the same loop share their gain schedules."""
    from agents.baselines import build_controllers, tier_schedules

    controllers: dict[str, dict] = {}
    # a tier's loop (actuator, sensors, ...) -> its GainSchedules: the reference's, the phased regulation's
    schedules: dict[tuple, tuple[Any, Any]] = {}
    for tier in tiers:
        settings = TIERS[tier].settings
        loop = tuple(repr(settings.get(k)) for k in ("actuator", "sensors", "observations", "speed_range"))
        # designed here: the evaluation starts a fresh pool, which would replace one warmed here
        if loop not in schedules:
            schedules[loop] = tier_schedules(tier)
        controllers[tier] = build_controllers(tier, policies[tier], *schedules[loop])
    return controllers


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--split", choices=("validation", "test"), default="validation",
                        help="the cases: validation (model selection; default) or test (reporting only)")  # fmt: skip
    parser.add_argument("--tiers", nargs="+", choices=list(TIERS), default=list(TIERS),
                        help="tiers to evaluate (default: all)")  # fmt: skip
    parser.add_argument(
        "--policy", type=Path, nargs="+", metavar="DIR",
        help="policy folders (policy.json + policy.safetensors) to evaluate, each on the tier it was trained "
        "for (default: the committed policy of each tier: agents/policy, agents/policy-realistic, ...)",
    )  # fmt: skip
    parser.add_argument("--no-policy", action="store_true", help="baselines only")
    parser.add_argument(
        "--envelope", action="store_true",
        help="also the flutter speed and recovery envelope of every controller per height (long: tens of minutes)",
    )  # fmt: skip
    parser.add_argument(
        "--envelope-for", nargs="+", metavar="NAME",
        help="with --envelope: search only for these controllers, NAME on every tier or TIER:NAME on one "
        "(default: every one)",
    )  # fmt: skip
    parser.add_argument(
        "--steps", type=cli.positive_int, default=MAX_EPISODE_STEPS,
        help=f"steps per episode (default {MAX_EPISODE_STEPS}, 200 semichords; at least {MIN_STEPS})",
    )  # fmt: skip
    parser.add_argument("--jobs", type=cli.n_jobs, default=-1, help="worker processes (default -1: every core)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    parser.add_argument("--plots", action="store_true", help="write the figures to --out")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    if args.steps < MIN_STEPS:
        parser.error(f"--steps must be at least {MIN_STEPS} (the scores need several flutter cycles in each window)")
    if args.policy and args.no_policy:
        parser.error("--policy and --no-policy exclude each other")
    policies = _policies(parser, args)
    cli.output_folder(parser, args.out)
    start = time.perf_counter()
    print(f"agents.evaluate: designing the controllers of {', '.join(args.tiers)}", flush=True)
    from agents.baselines import margins
    from agents.benchmark import run_benchmark

    controllers = tier_controllers(args.tiers, policies)
    if args.envelope_for:
        known = {key for tier, mine in controllers.items() for name in mine for key in (name, f"{tier}:{name}")}
        unknown = sorted(set(args.envelope_for) - known)
        if unknown:
            parser.error(f"--envelope-for: no controller {unknown}; the controllers are {sorted(known)}")
    result = run_benchmark(controllers, args.split, args.steps, envelope=args.envelope, n_jobs=args.jobs,
                           log_file=args.out / "evaluate.log", envelope_for=args.envelope_for)  # fmt: skip
    if "realistic" in args.tiers:
        result.margins.extend(margins(controllers["realistic"]["gain_scheduled_lqg"].schedule))
    written = [args.out / "evaluation.json"]
    written[0].write_text(result.to_json(indent=2))
    if args.plots:
        from agents.figures import evaluation_figures

        written += evaluation_figures(result, controllers, args.out)
    if args.json:
        print(result.to_json())
    else:
        _print(result)
        print(f"\n({duration(time.perf_counter() - start)}; wrote {', '.join(str(p) for p in written)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
