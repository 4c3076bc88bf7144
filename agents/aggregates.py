"""Aggregates over cases and seeds, as RL results are reported now (rliable, Agarwal et al. 2021).

Scores are arranged as rliable's matrices: ``(runs, cases)``, one column per case of a split and
one row per run, a run being an episode seed (and, for learned controllers, a training seed x
an episode seed). The interquartile mean (IQM: the mean of the middle half of all scores), the
mean and the median of per-case means come with 95 % stratified bootstrap confidence intervals
(runs resampled within each case); the probability of improvement ``P(X > Y)`` of a controller
over the reference is the share of run pairs, averaged over cases, in which it scores higher,
also with its interval; performance profiles give the share of runs above each score.
Bootstrap replications are drawn from fixed seeds: the same scores give the same intervals
(rliable's stratified bootstraps draw their indices from NumPy's global generator, whatever
``random_state`` they are given, so each call seeds that generator and restores it afterwards).
Each controller's seed comes from its name, so that its interval does not move when other
controllers are evaluated beside it.
"""

from __future__ import annotations

import contextlib
import zlib
from collections.abc import Iterator
from dataclasses import asdict, dataclass

import numpy as np

__all__ = [
    "Interval",
    "Aggregate",
    "aggregate",
    "probability_of_improvement",
    "difference",
    "performance_profile",
    "REPS",
    "improvement",
    "CONFIDENCE",
]

CONFIDENCE = 0.95
# Bootstrap replications: 2000 settle the percentile intervals' second digit.
REPS = 2000
SEED = 0  # of every bootstrap


@dataclass(frozen=True)
class Interval:
    """A point estimate and its 95 % confidence interval."""

    value: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.value:.3f} [{self.low:.3f}, {self.high:.3f}]"


@dataclass(frozen=True)
class Aggregate:
    """A controller's aggregates over a split's fluttering cases on one tier."""

    iqm: Interval
    mean: Interval
    median: Interval
    probability_of_improvement: Interval | None  # over the reference; None for the reference itself
    runs: int
    cases: int

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Aggregate:
        poi = data["probability_of_improvement"]
        return cls(
            Interval(**data["iqm"]),
            Interval(**data["mean"]),
            Interval(**data["median"]),
            None if poi is None else Interval(**poi),
            data["runs"],
            data["cases"],
        )


@contextlib.contextmanager
def _seeded(offset: int = 0, name: str = "") -> Iterator[None]:
    """NumPy's global generator seeded for one bootstrap (of the controller ``name``), then
    restored as it was."""
    saved = np.random.get_state()
    np.random.seed((SEED + offset + zlib.crc32(name.encode())) % 2**32)
    try:
        yield
    finally:
        np.random.set_state(saved)


def _interval(point: float, bounds: np.ndarray) -> Interval:
    return Interval(float(point), float(bounds[0]), float(bounds[1]))


def aggregate(scores: dict[str, np.ndarray], reference: str | None = None, reps: int = REPS) -> dict[str, Aggregate]:
    """IQM, mean and median with intervals of each controller's ``(runs, cases)`` matrix, and
    its probability of improvement over ``reference`` (one of the keys); ``reps`` bootstrap
    replications."""
    from rliable import library, metrics

    def estimators(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x), metrics.aggregate_median(x)])

    found = {}
    for name, matrix in scores.items():
        _check(name, matrix)
        with _seeded(name=name):
            points, intervals = library.get_interval_estimates(
                {name: matrix}, estimators, reps=reps, confidence_interval_size=CONFIDENCE
            )
        iqm, mean, median = (_interval(points[name][i], intervals[name][:, i]) for i in range(3))
        poi = None
        if reference is not None and name != reference:
            poi = probability_of_improvement(matrix, scores[reference], reps)
        found[name] = Aggregate(iqm, mean, median, poi, matrix.shape[0], matrix.shape[1])
    return found


def improvement(x: np.ndarray, y: np.ndarray) -> float:
    """rliable's ``metrics.probability_of_improvement`` (the Mann-Whitney statistic ``P(X > Y) +
    P(X = Y) / 2`` of each case's runs, averaged over cases), computed for all cases at once:
    rliable's calls SciPy's test once per case, which made one bootstrap of 32 cases take 15 s."""
    greater = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    ties = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return float(np.mean(greater + 0.5 * ties))


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = REPS) -> Interval:
    """``P(X > Y)`` over the cases (columns) of two score matrices, with its interval."""
    from rliable import library

    _check("x", x)
    _check("y", y)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"probability_of_improvement: {x.shape[1]} and {y.shape[1]} cases; they must be the same")
    with _seeded(1000):
        points, intervals = library.get_interval_estimates(
            {"pair": (x, y)}, improvement, reps=reps,
            confidence_interval_size=CONFIDENCE,
        )  # fmt: skip
    return _interval(np.ravel(points["pair"])[0], np.ravel(intervals["pair"]))


def difference(x: np.ndarray, y: np.ndarray, reps: int = REPS) -> Interval:
    """``IQM(X) - IQM(Y)`` with its stratified bootstrap interval (runs resampled per case)."""
    from rliable import library, metrics

    def gap(a: np.ndarray, b: np.ndarray) -> float:
        return metrics.aggregate_iqm(a) - metrics.aggregate_iqm(b)

    with _seeded(2000):
        points, intervals = library.get_interval_estimates(
            {"pair": (x, y)}, gap, reps=reps, confidence_interval_size=CONFIDENCE
        )
    return _interval(np.ravel(points["pair"])[0], np.ravel(intervals["pair"]))


def performance_profile(
    scores: dict[str, np.ndarray], thresholds: np.ndarray, reps: int = REPS
) -> dict[str, np.ndarray]:
    """``(3, len(thresholds))`` per controller: the share of runs scoring above each threshold
    and its interval's low and high rows."""
    from rliable import library

    found = {}
    for name, matrix in scores.items():
        with _seeded(3000, name):
            profiles, intervals = library.create_performance_profile(
                {name: matrix}, thresholds, reps=reps, confidence_interval_size=CONFIDENCE
            )
        found[name] = np.vstack([profiles[name], intervals[name]])
    return found


def _check(name: str, matrix: np.ndarray) -> None:
    if matrix.ndim != 2 or matrix.size == 0 or not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name}: scores must be a finite (runs, cases) matrix, got shape {np.shape(matrix)}")
