"""The benchmark's results and their computation: every controller on every case of a split.

:func:`evaluate_case` plays every controller over a case's seeds (same seeds: the same start
phases, sensor noise and turbulence for all) and scores them (:mod:`agents.scores`) against the
open loop on the same seed; :func:`run_benchmark` does it for every case of a split on every
tier in one pool of workers and aggregates the fluttering cases' normalised scores
(:mod:`agents.aggregates`). Results are typed and go to and from standard JSON
(:meth:`BenchmarkResult.to_json`, :meth:`BenchmarkResult.from_json`).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from agents.aggregates import Aggregate, aggregate
from agents.controllers import Controller
from agents.episodes import RECOVERY, SEARCH, closed_loop_flutter_speed, recovery_envelope, run_case
from agents.scores import EpisodeScore, normalised_score, score_episode
from agents.splits import Case, split_cases
from flutter_env import cli
from flutter_env.analysis import period_in_samples
from flutter_env.envs.tiers import TIERS

__all__ = [
    "BENCHMARK_VERSION",
    "CaseResult",
    "EnvelopeResult",
    "DoNoHarm",
    "BenchmarkResult",
    "envelope_searches",
    "evaluate_case",
    "run_benchmark",
    "score_matrix",
    "REFERENCE",
    "OPEN_LOOP",
    "CONVENTIONS",
]

BENCHMARK_VERSION = 2
OPEN_LOOP = "open_loop"
REFERENCE = "gain_scheduled_lqg"  # the controller every other is compared with (equal information)
ENVELOPE_HEIGHTS = (None, 1.0, 0.5, 0.25)

# What the JSON's nulls and keys mean (standard JSON has no Infinity).
CONVENTIONS = {
    "height": "null: free air (no ground)",
    "normalised": "(S_recovery + S_regulation) / 2, S = ln((J_0 + f) / (J + f)) / ln((J_0 + f) / f) per window, "
    "J the window's mean cost, J_0 the open loop's on the same case and seed, f = 1e-4 (agents.scores)",
    "success": "no early end, RMS pitch < 0.01 rad over the regulation window, |offset| < 0.005 rad",
    "cycles_to_suppress": "null: |theta| never stays below 0.01 rad to the end (or the episode ended early)",
    "cycles_to_settle": "null: as cycles_to_suppress, for |theta - rest pitch|",
    "min_clearance": "null: free air",
    "aggregates": "over the fluttering cases (the open loop does not decay); runs = seeds; 95 % stratified "
    "bootstrap intervals; probability_of_improvement: P(controller > reference); 'ALGORITHM (seeds)': the "
    "policies ALGORITHM@SEED together, runs = training seeds x episode seeds",
    "flutter_speed": "null: the closed loop still damps a 0.02 rad disturbance at V = 4",
    "recovery_speed": "null: no recovery from 0.2 rad even at V = 1.5; 4.0: recovers up to V = 4",
}


@dataclass(frozen=True)
class CaseResult:
    """Every controller's scores on one case, per seed. ``start``: the open loop's start (the
    same for all); ``fluttering``: the open loop does not decay there (a headline case);
    ``open_loop_period``: semichords per cycle, in which cycles are counted."""

    tier: str
    case: str
    category: str
    description: str
    reduced_speed: float
    height: float | None
    start: str
    fluttering: bool
    open_loop_period: float
    scores: dict[str, list[EpisodeScore]]

    def to_dict(self) -> dict:
        data = {k: v for k, v in asdict(self).items() if k != "scores"}
        data["scores"] = {name: [s.to_dict() for s in seeds] for name, seeds in self.scores.items()}
        return data

    @classmethod
    def from_dict(cls, data: dict) -> CaseResult:
        scores = {name: [EpisodeScore.from_dict(s) for s in seeds] for name, seeds in data["scores"].items()}
        return cls(**{**data, "scores": scores})


@dataclass(frozen=True)
class EnvelopeResult:
    """One controller's stability searches at one height (:mod:`agents.episodes`)."""

    tier: str
    controller: str
    height: float | None
    flutter_speed: float | None
    recovery_speed: float | None

    def speeds(self) -> str:
        """The two speeds as the tables print them, flutter speed / recovery speed; a search that
        found none is shown past its end ("> 4": no flutter up to the search's end; "< 1.5": no
        recovery from its start)."""
        flutter = f"> {SEARCH.stop:g}" if self.flutter_speed is None else f"{self.flutter_speed:.2f}"
        recovery = f"< {RECOVERY.start:g}" if self.recovery_speed is None else f"{self.recovery_speed:.2f}"
        return f"{flutter} / {recovery}"


