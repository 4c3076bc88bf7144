"""The reward: a quadratic cost of the plate's true state and the action, and its form."""

from __future__ import annotations

import math
from dataclasses import dataclass

from flutter_env.envs.checks import is_real

__all__ = ["RewardWeights", "LOG_FLOOR", "LOG_CEILING", "MIN_REFERENCE"]


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the quadratic cost ``c`` and the reward's form (1 for a plate at rest).

    ``c = (theta/theta_ref)^2 + plunge (h/h_ref)^2 + effort a^2``; with the defaults a
    near-ground LCO (H = 0.5, V = 1.95: 0.23 rad, 0.08 c) costs about 3 per step.

    ``form="exp"`` (the default): the reward is ``exp(-c)`` (0.05 in that LCO). ``form="log"``:
    ``1 - ln(1 + c/f) / ln(1 + c_max/f)``, clipped at 0, with ``f`` = :data:`LOG_FLOOR` and
    ``c_max`` = :data:`LOG_CEILING`: the benchmark's log scale of the cost (``agents.scores``), so
    that halving a small residual motion pays as much as halving a large one, where ``exp(-c)``
    hardly changes near rest; still positive, so ending early only loses reward.
    """

    theta_ref: float = 0.1
    h_ref: float = 0.05
    plunge: float = 0.5
    effort: float = 0.1
    form: str = "exp"

    def __post_init__(self) -> None:
        for name in ("theta_ref", "h_ref", "plunge", "effort"):
            value = getattr(self, name)
            if not is_real(value):
                raise TypeError(f"RewardWeights.{name} must be a number, got {value!r}")
        for name in ("theta_ref", "h_ref"):
            # below a micro-unit the squared ratio of an ordinary motion overflows a float
            if not (MIN_REFERENCE <= getattr(self, name) < math.inf):
                raise ValueError(
                    f"RewardWeights.{name} must lie in [{MIN_REFERENCE:g}, inf), got {getattr(self, name)!r}"
                )
        for name in ("plunge", "effort"):
            if not 0 <= getattr(self, name) < math.inf:
                raise ValueError(f"RewardWeights.{name} must be finite and >= 0, got {getattr(self, name)!r}")
        if self.form not in ("exp", "log"):
            raise ValueError(f"RewardWeights.form must be 'exp' or 'log', got {self.form!r}")

    def cost(self, theta: float, h: float, action: float) -> float:
        return (theta / self.theta_ref) ** 2 + self.plunge * (h / self.h_ref) ** 2 + self.effort * action**2

    def reward(self, cost: float) -> float:
        """The reward of a step of this cost (0 for a non-finite cost, a failed step)."""
        if not math.isfinite(cost):
            return 0.0
        if self.form == "exp":
            return math.exp(-cost)
        return max(0.0, 1.0 - math.log1p(cost / LOG_FLOOR) / math.log1p(LOG_CEILING / LOG_FLOOR))


# The smallest reference pitch or plunge of the reward (rad, chords).
MIN_REFERENCE = 1e-6
# The log reward's floor and ceiling: the cost of a 0.001 rad RMS pitch (the benchmark's floor,
# agents.scores.COST_FLOOR) and of a plate at the 0.5 rad pitch limit (its failure cost).
LOG_FLOOR = 1e-4
LOG_CEILING = 25.0
