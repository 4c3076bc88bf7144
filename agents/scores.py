"""Scores of one controlled episode: recovery, regulation and effort, and the normalised score.

An episode of ``N`` steps is cut in two windows. The **recovery** window is its first half:
the controller is switched on in a developed oscillation (or a disturbance) and must bring the
plate back; reported are the flutter periods to settle and to suppress, the peak pitch, the
smallest ground clearance and whether it ended early. The **regulation** window is the last
half: the steady state, where what is left is the response to turbulence, sensor noise and any
static offset; reported are RMS pitch and plunge about zero, the offset and the oscillation.
**Effort**: RMS and peak delivered moment, the share of saturated commands and of steps in
which the actuator's rate limit bound.

The headline score is defined once, here, before any result was seen:

* the cost of a step is the env's default reward cost on the true state,
  ``c = (theta / 0.1)^2 + 0.5 (h / 0.05)^2 + 0.1 (M / M_max)^2`` (:data:`SCORE_WEIGHTS`, the
  delivered moment ``M``); after an early end every step left in a window costs
  :data:`FAILURE_COST`, a plate held at the pitch limit, so ending early never pays;
* each window's mean cost ``J`` is compared with the open loop's ``J_0`` on the same case and
  seed, on a log scale: ``S = ln((J_0 + f) / (J + f)) / ln((J_0 + f) / f)``, 0 for the open loop,
  1 for perfect regulation at zero effort (``J = 0``), negative for a loop worse than doing
  nothing; ``f`` = :data:`COST_FLOOR` is the cost of a 0.001 rad RMS pitch, the resolution below
  which regulation is not credited;
* ``normalised = (S_recovery + S_regulation) / 2``.

Why a log scale: a suppressed plate's regulation cost is thousands of times below the LCO's, so
on a linear scale (or in the return, which the first transient dominates) halving the residual
motion in turbulence moves the score by a thousandth; on the log scale every halving counts the
same. Why two windows weighted alike: getting out of the oscillation safely and holding the
plate still afterwards are the two jobs of a flutter suppression system, and one must not hide
the other. ``success`` is separate: no early end, RMS pitch below :data:`SUCCESS_PITCH` over the
regulation window and a static offset below :data:`SUCCESS_OFFSET`.

Cases where the open loop does not flutter (it decays) are "do no harm" cases: their score is
ill-conditioned (``J_0`` is tiny) and they are reported apart, never in the headline.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from flutter_env.envs.reward import LOG_CEILING, LOG_FLOOR, RewardWeights

__all__ = [
    "EpisodeRun",
    "Recovery",
    "Regulation",
    "Effort",
    "EpisodeScore",
    "score_episode",
    "phase_score",
    "normalised_score",
    "cycles_below",
    "SCORE_WEIGHTS",
    "FAILURE_COST",
    "COST_FLOOR",
    "SUCCESS_PITCH",
    "SUCCESS_OFFSET",
    "SUPPRESSED_PITCH",
    "SATURATED",
    "REGULATION_SHARE",
]

# The cost of a step: the env's default reward cost (theta_ref 0.1 rad, h_ref 0.05 c, plunge 0.5,
# effort 0.1), fixed here so that an env trained with other weights is scored alike.
SCORE_WEIGHTS = RewardWeights()
# The regulation window is the last half of the episode: 100 semichords (about 6 flutter periods)
# of the default 2000-step episode, after at least as long for the recovery.
REGULATION_SHARE = 0.5
# The cost of a plate at the env's 0.5 rad pitch limit, (0.5 / 0.1)^2 = 25: what each step after an
# early end is charged (the env's log reward reaches 0 there).
FAILURE_COST = LOG_CEILING
# The cost of a 0.001 rad RMS pitch, (0.001 / 0.1)^2: a tenth of the success threshold and half the
# realistic tier's pitch-sensor noise, finer than any sensor here resolves (the log reward's floor).
COST_FLOOR = LOG_FLOOR
# success: RMS pitch over the regulation window below 0.01 rad (0.57 degrees, a sixteenth of the
# near-ground LCO's RMS), and a static offset below 0.005 rad (a loop resting there would hold a
# fifth of the full moment's deflection against its own bias).
SUCCESS_PITCH = 0.01
SUCCESS_OFFSET = 0.005
# |theta| below this from some time to the end counts as suppressed (the recovery's count): the
# same 0.57 degrees, 5 times the realistic tier's pitch-sensor noise.
SUPPRESSED_PITCH = 0.01
# A command at this fraction of full authority or more counts as saturated.
SATURATED = 0.999
# The tail over which the settling point (the static offset the recovery settles to) is taken:
# two flutter periods near the ground.
TAIL_SEMICHORDS = 30.0


@dataclass(frozen=True)
class EpisodeRun:
    """The histories of one episode (``k <= steps`` steps run; true states, not measurements).

    Attributes
    ----------
    theta, h : np.ndarray
        ``(k + 1,)`` pitch (rad) and plunge (chords, down positive) from the start.
    clearance : np.ndarray
        ``(k + 1,)`` lowest plate point above the ground (chords; ``inf`` in free air).
    moment : np.ndarray
        ``(k,)`` delivered moment coefficients.
    command : np.ndarray
        ``(k,)`` actions in [-1, 1].
    rate_limited : np.ndarray
        ``(k,)`` whether the actuator's rate limit bound during each step.
    rewards : np.ndarray
        ``(k,)`` the env's rewards.
    termination : str | None
        The env's cause of an early end.
    start : str
        The start the env chose (``"lco"``, ``"switch_on"``, ``"disturbance"``).
    period : int | None
        Steps per cycle of the start state (``None`` after a disturbance start).
    n_elements : int
        Bound elements (one step is ``2 / n_elements`` semichords).
    max_control_moment : float
        The moment coefficient of action 1.
    """

    theta: np.ndarray
    h: np.ndarray
    clearance: np.ndarray
    moment: np.ndarray
    command: np.ndarray
    rate_limited: np.ndarray
    rewards: np.ndarray
    termination: str | None
    start: str
    period: int | None
    n_elements: int
    max_control_moment: float

    @property
    def step(self) -> float:
        """Semichords per step."""
        return 2.0 / self.n_elements

    def to_dict(self) -> dict:
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: dict) -> EpisodeRun:
        arrays = ("theta", "h", "clearance", "moment", "command", "rate_limited", "rewards")
        values: dict[str, Any] = {k: (np.asarray(v, dtype=bool if k == "rate_limited" else float) if k in arrays else v)
                  for k, v in data.items()}  # fmt: skip
        return cls(**values)


@dataclass(frozen=True)
class Recovery:
    """The recovery window (the first half): how the controller gets the plate back.

    ``cycles_to_settle``: flutter periods until ``|theta - rest|`` stays below
    :data:`SUPPRESSED_PITCH` (the rest pitch is the mean over the last 30 semichords), and
    ``cycles_to_suppress`` until ``|theta|`` does; ``None``: never, or the episode ended early.
    ``peak_pitch``: the largest ``|theta|`` of the episode (rad); ``min_clearance``: the smallest
    ground clearance (chords; ``None`` in free air); ``cost``: the window's mean cost.
    """

    cycles_to_settle: float | None
    cycles_to_suppress: float | None
    peak_pitch: float
    min_clearance: float | None
    ground_strike: bool
    termination: str | None
    cost: float


@dataclass(frozen=True)
class Regulation:
    """The regulation window (the last half): RMS pitch (rad) and plunge (chords) about zero,
    the static pitch offset (mean) and the oscillation about it (half the peak-to-peak), and the
    window's mean cost, whose terms (:data:`SCORE_WEIGHTS`) are apart in :attr:`pitch_cost`,
    :attr:`plunge_cost` and :attr:`effort_cost`: what a controller leaves, and at what effort."""

    rms_pitch: float
    rms_plunge: float
    pitch_offset: float
    pitch_oscillation: float
    cost: float

    @property
    def pitch_cost(self) -> float:
        """The pitch's term of :attr:`cost`, ``(rms_pitch / theta_ref)^2``."""
        return (self.rms_pitch / SCORE_WEIGHTS.theta_ref) ** 2

    @property
    def plunge_cost(self) -> float:
        """The plunge's term of :attr:`cost`, ``plunge (rms_plunge / h_ref)^2``."""
        return SCORE_WEIGHTS.plunge * (self.rms_plunge / SCORE_WEIGHTS.h_ref) ** 2

    @property
    def effort_cost(self) -> float:
        """The rest of :attr:`cost`: the delivered moment's term ``effort (M / M_max)^2`` in an
        episode that ran to its end (after an early end, the failure steps' cost too)."""
        return self.cost - self.pitch_cost - self.plunge_cost


