"""Headroom probes: stronger variants of the gain-scheduled LQG, to ask how much a tier's score
leaves to gain beyond the reference.

On the realistic tier nearly all of the reference's shortfall from a perfect score is the
recovery window (the regulation window already sits near the score's floor), and the recovery is
limited by the actuator's authority. If using more of that authority, by a higher loop gain, by
the full moment against the pitch rate while the motion is large, or by a linear design that
prices the moment as the score does, does not beat the reference, a learned controller that ties
it is near what the tier allows (docs/control.md). In turbulence the classical steps beyond the
reference are a filter that expects more model error, a design that models the turbulence itself
(its spectrum and its way to the plate's motion), and a loop that keeps the reference for the
large motion and, once the plate has settled, regulates with a design of the score's own control
weight (the benchmark's ``phased_lqg`` baseline; here its version that models the turbulence);
beside them a learned controller is measured.

Two probes are bounds, not loops a tier allows: the gain-scheduled LQG and the MPC designed for
and given exact, undelayed measurements of the tier's channels (the operating point's too), on
the tier's actuator, in the tier's own episodes. What they gain over the reference is what
perfect estimation buys these designs; where that is within the interval of a tie, a loop with
the tier's sensors has little to gain by estimating better (a nonlinear one could still differ).
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np

from agents.controllers import Controller, GainScheduledLQG, PhasedLQG
from agents.linear_model import ModelGrid
from agents.lqg import GainSchedule
from agents.mpc import GainScheduledMPC
from flutter_env.envs.actuation import Actuator, Sensors

__all__ = [
    "AmplifiedLQG",
    "SwitchedLQG",
    "RedesignedLQG",
    "PhasedProbe",
    "ExactSensing",
    "ExactlySensedLQG",
    "ExactlySensedMPC",
    "headroom_probes",
    "AMPLIFICATIONS",
    "SWITCH_PITCHES",
    "MODEL_ERROR_FACTORS",
]

# Loop gains over the reference's: up to twice its command, where it saturates far more often.
AMPLIFICATIONS = (1.5, 2.0)
# Model errors the redesigned filter assumes, over the reference's: in turbulence the plate's motion
# departs from the model's by the gusts' response, which the reference's filter does not expect.
MODEL_ERROR_FACTORS = (10.0, 100.0)
# Pitches (rad) above which the switched loop applies the full moment: about half and a quarter
# of a near-ground LCO's amplitude (0.23 rad at V = 1.95, H = 0.5).
SWITCH_PITCHES = (0.1, 0.05)


def _positive(owner: str, name: str, value: float) -> None:
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{owner}: {name} must be finite and > 0, got {value!r}")


class AmplifiedLQG(GainScheduledLQG):
    """The gain-scheduled LQG with its command multiplied by ``gain`` (then clipped)."""

    def __init__(self, gain: float, schedule, observations: tuple[str, ...]) -> None:
        _positive("AmplifiedLQG", "gain", gain)
        super().__init__(schedule, observations)
        self.gain = gain
        self.name = f"amplified_lqg_{gain:g}"
        self.description = f"gain-scheduled LQG, command × {gain:g}"

    def adjusted(self, commands: np.ndarray, observation: np.ndarray) -> np.ndarray:
        return self.gain * commands


class SwitchedLQG(GainScheduledLQG):
    """The full moment against the measured pitch rate while the measured |pitch| exceeds
    ``pitch`` (rad), the gain-scheduled LQG below it: bang-bang damping of the large motion,
    linear regulation of the small one. The filters run throughout, fed what is applied."""

    def __init__(self, pitch: float, schedule, observations: tuple[str, ...]) -> None:
        _positive("SwitchedLQG", "pitch", pitch)
        super().__init__(schedule, observations)
        self.pitch = pitch
        self.name = f"switched_lqg_{pitch:g}"
        self.description = f"full moment against the pitch rate while \\|θ\\| > {pitch:g} rad, then the LQG"
        self._theta, self._rate = self._channel("theta"), self._channel("theta_rate")

    def adjusted(self, commands: np.ndarray, observation: np.ndarray) -> np.ndarray:
        newest = self._newest(observation)
        if abs(newest[self._theta]) > self.pitch:
            return np.array([-1.0 if newest[self._rate] > 0 else 1.0])
        return commands


class RedesignedLQG(GainScheduledLQG):
    """The gain-scheduled LQG redesigned on the tier's grid with some of its LQG weights changed
    (``changes``: fields of :class:`agents.lqg.LQGWeights` over the reference's
    :data:`agents.baselines.SCHEDULE_WEIGHTS`), or modelling the tier's turbulence
    (``gust_aware``). The probes: the score's own control weight (the reference prices the
    moment higher, so that the lagging, rate-limited actuator stays off its limits from a
    switch-on state); a filter that assumes more model error (the reference's models the plate
    alone, the turbulence not at all); a design that models the turbulence, at the reference's
    weights and at the score's control weight."""

    def __init__(
        self,
        tier: str,
        observations: tuple[str, ...],
        models: ModelGrid | None = None,
        *,
        gust_aware: bool = False,
        **changes: float,
    ) -> None:
        from agents.baselines import SCHEDULE_WEIGHTS, tier_schedule

        weights = replace(SCHEDULE_WEIGHTS, **changes)
        super().__init__(tier_schedule(tier, weights=weights, gust_aware=gust_aware, models=models), observations)
        self.name = "_".join(["redesigned_lqg", *(["gust_aware"] if gust_aware else []),
                              *(f"{key}_{value:g}" for key, value in changes.items())])  # fmt: skip
        self.design_change = _designed(weights, gust_aware)
        self.description = f"gain-scheduled LQG {self.design_change}"


