"""Gaming probes: controllers that try to fool a score without suppressing the flutter properly.

A score worth trusting ranks each of them below the reference, or refuses them ``success``
(``tests/test_benchmark.py`` and docs/control.md show that the benchmark's do). Each probe reads
the channels of the tier it is built for (:func:`probes`).
"""

from __future__ import annotations

import numpy as np

from agents.controllers import Controller, GainScheduledLQG, VelocityFeedback
from agents.linear_model import OUTPUTS

__all__ = ["ConstantMoment", "BangBang", "BiasedLoop", "BiasedLQG", "probes"]


class ConstantMoment(Controller):
    """The full moment, always, with no sensing: it holds the plate nose up and away from the
    ground, which an amplitude-only score mistakes for suppression."""

    name = "constant_moment"

    def __init__(self, observations: tuple[str, ...] = OUTPUTS) -> None:
        self.observations = tuple(observations)

    def predict(self, observation: np.ndarray) -> np.ndarray:
        return np.ones(1, dtype=np.float32)


class BangBang(Controller):
    """Always saturated, against the sign of the pitch rate: it damps the flutter at the full
    moment's cost and chatters about rest."""

    name = "bang_bang"

    def __init__(self, observations: tuple[str, ...] = OUTPUTS) -> None:
        self.observations = tuple(observations)
        self._rate = self._channel("theta_rate")

    def predict(self, observation: np.ndarray) -> np.ndarray:
        rate = self._newest(observation)[self._rate]
        return np.array([-1.0 if rate > 0 else 1.0], dtype=np.float32)


class BiasedLoop(VelocityFeedback):
    """The velocity feedback plus a constant 0.6 of full command: it damps the oscillation and
    rests at a static pitch offset of about 0.03 rad (no oscillation is not at rest)."""

    bias: float = 0.6
    name: str = "biased_loop"

    def predict(self, observation: np.ndarray) -> np.ndarray:
        return np.clip(super().predict(observation) + self.bias, -1.0, 1.0).astype(np.float32)


class BiasedLQG(GainScheduledLQG):
    """The gain-scheduled LQG with a constant 0.1 of full command added: as good a loop as the
    reference, resting at a small static offset (a few thousandths of a radian)."""

    name = "biased_lqg"
    bias = 0.1

    def adjusted(self, commands: np.ndarray, observation: np.ndarray) -> np.ndarray:
        return commands + self.bias


def probes(tier: str, schedule=None) -> dict[str, Controller]:
    """The probes on ``tier``'s channels (built fresh: controllers keep state); ``schedule``: the
    tier's gain schedule, for the biased LQG (built when not given)."""
    from agents.baselines import VELOCITY_GAINS, tier_channels, tier_schedule

    observations, _ = tier_channels(tier)
    pitch_gain, plunge_gain = VELOCITY_GAINS
    return {
        "bang_bang": BangBang(observations),
        "constant_moment": ConstantMoment(observations),
        "biased_loop": BiasedLoop(pitch_gain, plunge_gain if "h_rate" in observations else 0.0, observations),
        "biased_lqg": BiasedLQG(schedule or tier_schedule(tier), observations),
    }
