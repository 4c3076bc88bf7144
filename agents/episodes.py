"""Controlled episodes on a tier, and the closed-loop flutter speed search.

``run_episode`` plays one episode of a tier's environment at a given operating point and plate
and returns the raw histories; ``closed_loop_flutter_speed`` finds the lowest reduced speed at
which a controller's closed loop no longer damps a small disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.controllers import Controller
from flutter_env import InitialState, Plate
from flutter_env.envs.tiers import make_tier

__all__ = ["run_episode", "closed_loop_flutter_speed", "oscillation_decays", "FlutterSearch", "SEARCH"]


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


SEARCH = FlutterSearch()


def run_episode(
    controller: Controller,
    tier: str,
    reduced_speed: float,
    height: float | None,
    seed: int,
    steps: int,
    plate: Plate | None = None,
    initial: InitialState | None = None,
    **overrides,
) -> dict:
    """One episode of ``steps`` steps (fewer if it terminates) from the tier's start at this point.

    Returns the histories ``theta``, ``h`` (``steps + 1`` samples from the start), ``moment``
    (delivered), ``command`` (actions) and ``rewards`` (one per step), with ``termination``,
    ``start`` (the start the env chose), ``period`` (steps per cycle of the start state; ``None``
    after a disturbance start) and ``n_elements``. ``initial``: start from this disturbance instead.
    """
    env = make_tier(tier, plate=plate, **{**controller.env_arguments, **overrides})
    options = {"reduced_speed": reduced_speed, "height": height}
    if initial is not None:
        options["initial_state"] = initial
    obs, info = env.reset(seed=seed, options=options)
    controller.reset(info)
    theta, plunge, moment, command, rewards = [info["theta"]], [info["h"]], [], [], []
    termination = None
    for _ in range(steps):
        action = controller.predict(obs)
        obs, reward, terminated, _, info = env.step(action)
        theta.append(info["theta"])
        plunge.append(info["h"])
        moment.append(info["control_moment"])
        command.append(float(action[0]))
        rewards.append(reward)
        if terminated:
            termination = info["termination"]
            break
    return {
        "theta": np.array(theta),
        "h": np.array(plunge),
        "moment": np.array(moment),
        "command": np.array(command),
        "rewards": np.array(rewards),
        "termination": termination,
        "start": info["start"],
        "period": info["cycle_steps"],
        "n_elements": env.n_elements,
    }


def oscillation_decays(
    controller: Controller, tier: str, reduced_speed: float, height: float | None, plate: Plate | None = None
) -> bool:
    """Whether the closed loop damps a pitch disturbance (:class:`FlutterSearch`): no
    termination, and the oscillation about the mean over the last steps is smaller than early on."""
    run = run_episode(controller, tier, reduced_speed, height, 0, SEARCH.steps, plate,
                      InitialState(theta=SEARCH.pitch), gust=None, random_gust=False)  # fmt: skip
    if run["termination"] is not None:
        return False
    first, last = SEARCH.early
    return bool(np.ptp(run["theta"][-SEARCH.late :]) < np.ptp(run["theta"][first:last]))


def closed_loop_flutter_speed(
    controller: Controller, tier: str, height: float | None, plate: Plate | None = None
) -> float | None:
    """The lowest reduced speed at which the closed loop's oscillation no longer decays.

    Searched upward from ``SEARCH.start`` in strides of ``SEARCH.stride`` until a trial fails
    (:func:`oscillation_decays`; a ground strike or the pitch limit is a failure), then bisected
    on the grid of ``SEARCH.resolution``; the lowest failing grid speed is returned. ``None``: the
    loop still damps the disturbance at ``SEARCH.stop``. Gusts are switched off (stability is a
    property of the loop, not of the weather). A band of instability narrower than a stride
    below the first failure can be missed.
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
