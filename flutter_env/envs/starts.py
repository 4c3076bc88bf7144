"""Where an episode starts: the operating point drawn, the start state and the episode's gust.

:func:`draw_start` makes every draw of a reset from the env's generator, in a fixed order (the
speed, free air or not, the height, a disturbance's size, the phase within the start's cycle,
the gust's realisation), so that one seed gives one episode bit for bit. The starts:

* ``"lco"``: the developed open-loop LCO, restored and advanced by a random fraction of a cycle;
* ``"switch_on"``: the developed growing oscillation one period before it passes 0.2 rad (or
  reaches the ground), advanced likewise (:mod:`flutter_env.envs.lco_cache`);
* ``"auto"``: the LCO where one exists within ``max_pitch``, else the switch-on state, else (the
  open loop decays, or settles on no cycle it could be switched on in) a disturbance;
* ``"disturbance"``: rest but for a random pitch and plunge, with a fresh wake (the paper's).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from flutter_env.envs.config import DISTURBANCE_PITCH, DISTURBANCE_PLUNGE, STARTS, EnvConfig, check_gust
from flutter_env.envs.lco_cache import DevelopedLCO, NoLimitCycle, developed_lco, switch_on_state
from flutter_env.params import Flow, Gust, InitialState, OneMinusCosineGust, SharpEdgedGust, SinusoidalGust, Turbulence
from flutter_env.simulation import Simulation

__all__ = ["Start", "draw_start", "start_simulation", "on_grid", "OPTIONS", "RANDOM_GUST_WINDOW"]

OPTIONS = {"reduced_speed", "height", "initial_state", "start", "gust"}
# A random discrete gust (random_gust=True) arrives at a uniformly drawn reduced time within this
# many semichords of the episode start: well inside the default 2000-step (200-semichord) episode.
RANDOM_GUST_WINDOW = 100.0


@dataclass(frozen=True)
class Start:
    """An episode's start: its flow (operating point, initial state, gust), the developed state
    to restore and advance by ``phase`` steps (``None``: start from ``flow.initial``), the start
    taken and the steps per cycle of the developed state."""

    flow: Flow
    developed: DevelopedLCO | None
    phase: int
    kind: str
    cycle_steps: int | None


def start_simulation(config: EnvConfig, start: Start) -> Simulation:
    """The episode's simulation at its start: the developed state restored and advanced by its
    phase in still air (the cached motion itself, which cannot reach the ground before the
    episode starts), then flown in the episode's gust; or the initial state of a disturbance."""

    def simulation(flow: Flow) -> Simulation:
        return Simulation(config.plate, flow, wake=config.wake, solver=config.solver, record_history=False,
                          contact_clearance=config.contact_clearance)  # fmt: skip

    sim = simulation(start.flow)
    if start.developed is None:
        return sim
    still = sim if start.flow.gust is None else simulation(dataclasses.replace(start.flow, gust=None))
    still.restore(start.developed.snapshot)
    still.run(start.phase)
    if still is not sim:
        sim.restore(still.snapshot())
    return sim


def on_grid(value: float, grid: float, bounds: tuple[float, float]) -> float:
    """``value`` moved to the nearest multiple of ``grid`` within ``bounds`` (rounded to 10
    decimals, so that 0.3 is 0.3, not 0.30000000000000004: the LCO cache's keys are the values)."""
    return float(min(max(round(round(value / grid) * grid, 10), bounds[0]), bounds[1]))


