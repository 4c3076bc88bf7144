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
from agents.policy_file import MLPActor, PolicyFile, actor_from_sb3, make_actor

__all__ = ["ValidationCallback", "Validation", "Validator", "validate"]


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


class Validator:
    """Validations of a policy in training, by any trainer (module docstring): each :meth:`check`
    plays the tier's validation split with an actor's weights and keeps the best.

    Parameters
    ----------
    spec
        The policy's description (the actor's architecture and observations).
    tier
        The tier whose validation split is played.
    make_controller
        The benchmark controller of an actor (the policy alone, or its residual loop).
    log
        Where the validation lines go (the terminal and the training log).
    steps
        Steps of each validation episode.
    """

    def __init__(
        self,
        spec: PolicyFile,
        tier: str,
        make_controller: Callable[[MLPActor], Controller],
        log: Callable[[str], None] = print,
        steps: int = 2000,
    ) -> None:
        self.spec, self.tier, self.make_controller, self.log, self.steps = spec, tier, make_controller, log, steps
        self.best: Validation | None = None
        self.best_weights: dict[str, np.ndarray] | None = None
        self.passed_at: tuple[float, int] | None = None  # (seconds, steps) of the first validation passed
        self.history: list[Validation] = []
        self.start = time.perf_counter()  # when training began (reset it there)
        self._references: list | None = None

    def _open_loop(self) -> list:
        from joblib import Parallel, delayed

        from agents.benchmark import evaluate_case
        from agents.splits import split_cases

        cases = split_cases("validation", self.tier)
        return Parallel(n_jobs=2)(
            delayed(evaluate_case)({"open_loop": OpenLoop()}, self.tier, c, self.steps) for c in cases
        )

    def check(self, weights: dict[str, np.ndarray], env_steps: int) -> Validation:
        """Validate the actor of ``weights`` after ``env_steps`` of training; keep it if best."""
        self._references = self._references or self._open_loop()
        controller = self.make_controller(make_actor(self.spec, weights))
        found = Validation(env_steps, *validate(controller, self.tier, self._references, self.steps))
        self.history.append(found)
        best = found.better_than(self.best)
        if best:
            self.best, self.best_weights = found, weights
        elapsed = time.perf_counter() - self.start
        self.log(
            f"[validation] {found.steps:,} steps, {elapsed:.0f} s: {found.successes}/{found.episodes} succeed, "
            f"{found.ended_early} ended early, mean score {found.mean_score:.3f}" + (" (best so far)" if best else "")
        )
        if found.passed and self.passed_at is None:
            self.passed_at = (elapsed, found.steps)
        return found


class ValidationCallback(BaseCallback):
    """Every ``every`` environment steps, validate the SB3 policy being trained with
    :attr:`validator` (a :class:`Validator` of ``spec``, ``tier``, ``make_controller``, ``log``
    and ``steps``); with ``stop``, end training at the first validation passed."""

    def __init__(
        self,
        every: int,
        spec: PolicyFile,
        tier: str,
        make_controller: Callable[[MLPActor], Controller],
        stop: bool = True,
        log: Callable[[str], None] = print,
        steps: int = 2000,
    ) -> None:
        super().__init__()
        self.every, self.stop, self.spec = every, stop, spec
        self.validator = Validator(spec, tier, make_controller, log, steps)
        self._next = every

    def _on_training_start(self) -> None:
        self.validator.start = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps < self._next:
            return True
        self._next += self.every
        return self.check()

    def check(self) -> bool:
        """Validate now; ``False`` to stop training."""
        first = self.validator.passed_at is None
        found = self.validator.check(actor_from_sb3(self.model.policy, self.spec), self.num_timesteps)
        return not (self.stop and found.passed and first)