def _designed(weights, gust_aware: bool) -> str:
    """How a design differs from the reference's, as the tables say it (after "gain-scheduled LQG")."""
    from agents.baselines import SCHEDULE_WEIGHTS
    from agents.scores import SCORE_WEIGHTS

    parts = ["modelling the turbulence"] if gust_aware else []
    if weights.control_weight != SCHEDULE_WEIGHTS.control_weight:
        whose = "the score's" if weights.control_weight == SCORE_WEIGHTS.effort else "a"
        parts.append(f"designed with {whose} control weight ({weights.control_weight:g}; the reference's "
                     f"{SCHEDULE_WEIGHTS.control_weight:g})")  # fmt: skip
    if weights.process_noise != SCHEDULE_WEIGHTS.process_noise:
        factor = weights.process_noise / SCHEDULE_WEIGHTS.process_noise
        parts.append(f"whose filter assumes {factor:g} × the reference's model error")
    return ", ".join(parts)


class PhasedProbe(PhasedLQG):
    """The phased loop (:class:`agents.controllers.PhasedLQG`) of the reference and a redesign."""

    def __init__(self, recovery: GainScheduledLQG, regulation: RedesignedLQG) -> None:
        super().__init__(recovery, regulation)
        self.name = f"phased_{regulation.name}"
        self.description = f"the reference until settled, then the LQG {regulation.design_change}"


class ExactSensing:
    """A loop given exact, undelayed measurements of its channels: its env is the tier's with
    ideal sensors (the plate, its start and any gust are drawn before any sensor noise, so each
    episode is the tier's own). Mixed into a loop designed for those sensors."""

    description: str

    @property
    def env_arguments(self) -> dict:
        return {**super().env_arguments, "sensors": Sensors()}  # type: ignore[misc]


class ExactlySensedLQG(ExactSensing, GainScheduledLQG):
    """The gain-scheduled LQG designed for and given exact, undelayed measurements
    (``schedule``: the tier's designs for ideal sensors)."""

    def __init__(self, schedule: GainSchedule, observations: tuple[str, ...]) -> None:
        super().__init__(schedule, observations)
        self.name = "exactly_sensed_lqg"
        self.description = "gain-scheduled LQG given exact, undelayed measurements (a bound)"


class ExactlySensedMPC(ExactSensing, GainScheduledMPC):
    """The gain-scheduled MPC (:mod:`agents.mpc`) designed for and given exact, undelayed
    measurements (``regulation``: the phased loop's designs for ideal sensors), on ``actuator``."""

    def __init__(self, regulation: GainSchedule, actuator: Actuator, observations: tuple[str, ...]) -> None:
        super().__init__(regulation, actuator, observations)
        self.name = "exactly_sensed_mpc"
        self.description = "gain-scheduled MPC given exact, undelayed measurements (a bound)"


def headroom_probes(
    tier: str, schedule: GainSchedule | None = None, models: ModelGrid | None = None
) -> dict[str, Controller]:
    """The headroom probes on ``tier``'s channels (built fresh: controllers keep state);
    ``schedule``: the tier's gain schedule (built when not given; the redesigned ones always are,
    on the tier's models, ``models`` or identified once, and its models with the gust channel).
    The designs that model the turbulence, and the phased loop on them, on the tiers that have
    it (the plain phased loop is a baseline: :func:`agents.baselines.build_controllers`), and
    the bounds of exact sensing (:class:`ExactSensing`)."""
    from agents.baselines import (
        PHASED_WEIGHTS,
        SCHEDULE_WEIGHTS,
        tier_actuator,
        tier_channels,
        tier_models,
        tier_schedule,
    )
    from flutter_env.envs.tiers import TIERS
    from flutter_env.params import Turbulence

    observations, _ = tier_channels(tier)
    models = models or tier_models(tier)
    schedule = schedule or tier_schedule(tier, models=models)
    turbulent = isinstance(TIERS[tier].settings.get("gust"), Turbulence)
    cheap = PHASED_WEIGHTS.control_weight  # the score's
    probes: list[Controller] = [AmplifiedLQG(g, schedule, observations) for g in AMPLIFICATIONS]
    probes += [SwitchedLQG(p, schedule, observations) for p in SWITCH_PITCHES]
    probes.append(RedesignedLQG(tier, observations, models, control_weight=cheap))
    probes += [RedesignedLQG(tier, observations, models, process_noise=f * SCHEDULE_WEIGHTS.process_noise)
               for f in MODEL_ERROR_FACTORS]  # fmt: skip
    if turbulent:
        gusty = tier_models(tier, gust_aware=True)
        probes.append(RedesignedLQG(tier, observations, gusty, gust_aware=True))
        regulation = RedesignedLQG(tier, observations, gusty, gust_aware=True, control_weight=cheap)
        # the phased loop regulates with a copy of the design (a loop keeps its filters' state)
        probes += [regulation, PhasedProbe(GainScheduledLQG(schedule, observations), copy.deepcopy(regulation))]
    exact = Sensors()
    probes.append(ExactlySensedLQG(tier_schedule(tier, models=models, sensors=exact), observations))
    regulation_exact = tier_schedule(tier, weights=PHASED_WEIGHTS, models=models, sensors=exact)
    probes.append(ExactlySensedMPC(regulation_exact, tier_actuator(tier), observations))
    return {p.name: p for p in probes}