def draw_start(config: EnvConfig, rng: np.random.Generator, options: Mapping[str, Any] | None) -> Start:
    """The start of an episode of ``config`` for the reset ``options``, drawn from ``rng``."""
    if options is not None and not isinstance(options, Mapping):
        raise TypeError(f"reset: options must be a dict of {sorted(OPTIONS)}, got {type(options).__name__}")
    options = dict(options or {})
    unknown = set(options) - OPTIONS
    if unknown:
        raise ValueError(f"reset: unknown option(s) {sorted(unknown)}; valid options are {sorted(OPTIONS)}")
    drawn = _draw(rng, config.speed_range, config.reduced_speed, config.draw_grid[0])  # drawn even when given
    speed = options.get("reduced_speed", drawn)
    if "height" in options:
        height = options["height"]
    elif config.free_air_probability > 0 and rng.uniform() < config.free_air_probability:
        height = None
    else:
        height = _draw(rng, config.height_range, config.height, config.draw_grid[1])
    initial = options.get("initial_state")
    if initial is not None and not isinstance(initial, InitialState):
        raise ValueError(f"reset: initial_state must be an InitialState, got {type(initial).__name__}")
    if initial is not None and options.get("start", "disturbance") != "disturbance":
        raise ValueError("reset: initial_state sets a disturbance start; it cannot be combined with start='lco'")
    kind = options.get("start", "disturbance" if initial is not None else config.start)
    if not isinstance(kind, str) or kind not in STARTS:
        raise ValueError(f"start must be one of {list(STARTS)}, got {kind!r}")
    if initial is not None and abs(initial.theta) >= config.max_pitch:
        raise ValueError(
            f"reset: initial_state.theta = {initial.theta!r} is beyond max_pitch = {config.max_pitch} rad "
            "(the episode would end at once)"
        )
    gust = check_gust(options.get("gust", config.gust))
    flow = Flow(reduced_speed=speed, height=height, n_elements=config.n_elements, initial=initial or InitialState())
    developed, phase, offset = None, 0, 0.0
    if kind != "disturbance":
        developed, kind = _developed(config, kind, flow)
    if kind == "disturbance" and initial is None:
        theta0 = rng.uniform(*DISTURBANCE_PITCH) * rng.choice([-1.0, 1.0])
        initial = InitialState(h=float(rng.uniform(-DISTURBANCE_PLUNGE, DISTURBANCE_PLUNGE)), theta=float(theta0))
        flow = dataclasses.replace(flow, initial=initial)
    if developed is not None:
        phase = int(rng.integers(0, developed.period))  # a random phase of the cycle
        offset = (int(developed.snapshot.state.integrator.step[0]) + phase) * 2.0 / config.n_elements
    flow = dataclasses.replace(flow, gust=_episode_gust(config, rng, gust, offset))
    return Start(flow, developed, phase, kind, None if developed is None else developed.period)


def _draw(rng: np.random.Generator, bounds: tuple[float, float] | None, nominal, grid: float):
    if bounds is None:
        return nominal
    return on_grid(rng.uniform(*bounds), grid, bounds)


def _developed(config: EnvConfig, kind: str, flow: Flow) -> tuple[DevelopedLCO | None, str]:
    """The cached state to start from (``None``: a disturbance start) and the start it is."""
    args = (config.plate, flow.reduced_speed, flow.height, config.n_elements, config.wake, config.solver)
    clearance = config.contact_clearance
    if kind == "lco":
        return developed_lco(*args, contact_clearance=clearance), kind
    if kind == "switch_on":
        return switch_on_state(*args, contact_clearance=clearance), kind
    try:
        lco = developed_lco(*args, contact_clearance=clearance)
        if lco.pitch_amplitude < config.max_pitch:
            return lco, "lco"
    except NoLimitCycle as missing:
        if missing.reason == "decays":
            return None, "disturbance"
    try:
        return switch_on_state(*args, contact_clearance=clearance), "switch_on"
    except NoLimitCycle:  # neither a cycle nor a growth to switch on in (a drawn plate may have none)
        return None, "disturbance"


def _episode_gust(config: EnvConfig, rng: np.random.Generator, gust: Gust | None, offset: float) -> Gust | None:
    """The episode's gust: drawn from ``rng`` with ``random_gust``, and timed from the episode
    start (``offset`` semichords into the restored state's clock)."""
    if gust is None:
        return None
    if config.random_gust:
        if isinstance(gust, Turbulence):
            gust = dataclasses.replace(gust, seed=int(rng.integers(0, 2**31 - 1)))
        elif isinstance(gust, SinusoidalGust):
            gust = dataclasses.replace(gust, phase=float(rng.uniform(0.0, 2.0 * math.pi)))
        else:
            sign = float(rng.choice([-1.0, 1.0]))
            arrival = float(rng.uniform(0.0, RANDOM_GUST_WINDOW))
            gust = dataclasses.replace(gust, angle=sign * gust.angle, start=gust.start + arrival)
    if isinstance(gust, (SharpEdgedGust, OneMinusCosineGust)):
        return dataclasses.replace(gust, start=gust.start + offset)
    if isinstance(gust, SinusoidalGust):  # the same phase at the episode start
        return dataclasses.replace(gust, phase=gust.phase - gust.reduced_frequency * offset)
    return gust
