"""Model selection during training on the validation split, never on the test split.

:class:`ValidationCallback` plays the tier's validation cases (:mod:`agents.splits`) with the
policy being trained, every ``every`` environment steps, scores it as the benchmark does
(:mod:`agents.scores`, against the open loop's episodes, played once) and keeps the best policy
seen: the most successful episodes on the fluttering cases, then the highest mean normalised
score. With ``stop`` it ends training once the policy succeeds on every fluttering validation
episode with no early end anywhere (the main job's criterion).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.controllers import Controller, OpenLoop
from agents.policy_file import MLPActor, PolicyFile, actor_from_sb3

__all__ = ["ValidationCallback", "Validation", "validate"]


@dataclass(frozen=True)
class Validation:
    """A policy on a validation split: successes out of the fluttering episodes, early ends
    (every case), and the mean normalised score over the fluttering episodes."""

    steps: int
    successes: int
    episodes: int
    ended_early: int
    mean_score: float

    @property
    def passed(self) -> bool:
        return self.successes == self.episodes and self.ended_early == 0

    def better_than(self, other: Validation | None) -> bool:
        return other is None or (self.successes, self.mean_score) > (other.successes, other.mean_score)


def validate(controller: Controller, tier: str, references: list, steps: int, n_jobs: int = 2) -> tuple:
    """Scores of ``controller`` on the cases of ``references`` (the open loop's results of each
    validation case): ``(successes, episodes, ended early, mean normalised score)``."""
    from joblib import Parallel, delayed

    from agents.benchmark import evaluate_case
    from agents.splits import split_cases

    cases = {c.name: c for c in split_cases("validation", tier)}
    results = Parallel(n_jobs=n_jobs)(
        delayed(evaluate_case)({"policy": controller}, tier, cases[r.case], steps, open_loop=r) for r in references
    )
    flutter = [s for r in results if r.fluttering for s in r.scores["policy"]]
    ended = sum(s.terminated for r in results for s in r.scores["policy"])
    return sum(s.success for s in flutter), len(flutter), ended, float(np.mean([s.normalised for s in flutter]))


class ValidationCallback(BaseCallback):
    """Every ``every`` environment steps, validate the policy being trained (module docstring).

    Parameters
    ----------
    every
        Environment steps between validations.
    spec
        The policy's description (the actor's architecture and observations).
    tier
        The tier whose validation split is played.
    make_controller
        The benchmark controller of an actor (the policy alone, or its residual loop).
    stop
        End training once a validation is passed.
    log
        Where the validation lines go (the terminal and the training log).
    """

    def __init__(
        self,
        every: int,
        spec: PolicyFile,
        tier: str,
        make_controller: Callable[[MLPActor], Controller],
        stop: bool = True,
        log=print,
        steps: int = 2000,
    ) -> None:
        super().__init__()
        self.every, self.spec, self.tier, self.make_controller = every, spec, tier, make_controller
        self.stop, self.log, self.steps = stop, log, steps
        self.best: Validation | None = None
        self.best_weights: dict[str, np.ndarray] | None = None
        self.passed_at: tuple[float, int] | None = None  # (seconds, steps) of the first validation passed
        self.history: list[Validation] = []
        self._next = every
        self._start = time.perf_counter()
        self._references: list | None = None

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()

    def _open_loop(self) -> list:
        from joblib import Parallel, delayed

        from agents.benchmark import evaluate_case
        from agents.splits import split_cases

        cases = split_cases("validation", self.tier)
        return Parallel(n_jobs=2)(
            delayed(evaluate_case)({"open_loop": OpenLoop()}, self.tier, c, self.steps) for c in cases
        )

    def _on_step(self) -> bool:
        if self.num_timesteps < self._next:
            return True
        self._next += self.every
        return self.check()

    def check(self) -> bool:
        """Validate now; ``False`` to stop training."""
        self._references = self._references or self._open_loop()
        weights = actor_from_sb3(self.model.policy, self.spec)
        controller = self.make_controller(MLPActor(self.spec, weights))
        found = Validation(self.num_timesteps, *validate(controller, self.tier, self._references, self.steps))
        self.history.append(found)
        best = found.better_than(self.best)
        if best:
            self.best, self.best_weights = found, weights
        elapsed = time.perf_counter() - self._start
        self.log(
            f"[validation] {found.steps:,} steps, {elapsed:.0f} s: {found.successes}/{found.episodes} succeed, "
            f"{found.ended_early} ended early, mean score {found.mean_score:.3f}" + (" (best so far)" if best else "")
        )
        if found.passed and self.passed_at is None:
            self.passed_at = (elapsed, found.steps)
            return not self.stop
        return True
