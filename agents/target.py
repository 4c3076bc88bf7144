"""The training target and the callback that stops training when a policy first meets it.

Target (V = 1.95, H = 0.5, from the developed open-loop LCO, deterministic policy): at least
95 % of the pitch amplitude removed within 10 open-loop flutter cycles, no ground strike, and
the plate resting within ``REST_PITCH`` of zero pitch over the episode's last flutter cycle.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.baselines import DESIGN_POINT
from agents.controllers import Controller, OpenLoop, PolicyController
from agents.episodes import run_episode
from agents.policy_file import PolicyFile, actor_from_sb3, make_actor
from agents.scores import cycles_below

__all__ = ["TargetResult", "meets_target", "TargetCallback", "REST_PITCH", "TARGET_REDUCTION", "TARGET_CYCLES"]

TARGET_REDUCTION = 0.95  # share of the open-loop pitch amplitude removed
TARGET_CYCLES = 10.0  # open-loop flutter cycles allowed to get there
REST_PITCH = 0.0005  # rad: what "at rest" means (a tenth of a degree is 0.0017 rad)
TARGET_STEPS = 3000  # about 20 flutter cycles near the ground


@dataclass(frozen=True)
class TargetResult:
    met: bool
    pitch_reduction: float
    cycles_to_suppress: float | None
    rest_pitch: float
    ground_strike: bool


def _amplitude(x: np.ndarray) -> float:
    """Half the peak-to-peak over the last fifth of a history."""
    tail = x[-max(len(x) // 5, 2) :]
    return 0.5 * float(tail.max() - tail.min())


class _Reference:
    """The open-loop run of the target episode (computed once)."""

    def __init__(self, seed: int) -> None:
        run = run_episode(OpenLoop(), "ideal", *DESIGN_POINT, seed, TARGET_STEPS)
        self.pitch = _amplitude(run.theta)
        assert run.period is not None, "the target's open loop flutters"
        self.period_steps = int(run.period)  # the developed LCO's


def meets_target(controller: Controller, seed: int = 0, reference: _Reference | None = None) -> TargetResult:
    """Run the target episode with ``controller`` and judge it."""
    reference = reference or _Reference(seed)
    run = run_episode(controller, "ideal", *DESIGN_POINT, seed, TARGET_STEPS)
    theta = run.theta
    struck = run.termination is not None
    threshold = (1.0 - TARGET_REDUCTION) * reference.pitch
    # below the threshold for the last period (and the step that ends it)
    cycles = None if struck else cycles_below(theta, threshold, reference.period_steps + 1, 1.0, reference.period_steps)
    reduction = 1.0 - _amplitude(theta) / reference.pitch
    rest = float(np.max(np.abs(theta[-reference.period_steps :])))
    met = (
        reduction >= TARGET_REDUCTION
        and cycles is not None
        and cycles <= TARGET_CYCLES
        and not struck
        and rest <= REST_PITCH
    )
    return TargetResult(bool(met), reduction, cycles, rest, run.termination == "ground")


class TargetCallback(BaseCallback):
    """Every ``every`` environment steps, run the target episode; record the wall time (from the
    start of training) at which it is first met and, with ``stop=True``, stop training there."""

    def __init__(self, every: int, spec: PolicyFile, stop: bool = True, log=print) -> None:
        super().__init__()
        self.every, self.spec, self.stop, self.log = every, spec, stop, log
        self.met_at: float | None = None
        self.met_steps: int | None = None
        self._next = every
        self._start = time.perf_counter()
        self._reference: _Reference | None = None

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps < self._next:
            return True
        self._next += self.every
        self._reference = self._reference or _Reference(0)
        actor = make_actor(self.spec, actor_from_sb3(self.model.policy, self.spec))
        result = meets_target(PolicyController.from_actor(actor), reference=self._reference)
        elapsed = time.perf_counter() - self._start
        cycles = "-" if result.cycles_to_suppress is None else f"{result.cycles_to_suppress:.1f}"
        self.log(
            f"[target] {self.num_timesteps:,} steps, {elapsed:.0f} s: pitch reduction {result.pitch_reduction:.1%}, "
            f"cycles {cycles}, rest {result.rest_pitch:.5f} rad" + (" - met" if result.met else "")
        )
        if result.met and self.met_at is None:
            self.met_at, self.met_steps = elapsed, self.num_timesteps
            return not self.stop
        return True
