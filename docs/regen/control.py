"""The blocks of docs/control.md: tiers, splits, scores, controllers, results, training."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from docs.regen.engine import FIGURES, MACHINE, RLLIB, ROOT, TIER_NAMES, TRAINING, Block, Run, share
from flutter_env.progress import duration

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
    uvlm_vc = run.onset.at(0.5).critical_speed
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
    from agents.baselines import build_controllers, tier_schedules
    from agents.benchmark import evaluate_case
    from agents.probes import probes
    from agents.splits import split_cases

    blocks = []
    for tier in ("ideal", "realistic"):
        schedule, regulation = tier_schedules(tier)
        controllers = {**build_controllers(tier, [], schedule, regulation), **probes(tier, schedule)}
        for name in ("velocity_feedback", "lqg", "gain_scheduled_lqg_told", "phased_lqg", "gain_scheduled_mpc"):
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
                f"{share(_mean(s.effort.saturation for s in scores), 0)} |"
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
                f"{share(_mean(s.effort.saturation for s in episodes), 0)} | "
                f"{share(_mean(s.effort.rate_limited for s in episodes), 0)} |"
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
    for name in ("gain_scheduled_lqg", "velocity_feedback", "gain_scheduled_mpc"):
        episodes = [s for c in cases for s in c.scores[name]]
        strikes = sum(s.recovery.ground_strike for s in episodes)
        ended = sum(s.terminated for s in episodes)
        lines.append(
            f"the {_name(name)} ends {ended} of its {len(episodes)} episodes early ({strikes} at the ground), "
            f"saturates {share(_mean(s.effort.saturation for s in episodes), 0)} of its commands and meets the "
            f"rate limit in {share(_mean(s.effort.rate_limited for s in episodes), 0)} of the steps"
        )
    return "On the hard tier's validation cases " + "; ".join(lines[:-1]) + "; and " + lines[-1] + "."


def envelope_table(run: Run) -> str:
    result = run.test_evaluation
    blocks = []
    for tier in dict.fromkeys(e.tier for e in result.envelope):
        rows = [e for e in result.envelope if e.tier == tier]
        names = list(dict.fromkeys(e.controller for e in rows))
        lines = [f"| {tier}: H | " + " | ".join(_name(n) for n in names) + " |", "|---" * (len(names) + 1) + "|"]
        for h in dict.fromkeys(e.height for e in rows):
            found = {e.controller: e for e in rows if e.height == h}
            cells = [found[n].speeds() for n in names]
            lines.append(f"| {_height(h)} | " + " | ".join(cells) + " |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def learning_curves(run: Run) -> str:
    """The learning-curve figure and a table of the runs behind it."""
    from agents.learning import curves_by_run, learning_figure
    from agents.policy_file import read_policy_file
    from agents.release import kept_validation, runs_of

    runs = curves_by_run(TRAINING)
    for tier in run.evaluation.tiers:  # the algorithms of a tier are compared at one budget of env steps
        budgets: dict[int, list[str]] = {}
        for folder in runs_of(TRAINING, tier):
            budgets.setdefault(read_policy_file(folder).training["total_timesteps"], []).append(folder.name)
        if len(budgets) > 1:
            raise ValueError(f"the {tier} tier's runs train for different budgets of env steps: {budgets}; "
                             "train them all with one --total-timesteps")  # fmt: skip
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
            validation = kept_validation(folder)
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
    gain-scheduled LQG. The algorithm is chosen on the validation split (the mean of its runs' kept
    policies' validation scores), never on the test split it is reported on."""
    from agents.aggregates import difference
    from agents.config import CLONING_ALGORITHMS
    from agents.policy_file import read_policy_file
    from agents.release import kept_validation, runs_of

    result = run.test_evaluation
    lines = ["| tier | best learned (all seeds), chosen on validation | IQM − GS-LQG's [95 % CI] | P(> GS-LQG) | "
             "strikes where the LQG has none | cases within 2 % of the LQG | IQM − the loop it corrects or is cloned "
             "from [95 % CI] |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    notes: list[str] = []
    for tier in result.tiers:
        groups = [n for n in result.aggregates[tier] if n.endswith(" (seeds)")]
        if not groups:
            continue
        validation: dict[str, list[float]] = {}
        # the loop a residual algorithm corrects, or an expert-guided one is cloned from (a baseline of the benchmark)
        bases: dict[str, str | None] = {}
        for folder in runs_of(TRAINING, tier):
            spec = read_policy_file(folder)
            validation.setdefault(f"{spec.controller_name} (seeds)", []).append(kept_validation(folder)["mean_score"])
            expert = CLONING_ALGORITHMS.get(spec.algorithm)
            bases[f"{spec.controller_name} (seeds)"] = spec.residual["base"] if spec.corrects else expert
        best = max(groups, key=lambda n: float(np.mean(validation[n])))
        gap = difference(result.matrix(tier, best), result.matrix(tier, result.reference))
        base = bases[best]
        if base is None:
            over_base = "– (acts alone)"
        else:
            added = difference(result.matrix(tier, best), result.matrix(tier, base))
            over_base = (f"{_signed(added.value, 3)} [{_signed(added.low, 3)}, {_signed(added.high, 3)}] "
                         f"({_name(base)})")  # fmt: skip
        cases = [c for c in result.cases if c.tier == tier and c.fluttering]
        members = [m for m in result.controllers(tier) if m.startswith(best.split(" (")[0] + "@")]
        lqg_struck = {c.case: any(s.recovery.ground_strike for s in c.scores[result.reference]) for c in cases}
        struck = sum(any(s.recovery.ground_strike for m in members for s in c.scores[m]) and not lqg_struck[c.case]
                     for c in cases)  # fmt: skip
        reference = {c.case: np.mean([s.normalised for s in c.scores[result.reference]]) for c in cases}
        learned = {c.case: np.mean([s.normalised for m in members for s in c.scores[m]]) for c in cases}
        below_two = [c for c in cases if learned[c.case] < reference[c.case] - 0.02 * abs(reference[c.case])]
        close = len(cases) - len(below_two)
        if below_two:  # where the target of 2 % is missed, and by how much
            shown = "; ".join(f"{c.description} ({learned[c.case]:.3f} against {reference[c.case]:.3f})"
                              for c in below_two)  # fmt: skip
            notes.append(f"On the {tier} tier, {_name(best)} is more than 2 % below the LQG in {len(below_two)} of "
                         f"{len(cases)} cases (its mean score against the LQG's): {shown}.")  # fmt: skip
        improvement = result.aggregates[tier][best].probability_of_improvement
        if tier != "ideal" and (gap.low <= 0 or improvement is None or improvement.value <= 0.6):
            # the aggregate target missed: where the learned controller stands case by case
            lead = {c.case: learned[c.case] - reference[c.case] for c in cases}
            lowest, highest = min(cases, key=lambda c: lead[c.case]), max(cases, key=lambda c: lead[c.case])
            notes.append(f"On the {tier} tier the aggregate target is missed: {_name(best)} is above the LQG's mean "
                         f"score in {sum(v > 0 for v in lead.values())} of {len(cases)} cases and below it in "
                         f"{sum(v < 0 for v in lead.values())}; its largest shortfall is {-lead[lowest.case]:.4f} "
                         f"({lowest.description}), its largest lead {lead[highest.case]:.4f} "
                         f"({highest.description}).")  # fmt: skip
        if tier == "ideal":  # its target: not below the LQG anywhere inside the envelope
            inside = [c.case for c in cases if c.category == "envelope"]
            below = [reference[k] - learned[k] for k in inside if learned[k] < reference[k]]
            shortfall = f", by at most {max(below):.4f}" if below else ""
            notes.append(f"On the ideal tier, {_name(best)} (the mean over seeds and training seeds) is below the "
                         f"LQG in {len(below)} of the {len(inside)} envelope cases{shortfall}.")  # fmt: skip
        lines.append(f"| {tier} | {_name(best)} | {_signed(gap.value, 3)} [{_signed(gap.low, 3)}, "
                     f"{_signed(gap.high, 3)}] | {result.aggregates[tier][best].probability_of_improvement} | "
                     f"{struck} of {len(cases)} | {close / len(cases):.0%} | {over_base} |")  # fmt: skip
    return "\n".join(lines + (["", "\n\n".join(notes)] if notes else []))


def headroom(run: Run) -> str:
    """What more of the actuator's authority buys the gain-scheduled LQG on the validation split
    of the tiers where learning ties it (``agents.headroom``), and what exact sensing would,
    beside the tier's released policy, with the regulation cost's terms apart."""
    from agents.aggregates import difference
    from agents.baselines import build_controllers, committed_policies, learned_controller, tier_models, tier_schedules
    from agents.benchmark import run_benchmark
    from agents.headroom import ExactSensing, headroom_probes

    controllers, released = {}, {}
    for tier in ("realistic", "disturbed"):
        models = tier_models(tier)  # the schedules' and the redesigned probes'
        schedule, regulation = tier_schedules(tier, models=models)
        baselines = build_controllers(tier, [], schedule, regulation)
        controllers[tier] = {name: baselines[name] for name in ("open_loop", "gain_scheduled_lqg", "phased_lqg")}
        controllers[tier].update(headroom_probes(tier, schedule, models))
        policies = [learned_controller(directory, tier, schedule, regulation) for directory in committed_policies(tier)]
        released[tier] = [policy.name for policy in policies]
        controllers[tier].update({policy.name: policy for policy in policies})
    result = run_benchmark(controllers, "validation", 2000)

    def describe(controller) -> str:
        if hasattr(controller, "description"):  # a probe says what it is
            return controller.description
        mine = any(controller.name in names for names in released.values())
        return _name(controller.name) + (", the released policy" if mine else "")

    lines = ["| tier | controller | IQM [95 % CI] | P(> GS-LQG) | recovery cost | regulation cost: pitch | plunge "
             "| effort | saturated |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for tier, mine in controllers.items():
        for name, controller in mine.items():
            if name == "open_loop":
                continue
            episodes = list(result.episodes(tier, name))
            agg = result.aggregates[tier][name]
            improvement = "reference" if name == result.reference else str(agg.probability_of_improvement)
            terms = [_mean(getattr(s.regulation, term) for s in episodes)
                     for term in ("pitch_cost", "plunge_cost", "effort_cost")]  # fmt: skip
            lines.append(f"| {tier} | {describe(controller)} | {agg.iqm} | {improvement} | "
                         f"{_mean(s.recovery.cost for s in episodes):.3f} | "
                         + " | ".join(f"{t:.1e}" for t in terms) + " | "
                         f"{share(_mean(s.effort.saturation for s in episodes), 0)} |")  # fmt: skip

    def gap(tier: str, name: str, on=result) -> str:
        value = difference(on.matrix(tier, name), on.matrix(tier, on.reference))
        interval = f"[{_signed(value.low, 3)}, {_signed(value.high, 3)}]"
        return f"{describe(controllers[tier][name])}: {_signed(value.value, 3)} {interval}"

    best, bounds, exact = [], [], {}
    for tier, mine in controllers.items():
        exact[tier] = [n for n, c in mine.items() if isinstance(c, ExactSensing)]
        probes = [n for n in mine if n not in ("open_loop", result.reference, *released[tier], *exact[tier])]
        top = max(probes, key=lambda n: result.aggregates[tier][n].iqm.value)
        best.append(f"on the {tier} tier, " + "; ".join(gap(tier, n) for n in [top, *released[tier]]))
        bounds.append(f"on the {tier} tier, " + "; ".join(gap(tier, n) for n in exact[tier]))
    # the realistic tier's target is a tie: its bounds on the split where the target is measured
    # (nothing is chosen by them)
    kept = ("open_loop", result.reference, *exact["realistic"])
    tested = run_benchmark({"realistic": {n: controllers["realistic"][n] for n in kept}}, "test", 2000)
    lines += ["", "The best of the other classical loops (the probes and the phased LQG), and the released policy, "
              "IQM minus the gain-scheduled LQG's (95 % interval): " + "; ".join(best) + ". The bounds of exact "
              "sensing, likewise: " + "; ".join(bounds) + "; on the realistic tier's test split, where its target "
              "is measured: " + "; ".join(gap("realistic", n, tested) for n in exact["realistic"]) + "."]  # fmt: skip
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
    text = (f"Training runs on {MACHINE}, one or two at a time beside other work (tests, evaluations; so slower "
            "than alone): " + "; ".join(lines) + ".") if lines else ""  # fmt: skip
    record = FIGURES / "newcomer.json"
    if record.exists():
        data = json.loads(record.read_text())
        rows = ["| command | first run (cold caches) | again (warm) | measured on | load average while it ran |",
                "|---|---|---|---|---|"]  # fmt: skip
        for name, times in data["timings"].items():
            warm = duration(times["warm"]) if "warm" in times else "–"
            load = ", ".join(f"{times['load'][state]:.1f} ({state})" for state in ("cold", "warm")
                             if state in times.get("load", {})) or "not recorded"  # fmt: skip
            rows.append(f"| {name} | {duration(times['cold'])} | {warm} | {times['date']} | {load} |")
        text += ("\n\nA newcomer's path in a fresh clone, measured by `python benchmarks/newcomer.py` "
                 f"({data['cores']} cores, pip's cache {data['pip_cache']}; cold: numba's and the LCO cache empty; "
                 f"a load average above {data['cores']} means other work shared the cores):\n\n"
                 + "\n".join(rows))  # fmt: skip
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


def rllib_throughput(run: Run) -> str:
    """PPO's training rate on SB3 and on RLlib, as ``benchmarks/bench_rllib.py`` measured it."""
    record = FIGURES / "rllib_throughput.json"
    if not record.exists():
        return "(not measured yet: run `python benchmarks/bench_rllib.py --out docs/figures/rllib_throughput.json`)"
    data = json.loads(record.read_text())
    rates = data["steps_per_second"]
    reference = next(iter(rates.values()))
    rows = ["| trainer | env steps per second, training end to end | relative to SB3 |", "|---|---|---|"]
    rows += [f"| {name} | {rate:,.0f} | {rate / reference:.2f} |" for name, rate in rates.items()]
    return (f"The {data['task']} tier, medians of {data['repeats']} rounds ({data['date']}, {data['cores']} cores, "
            f"load average {data['load']:.1f}):\n\n" + "\n".join(rows))  # fmt: skip


def algorithm_throughput(run: Run) -> str:
    """Each algorithm's training rate, as ``benchmarks/bench_algorithms.py`` measured it."""
    from agents.baselines import label

    record = FIGURES / "algorithm_throughput.json"
    if not record.exists():
        return ("(not measured yet: run `python benchmarks/bench_algorithms.py --out "
                "docs/figures/algorithm_throughput.json`)")  # fmt: skip
    data = json.loads(record.read_text())
    rates = data["steps_per_second"]
    rows = ["| algorithm (`--algo`) | env steps per second, training end to end | relative to PPO |", "|---|---|---|"]
    rows += [f"| {label(algo)} (`{algo}`) | {rate:,.0f} | {rate / rates['ppo']:.2f} |" for algo, rate in rates.items()]
    return (f"The {data['task']} tier, 16 plates on 2 threads, medians of {data['repeats']} rounds ({data['date']}, "
            f"{data['cores']} cores, load average {data['load']:.1f} before):\n\n" + "\n".join(rows))  # fmt: skip


def rllib_learning(run: Run) -> str:
    """The ideal tier's validation scores during training, SB3 (the main job's runs) beside RLlib
    (``python -m agents.rllib --task ideal``), seed by seed, both in docs/rllib."""
    from agents.learning import curves_by_run
    from agents.rllib import ALGORITHM

    runs = curves_by_run(RLLIB)
    trainers = {("ideal", "ppo"): (RLLIB, "SB3 PPO (train.py)"), ("ideal", ALGORITHM): (RLLIB, "RLlib PPO")}
    if ("ideal", ALGORITHM) not in runs:
        return "(no RLlib runs in docs/rllib yet)"
    # a validation comes at the first update past each 100,000 steps: SB3's at 100,000, RLlib's
    # (2,048 a iteration) at 100,352; rounded, they share a column
    steps = sorted({round(v.steps, -4) for key in trainers for curve in runs[key].values() for v in curve})
    lines = ["| trainer | seed | " + " | ".join(f"≈ {s:,} steps" for s in steps) + " | training time |",
             "|---" * (len(steps) + 3) + "|"]  # fmt: skip
    for key, (folder, name) in trainers.items():
        for seed, curve in sorted(runs[key].items()):
            at = {round(v.steps, -4): f"{v.mean_score:.3f} ({v.successes}/{v.episodes})" for v in curve}
            training = json.loads((folder / f"ideal-{key[1]}-{seed}" / "policy.json").read_text())["training"]
            cells = " | ".join(at.get(s, "–") for s in steps)
            lines.append(f"| {name} | {seed} | {cells} | {duration(training['wall_seconds'])} |")
    return "\n".join(lines)


BLOCKS = [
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
    Block("headroom", "control.md", "long", headroom),
    Block("test_categories", "control.md", "long", test_categories),
    Block("envelope", "control.md", "long", envelope_table),
    Block("lqg_margins", "control.md", "checked", lqg_margins),
    Block("schedule_design", "control.md", "checked", schedule_design),
    Block("evaluate_time", "control.md", "measured", evaluate_time),
    Block("training_time", "control.md", "measured", training_time),
    Block("test_time", "control.md", "measured", test_time),
    Block("algorithm_throughput", "control.md", "measured", algorithm_throughput),
    Block("rllib_throughput", "control.md", "measured", rllib_throughput),
    Block("rllib_learning", "control.md", "measured", rllib_learning),
]