@dataclass(frozen=True)
class Effort:
    """RMS and peak delivered moment coefficient over the episode, and the shares of steps
    whose command was saturated and in which the rate limit bound."""

    rms_moment: float
    peak_moment: float
    saturation: float
    rate_limited: float


@dataclass(frozen=True)
class EpisodeScore:
    """The scores of one episode. ``normalised`` is ``None`` until compared with the open loop
    (:func:`normalised_score`); ``fluttering`` is whether the open loop flutters there (the
    score's headline cases) or decays (a "do no harm" case)."""

    seed: int
    start: str
    recovery: Recovery
    regulation: Regulation
    effort: Effort
    success: bool
    normalised: float | None = None
    fluttering: bool | None = None

    @property
    def terminated(self) -> bool:
        return self.recovery.termination is not None

    def to_dict(self) -> dict:
        return _plain(asdict(self))

    @classmethod
    def from_dict(cls, data: dict) -> EpisodeScore:
        parts = {"recovery": Recovery, "regulation": Regulation, "effort": Effort}
        return cls(**{k: parts[k](**v) if k in parts else v for k, v in data.items()})


def score_episode(run: EpisodeRun, steps: int, period: float) -> EpisodeScore:
    """The scores of ``run`` over a window of ``steps`` steps, ``period`` the open loop's flutter
    period in semichords (cycles are counted in it); ``seed`` is left 0 for the caller."""
    if not len(run.theta) - 1 <= steps:
        raise ValueError(f"score_episode: the run has {len(run.theta) - 1} steps, more than the window's {steps}")
    ds = run.step
    struck = run.termination is not None
    theta, plunge = _hold(run.theta, steps + 1), _hold(run.h, steps + 1)
    moment = np.zeros(steps)
    moment[: len(run.moment)] = run.moment
    split = steps - int(round(REGULATION_SHARE * steps))
    recovery_cost, regulation_cost = _window_costs(run, steps, split)
    tail = max(int(round(TAIL_SEMICHORDS / ds)), 2)
    rest = float(np.mean(theta[-tail:]))
    window = theta[split + 1 :]
    settle = None if struck else cycles_below(theta - rest, SUPPRESSED_PITCH, tail, ds, period)
    suppress = None if struck else cycles_below(theta, SUPPRESSED_PITCH, tail, ds, period)
    finite = run.clearance[np.isfinite(run.clearance)]
    recovery = Recovery(
        cycles_to_settle=settle,
        cycles_to_suppress=suppress,
        peak_pitch=float(np.max(np.abs(run.theta))),
        min_clearance=float(np.min(finite)) if finite.size else None,
        ground_strike=run.termination == "ground",
        termination=run.termination,
        cost=recovery_cost,
    )
    regulation = Regulation(
        rms_pitch=_rms(window),
        rms_plunge=_rms(plunge[split + 1 :]),
        pitch_offset=float(np.mean(window)),
        pitch_oscillation=0.5 * float(np.ptp(window)),
        cost=regulation_cost,
    )
    command = np.asarray(run.command)
    effort = Effort(
        rms_moment=_rms(moment),
        peak_moment=float(np.max(np.abs(moment))) if moment.size else 0.0,
        saturation=float(np.mean(np.abs(command) >= SATURATED)) if command.size else 0.0,
        rate_limited=float(np.mean(run.rate_limited)) if len(run.rate_limited) else 0.0,
    )
    success = not struck and regulation.rms_pitch < SUCCESS_PITCH and abs(regulation.pitch_offset) < SUCCESS_OFFSET
    return EpisodeScore(0, run.start, recovery, regulation, effort, bool(success))


