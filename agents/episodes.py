"""Controlled episodes on a tier, and the closed-loop stability searches.

``run_episode`` plays one episode of a tier's environment at a given operating point and plate
and returns its histories (:class:`agents.scores.EpisodeRun`); ``run_case`` plays one seed of a
split's case. Two searches characterise a closed loop over speed, per height:

* ``closed_loop_flutter_speed``: the lowest reduced speed at which the loop no longer damps a
  small (0.02 rad) disturbance, the linear stability boundary;
* ``recovery_envelope``: the largest reduced speed up to which the loop recovers from a large
  (0.2 rad) disturbance at every speed of the 0.01 grid (no early end, settled within 10 flutter
  periods), the envelope that ranks controllers where nonlinearity and saturation matter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.controllers import Controller
from agents.scores import SUPPRESSED_PITCH, EpisodeRun
from agents.splits import Case
from flutter_env import InitialState, Plate
from flutter_env.envs.tiers import make_tier

__all__ = [
    "run_episode",
    "run_case",
    "closed_loop_flutter_speed",
    "oscillation_decays",
    "recovery_envelope",
    "recovers",
    "FlutterSearch",
    "RecoverySearch",
    "SEARCH",
    "RECOVERY",
    "FLUTTER_PERIOD",
]

# The flutter period near the ground at the design point (V = 1.95, H = 0.5): 15.5 semichords
# (155 steps at N_el = 20; the open-loop periods of the envelope's starts run from 147 to 221
# steps). Cycles of the searches are counted in it, the same at every speed.
FLUTTER_PERIOD = 15.5


@dataclass(frozen=True)
class FlutterSearch:
    """Settings of :func:`closed_loop_flutter_speed`.

    The disturbance is small enough for the motion to be nearly linear (a tenth of the
    near-ground LCO) and large against the realistic tier's 0.002 rad sensor noise; 1800 steps
    are 12 flutter periods near the ground. The oscillation over ``early`` (after one period of
    transient) is compared with that over the last ``late`` steps.
    """

    pitch: float = 0.02  # rad
    steps: int = 1800
    early: tuple[int, int] = (150, 450)
    late: int = 300
    start: float = 1.5  # below the open-loop V_c at every height of the benchmark (1.73 at H = 0.25)
    stride: float = 0.25  # of the coarse upward search
    stop: float = 4.0  # the loop counts as stable over the whole range if it still damps here
    resolution: float = 0.01


@dataclass(frozen=True)
class RecoverySearch:
    """Settings of :func:`recovery_envelope`.

    The disturbance, 0.2 rad from rest with a fresh wake, is the size of the near-ground LCO and
    of the switch-on state's pitch: the motion a controller must master when it is switched on
    late. A trial recovers if it does not end early and ``|theta|`` stays below 0.01 rad from
    ``cycles`` flutter periods on for ``hold`` more (a trial that has held that long stops there).
    """

    pitch: float = 0.2  # rad
    cycles: float = 10.0
    hold: float = 2.0
    start: float = 1.5
    stop: float = 4.0
    resolution: float = 0.01


SEARCH = FlutterSearch()
RECOVERY = RecoverySearch()


def run_episode(
    controller: Controller,
    tier: str,
    reduced_speed: float,
    height: float | None,
    seed: int,
    steps: int,
    plate: Plate | None = None,
    initial: InitialState | None = None,
    until=None,
    **overrides,
) -> EpisodeRun:
    """One episode of ``steps`` steps (fewer if it terminates) from the tier's start at this point.

    ``initial``: start from this disturbance instead; ``overrides``: env arguments beyond the
    tier's and the controller's; ``until(theta)``: stop early once it returns true (``theta``:
    the pitch history so far).
    """
    env = make_tier(tier, plate=plate, **{**controller.env_arguments, **overrides})
    options = {"reduced_speed": reduced_speed, "height": height}
    if initial is not None:
        options["initial_state"] = initial
    obs, info = env.reset(seed=seed, options=options)
    controller.reset(info)
    theta, plunge, gap = [info["theta"]], [info["h"]], [info["clearance"]]
    moment, command, limited, rewards = [], [], [], []
    termination = None
    for _ in range(steps):
        action = controller.predict(obs)
        obs, reward, terminated, _, info = env.step(action)
        moment.append(info["control_moment"])
        command.append(float(action[0]))
        limited.append(info["rate_limited"])
        rewards.append(reward)
        if terminated:
            termination = info["termination"]
            finite = np.isfinite(info["theta"]) and np.isfinite(info["h"])  # a failed step's state may be NaN
            theta.append(info["theta"] if finite else theta[-1])
            plunge.append(info["h"] if finite else plunge[-1])
            gap.append(info["clearance"] if finite else gap[-1])
            break
        theta.append(info["theta"])
        plunge.append(info["h"])
        gap.append(info["clearance"])
        if until is not None and until(theta):
            break
    env.close()
    return EpisodeRun(
        theta=np.array(theta),
        h=np.array(plunge),
        clearance=np.array(gap, dtype=float),
        moment=np.array(moment),
        command=np.array(command),
        rate_limited=np.array(limited, dtype=bool),
        rewards=np.array(rewards),
        termination=termination,
        start=info["start"],
        period=info["cycle_steps"],
        n_elements=env.n_elements,
        max_control_moment=env.max_control_moment,
    )


def run_case(controller: Controller, tier: str, case: Case, seed: int, steps: int) -> EpisodeRun:
    """One seed of a split's case: its plate, hardware and turbulence, from the tier's ``"auto"``
    start."""
    overrides = case.env_overrides(tier)
    plate = overrides.pop("plate")
    return run_episode(controller, tier, case.reduced_speed, case.height, seed, steps, plate, start="auto", **overrides)


def oscillation_decays(
    controller: Controller, tier: str, reduced_speed: float, height: float | None, plate: Plate | None = None
) -> bool:
    """Whether the closed loop damps a pitch disturbance (:class:`FlutterSearch`): no
    termination, and the oscillation about the mean over the last steps is smaller than early on."""
    run = run_episode(controller, tier, reduced_speed, height, 0, SEARCH.steps, plate,
                      InitialState(theta=SEARCH.pitch), gust=None, random_gust=False)  # fmt: skip
    if run.termination is not None:
        return False
    first, last = SEARCH.early
    return bool(np.ptp(run.theta[-SEARCH.late :]) < np.ptp(run.theta[first:last]))


def closed_loop_flutter_speed(
    controller: Controller, tier: str, height: float | None, plate: Plate | None = None
) -> float | None:
    """The lowest reduced speed at which the closed loop's oscillation no longer decays.

    Searched upward from ``SEARCH.start`` in strides of ``SEARCH.stride`` until a trial fails
    (:func:`oscillation_decays`; a ground strike or the pitch limit is a failure), then bisected
    on the grid of ``SEARCH.resolution``; the lowest failing grid speed is returned. ``None``: the
    loop still damps the disturbance at ``SEARCH.stop``. Gusts are switched off (stability is a
    property of the loop, not of the weather). A band of instability narrower than a stride
    below the first failure can be missed (:func:`recovery_envelope` scans every grid speed).
    """
    grid = SEARCH.resolution

    def decays(index: int) -> bool:
        return oscillation_decays(controller, tier, round(index * grid, 10), height, plate)

    low, stride, stop = (round(x / grid) for x in (SEARCH.start, SEARCH.stride, SEARCH.stop))
    if not decays(low):
        return low * grid
    high = low
    while True:
        high = min(high + stride, stop)
        if not decays(high):
            break
        if high >= stop:
            return None
        low = high
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (middle, high) if decays(middle) else (low, middle)
    return round(high * grid, 10)


def recovers(
    controller: Controller, tier: str, reduced_speed: float, height: float | None, plate: Plate | None = None
) -> bool:
    """Whether the closed loop recovers from the large disturbance of :class:`RecoverySearch`
    (gusts off): no early end, and ``|theta| < 0.01`` rad from ``RECOVERY.cycles`` flutter periods
    on, held for ``RECOVERY.hold`` periods."""
    env_step = 2.0 / make_tier(tier, **controller.env_arguments).n_elements
    hold = int(round(RECOVERY.hold * FLUTTER_PERIOD / env_step))
    deadline = int(round(RECOVERY.cycles * FLUTTER_PERIOD / env_step))

    def held(theta: list[float]) -> bool:  # settled and held already: the rest of the trial cannot fail it
        return len(theta) > hold and max(abs(x) for x in theta[-hold - 1 :]) < SUPPRESSED_PITCH

    run = run_episode(controller, tier, reduced_speed, height, 0, deadline + hold, plate,
                      InitialState(theta=RECOVERY.pitch), until=held, gust=None, random_gust=False)  # fmt: skip
    if run.termination is not None:
        return False
    above = np.nonzero(np.abs(run.theta) >= SUPPRESSED_PITCH)[0]
    settled = 0 if above.size == 0 else above[-1] + 1
    return bool(settled <= deadline and len(run.theta) - settled > hold)


def recovery_envelope(
    controller: Controller, tier: str, height: float | None, plate: Plate | None = None
) -> float | None:
    """The largest reduced speed ``V_r`` of the ``RECOVERY.resolution`` grid such that the loop
    recovers (:func:`recovers`) at every grid speed from ``RECOVERY.start`` up to it.

    Every grid speed is tried, upward, until the first failure: no band of failures can be
    skipped below the speed returned. ``None``: it fails at ``RECOVERY.start`` already;
    ``RECOVERY.stop``: it recovers everywhere up to there.
    """
    grid = RECOVERY.resolution
    first, last = (round(x / grid) for x in (RECOVERY.start, RECOVERY.stop))
    passed = None
    for index in range(first, last + 1):
        speed = round(index * grid, 10)
        if not recovers(controller, tier, speed, height, plate):
            return passed
        passed = speed
    return passed