@dataclass(frozen=True)
class DoNoHarm:
    """A controller on the cases where the open loop decays: its episodes; those that do no harm
    (no early end, and a normalised score of at least 0: no worse than doing nothing), those
    that succeed, those that ended early; its lowest normalised score and largest peak pitch (rad)."""

    episodes: int
    harmless: int
    successes: int
    ended_early: int
    worst_score: float
    peak_pitch: float


@dataclass(frozen=True)
class BenchmarkResult:
    """A whole run of the benchmark (``python -m agents.evaluate``)."""

    split: str
    steps: int
    tiers: tuple[str, ...]
    reference: str
    cases: list[CaseResult]
    aggregates: dict[str, dict[str, Aggregate]]
    do_no_harm: dict[str, dict[str, DoNoHarm]]
    envelope: list[EnvelopeResult] = field(default_factory=list)
    margins: list[dict] = field(default_factory=list)
    benchmark_version: int = BENCHMARK_VERSION

    def controllers(self, tier: str) -> list[str]:
        return list(next(c for c in self.cases if c.tier == tier).scores)

    def matrix(self, tier: str, name: str, category: str | None = None) -> np.ndarray:
        """``(runs, cases)`` normalised scores of a controller or group on the tier's fluttering
        cases (of ``category`` only, if given)."""
        members = _seed_groups(self.controllers(tier)).get(name, [name])
        cases = [c for c in self.cases if c.tier == tier and (category is None or c.category == category)]
        return np.vstack([score_matrix(cases, member) for member in members])

    def reaggregated(self) -> BenchmarkResult:
        """The result with its aggregates computed afresh from its episodes (a saved result
        summarised by the present code)."""
        aggregates, harm = _aggregates(self.cases, {tier: self.controllers(tier) for tier in self.tiers})
        return replace(self, aggregates=aggregates, do_no_harm=harm)

    def with_tiers_of(self, other: BenchmarkResult) -> BenchmarkResult:
        """This result with ``other``'s tiers in place of its own (``other``: a run of the same
        split on some tiers, after their controllers changed), aggregated afresh."""
        if (other.split, other.steps, other.reference) != (self.split, self.steps, self.reference):
            raise ValueError(
                f"with_tiers_of: a {other.split} run of {other.steps} steps against {other.reference!r} does not "
                f"fit a {self.split} run of {self.steps} steps against {self.reference!r}"
            )
        kept = [tier for tier in self.tiers if tier not in other.tiers]
        tiers = tuple(tier for tier in TIERS if tier in kept or tier in other.tiers)
        merged = replace(
            self,
            tiers=tiers,
            cases=[c for c in self.cases if c.tier in kept] + other.cases,
            envelope=[e for e in self.envelope if e.tier in kept] + other.envelope,
            margins=other.margins if "realistic" in other.tiers else self.margins,
        )
        return merged.reaggregated()

    def summary_names(self, tier: str) -> list[str]:
        """The controllers to show side by side: each one, a group in place of its seeds."""
        return [name for name in self.aggregates[tier] if "@" not in name]

    def episodes(self, tier: str, name: str, fluttering: bool = True) -> list[EpisodeScore]:
        """The episodes of a controller (or of a group ``ALGORITHM (seeds)``: all its seeds') on the
        tier's fluttering cases (``fluttering=False``: its do-no-harm cases)."""
        members = _seed_groups(self.controllers(tier)).get(name, [name])
        return [s for c in self.cases if c.tier == tier and c.fluttering == fluttering
                for member in members for s in c.scores[member]]  # fmt: skip

    def to_dict(self) -> dict:
        return {
            "benchmark_version": self.benchmark_version,
            "conventions": CONVENTIONS,
            "split": self.split,
            "steps": self.steps,
            "tiers": list(self.tiers),
            "reference": self.reference,
            "splits": {tier: [_case_dict(c) for c in split_cases(self.split, tier)] for tier in self.tiers},
            "aggregates": {t: {n: a.to_dict() for n, a in rows.items()} for t, rows in self.aggregates.items()},
            "do_no_harm": {t: {n: asdict(d) for n, d in rows.items()} for t, rows in self.do_no_harm.items()},
            "cases": [c.to_dict() for c in self.cases],
            "envelope": [asdict(e) for e in self.envelope],
            "margins": self.margins,
        }

    def to_json(self, **kwargs) -> str:
        return cli.to_json(self.to_dict(), **kwargs)

    @classmethod
    def from_dict(cls, data: dict) -> BenchmarkResult:
        if data.get("benchmark_version") != BENCHMARK_VERSION:
            raise ValueError(f"benchmark_version {data.get('benchmark_version')!r}, expected {BENCHMARK_VERSION}")
        return cls(
            split=data["split"],
            steps=data["steps"],
            tiers=tuple(data["tiers"]),
            reference=data["reference"],
            cases=[CaseResult.from_dict(c) for c in data["cases"]],
            aggregates={
                t: {n: Aggregate.from_dict(a) for n, a in rows.items()} for t, rows in data["aggregates"].items()
            },
            do_no_harm={t: {n: DoNoHarm(**d) for n, d in rows.items()} for t, rows in data["do_no_harm"].items()},
            envelope=[EnvelopeResult(**e) for e in data["envelope"]],
            margins=data["margins"],
        )

    @classmethod
    def from_json(cls, text: str) -> BenchmarkResult:
        return cls.from_dict(json.loads(text))

    @classmethod
    def load(cls, path: str | Path) -> BenchmarkResult:
        return cls.from_json(Path(path).read_text())


