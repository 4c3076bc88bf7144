"""Gaming probes: controllers that try to fool a score without suppressing the flutter properly.

A score worth trusting ranks each of them below a controller that brings the plate to rest
(tests/test_benchmark.py and docs/control.md show that the benchmark's do).
"""

from __future__ import annotations

import numpy as np

from agents.controllers import Controller, VelocityFeedback

__all__ = ["ConstantMoment", "BangBang", "BiasedLoop", "probes"]


class ConstantMoment(Controller):
    """The full moment, always, with no sensing: it holds the plate nose up and away from the
    ground, which an amplitude-only score mistakes for suppression."""

    name = "constant_moment"

    def predict(self, observation: np.ndarray) -> np.ndarray:
        return np.ones(1, dtype=np.float32)


class BangBang(Controller):
    """Always saturated, against the sign of the pitch rate: it damps the flutter at the full
    moment's cost and chatters about rest."""

    name = "bang_bang"

    def predict(self, observation: np.ndarray) -> np.ndarray:
        rate = self._newest(observation)[self._channel("theta_rate")]
        return np.array([-1.0 if rate > 0 else 1.0], dtype=np.float32)


class BiasedLoop(VelocityFeedback):
    """The velocity feedback plus a constant 0.6 of full command: it damps the oscillation and
    rests at a static pitch offset of about 0.03 rad (no oscillation is not at rest)."""

    bias: float = 0.6
    name: str = "biased_loop"

    def predict(self, observation: np.ndarray) -> np.ndarray:
        return np.clip(super().predict(observation) + self.bias, -1.0, 1.0).astype(np.float32)


def probes() -> dict[str, Controller]:
    """The probes, named, on the ideal tier's observation (built fresh: controllers keep state)."""
    return {"bang_bang": BangBang(), "constant_moment": ConstantMoment(), "biased_loop": BiasedLoop(2.0, -4.0)}