def _window_costs(run: EpisodeRun, steps: int, split: int) -> tuple[float, float]:
    """Mean cost per step of the recovery (steps ``1..split``) and regulation windows."""
    w = SCORE_WEIGHTS
    theta, h = np.asarray(run.theta[1:]), np.asarray(run.h[1:])  # the state after each step
    effort = np.asarray(run.moment) / run.max_control_moment
    cost = np.full(steps, FAILURE_COST)
    done = len(theta) - (1 if run.termination is not None else 0)  # the step that ended it is a failure
    cost[:done] = ((theta / w.theta_ref) ** 2 + w.plunge * (h / w.h_ref) ** 2 + w.effort * effort**2)[:done]
    return float(np.mean(cost[:split])), float(np.mean(cost[split:]))


def phase_score(cost: float, open_loop_cost: float) -> float:
    """One window's score: the attenuation of the open loop's mean cost in decades, as a share
    of the attenuation down to :data:`COST_FLOOR` (0: the open loop, 1: zero cost)."""
    f = COST_FLOOR
    return math.log((open_loop_cost + f) / (cost + f)) / math.log((open_loop_cost + f) / f)


def normalised_score(score: EpisodeScore, open_loop: EpisodeScore) -> float:
    """The headline score of ``score`` against the open loop's on the same case and seed: the
    mean of the recovery and regulation windows' :func:`phase_score`."""
    return 0.5 * (
        phase_score(score.recovery.cost, open_loop.recovery.cost)
        + phase_score(score.regulation.cost, open_loop.regulation.cost)
    )


def cycles_below(x: np.ndarray, threshold: float, hold: int, step: float, period: float) -> float | None:
    """Periods until ``|x|`` stays below ``threshold`` (samples ``step`` apart, ``period`` in the
    same unit); ``None`` unless it stays there through the last ``hold`` samples."""
    above = np.nonzero(np.abs(x) >= threshold)[0]
    if above.size == 0:
        return 0.0
    if above[-1] >= len(x) - hold:
        return None
    return (above[-1] + 1) * step / period


def _hold(x: np.ndarray, size: int) -> np.ndarray:
    """``x`` to ``size`` samples, its last value held (an early end keeps its last state)."""
    x = np.asarray(x, dtype=float)
    return np.concatenate([x, np.full(size - len(x), x[-1])]) if len(x) < size else x[:size]


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else 0.0


def _plain(value):
    """Arrays and NumPy scalars as lists and Python numbers, for JSON."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