def _case_dict(case: Case) -> dict:
    return {
        "name": case.name,
        "category": case.category,
        "description": case.describe(),
        "reduced_speed": case.reduced_speed,
        "height": case.height,
        "plate": asdict(case.plate),
        "hardware": asdict(case.hardware),
        "turbulence": case.turbulence,
        "seeds": list(case.seeds),
    }


def evaluate_case(
    controllers: dict[str, Controller], tier: str, case: Case, steps: int, open_loop: CaseResult | None = None
) -> CaseResult:
    """Every controller over the case's seeds, scored against the open loop: ``controllers``
    hold :data:`OPEN_LOOP`, or ``open_loop`` is an earlier result of this case holding its
    scores (training's validation reuses it). Cycles are counted in the open loop's period (of
    the start cycle, or measured on its decaying motion after a disturbance start)."""
    done = {}  # the runs made already: the open loop's first, for its period and start
    if open_loop is None:
        if OPEN_LOOP not in controllers:
            raise ValueError(f"evaluate_case needs the open loop among the controllers ({OPEN_LOOP!r})")
        reference = done[OPEN_LOOP, case.seeds[0]] = run_case(controllers[OPEN_LOOP], tier, case, case.seeds[0], steps)
        period = (reference.period or period_in_samples(reference.theta)) * reference.step
        start, fluttering = reference.start, reference.start != "disturbance"
    else:
        period, start, fluttering = open_loop.open_loop_period, open_loop.start, open_loop.fluttering
    scores: dict[str, list[EpisodeScore]] = {}
    for name, controller in controllers.items():
        runs = [done.get((name, seed)) or run_case(controller, tier, case, seed, steps) for seed in case.seeds]
        scores[name] = [replace(score_episode(run, steps, period), seed=seed) for run, seed in zip(runs, case.seeds)]
    reference_scores = scores[OPEN_LOOP] if open_loop is None else open_loop.scores[OPEN_LOOP]
    scores = {
        name: [
            replace(s, normalised=normalised_score(s, r), fluttering=fluttering) for s, r in zip(mine, reference_scores)
        ]
        for name, mine in scores.items()
    }
    return CaseResult(
        tier, case.name, case.category, case.describe(), case.reduced_speed, case.height, start, fluttering, period,
        scores,
    )  # fmt: skip


def score_matrix(cases: list[CaseResult], controller: str) -> np.ndarray:
    """``(seeds, cases)`` normalised scores of ``controller`` on the fluttering ``cases``."""
    columns = [[s.normalised for s in c.scores[controller]] for c in cases if c.fluttering]
    if not columns:
        raise ValueError("score_matrix: no fluttering case")
    return np.array(columns, dtype=float).T


def _do_no_harm(cases: list[CaseResult], members: list[str]) -> DoNoHarm:
    episodes = [s for c in cases if not c.fluttering for name in members for s in c.scores[name]]
    normalised = [s.normalised for s in episodes if s.normalised is not None]
    if len(normalised) != len(episodes):
        raise ValueError("do no harm: every episode must be scored against the open loop first")
    return DoNoHarm(
        len(episodes),
        sum(not s.terminated and score >= 0 for s, score in zip(episodes, normalised)),
        sum(s.success for s in episodes),
        sum(s.terminated for s in episodes),
        min(normalised, default=math.nan),
        max((s.recovery.peak_pitch for s in episodes), default=math.nan),
    )


def envelope_searches(controllers: dict[str, dict], envelope_for: list[str] | None = None) -> list[tuple[str, str]]:
    """The (tier, controller) pairs whose envelope :func:`run_benchmark` searches: every pair, or
    those ``envelope_for`` names (``NAME`` on every tier, ``TIER:NAME`` on one); never the
    ``disturbed`` tier, whose searches would repeat ``realistic`` (they switch the gusts off)."""
    wanted = None if envelope_for is None else set(envelope_for)
    return [
        (tier, name)
        for tier, mine in controllers.items()
        if tier != "disturbed"
        for name in mine
        if wanted is None or {name, f"{tier}:{name}"} & wanted
    ]


def run_benchmark(
    controllers: dict[str, dict[str, Controller]],
    split: str,
    steps: int,
    envelope: bool = False,
    n_jobs: int = -1,
    log_file: Path | None = None,
    envelope_for: list[str] | None = None,
) -> BenchmarkResult:
    """Every case of ``split`` on every tier of ``controllers`` (tier -> its controllers, the
    open loop and :data:`REFERENCE` among them), in one pool of workers; with ``envelope`` also
    the stability searches per height (not for ``disturbed``: the searches switch gusts off, so
    it would repeat ``realistic``; ``envelope_for``: only for these controllers, each ``NAME`` on
    every tier or ``TIER:NAME`` on one)."""
    from joblib import delayed
    from joblib.externals.loky import get_reusable_executor

    from flutter_env.clusters import run_all

    # a fresh pool: loky's leak check measures a worker after its first job, and one that ran other
    # work first (the LCO starts before training, say) would be restarted, with a warning
    get_reusable_executor().shutdown(wait=True)
    jobs = [
        delayed(evaluate_case)(mine, tier, case, steps)
        for tier, mine in controllers.items()
        for case in split_cases(split, tier)
    ]
    n_cases = len(jobs)
    searched: list[tuple[str, str, float | None]] = []  # (tier, controller, height) of each search
    if envelope:
        for tier, name in envelope_searches(controllers, envelope_for):
            for height in ENVELOPE_HEIGHTS:
                jobs.append(delayed(_searches)(controllers[tier][name], tier, height))
                searched.append((tier, name, height))
    found = run_all(jobs, n_jobs, f"benchmark ({split} split)", unit="job", log_file=log_file)
    cases = found[:n_cases]
    searches = [EnvelopeResult(*key, *value) for key, value in zip(searched, found[n_cases:])]
    aggregates, harm = _aggregates(cases, {tier: list(mine) for tier, mine in controllers.items()})
    return BenchmarkResult(split, steps, tuple(controllers), REFERENCE, cases, aggregates, harm, searches)


def _aggregates(cases: list[CaseResult], names: dict[str, list[str]]) -> tuple[dict, dict]:
    """Per tier, the aggregates and do-no-harm summaries of its ``names`` (each controller, and
    each algorithm's training seeds as one group) over the tier's ``cases``."""
    aggregates, harm = {}, {}
    for tier, mine in names.items():
        mine_cases = [c for c in cases if c.tier == tier]
        matrices = {name: score_matrix(mine_cases, name) for name in mine}
        for group, members in _seed_groups(mine).items():  # training seeds as more runs of the same cases
            matrices[group] = np.vstack([matrices[name] for name in members])
        aggregates[tier] = aggregate(matrices, REFERENCE if REFERENCE in mine else None)
        groups = _seed_groups(mine)
        harm[tier] = {name: _do_no_harm(mine_cases, groups.get(name, [name])) for name in aggregates[tier]}
    return aggregates, harm


def _seed_groups(names) -> dict[str, list[str]]:
    """Controllers named ``algorithm@seed`` grouped by algorithm (as ``algorithm (seeds)``)."""
    groups: dict[str, list[str]] = {}
    for name in names:
        if "@" in name:
            groups.setdefault(f"{name.split('@')[0]} (seeds)", []).append(name)
    return groups


def _searches(controller: Controller, tier: str, height: float | None) -> tuple[float | None, float | None]:
    return closed_loop_flutter_speed(controller, tier, height), recovery_envelope(controller, tier, height)
