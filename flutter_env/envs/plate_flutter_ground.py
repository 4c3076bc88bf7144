"""Gymnasium environment: suppress the flutter of a plunge-pitch plate flying near the ground."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from flutter_env.envs.actuation import ActuatorState, Hardware, action_value
from flutter_env.envs.config import EnvConfig
from flutter_env.envs.observer import ALTIMETER_RANGE, OBSERVATION_BOUND, OBSERVATION_SCALES, OPERATING_POINT, Observer
from flutter_env.envs.reward import LOG_CEILING, LOG_FLOOR, RewardWeights
from flutter_env.envs.starts import Start, draw_start, on_grid, start_simulation
from flutter_env.registration import MAX_EPISODE_STEPS
from flutter_env.simulation import Simulation, SimulationError

if TYPE_CHECKING:  # rendering needs matplotlib, imported on the first render
    from flutter_env.envs.rendering import PlateRenderer

__all__ = ["PlateFlutterGroundEnv", "RewardWeights", "OBSERVATION_SCALES", "OPERATING_POINT", "ALTIMETER_RANGE",
           "LOG_FLOOR", "LOG_CEILING", "MAX_EPISODE_STEPS", "on_grid"]  # fmt: skip


# Arguments for which None means the default model (elsewhere None has a meaning: no ground, say).
NONE_IS_DEFAULT = ("plate", "wake", "solver", "reward_weights", "actuator", "sensors", "speed_range", "height_range")


class PlateFlutterGroundEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    A rigid flat plate on plunge and pitch springs flies at reduced speed ``V`` with its elastic axis
    ``H`` chords above the ground. Above the flutter speed (about 1.90 at H = 0.5 and 2.10 far from
    the ground for the default plate) it grows into a limit-cycle oscillation (LCO) that brings it
    close to the ground; the agent applies a moment about the elastic axis to suppress it. The
    physics is the 2-D unsteady vortex-lattice model of Nuhait & Mook (J. Aircraft 47(2), 2010);
    one ``step`` is one time step of it (the air travels one of ``N_el`` elements, ``2/N_el``
    semichords), the action held over it. The task tiers (realistic, disturbed, hard) and their
    settings are in :mod:`flutter_env.envs.tiers`.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the moment about the elastic axis (nose up) as a fraction of
    ``max_control_moment`` (a moment coefficient on ``rho U^2 c^2 / 2``; 0.1 holds the plate 0.048 rad
    nose up at V = 1.95). Out-of-range actions are clipped; a non-finite one raises ``ValueError``.
    ``actuator`` (:class:`~flutter_env.envs.actuation.Actuator`: delay, lag, rate limit) turns the
    command into the delivered moment (``info["commanded_moment"]``, ``info["control_moment"]``,
    ``info["rate_limited"]``). ``control=False``: open loop.

    ## Observation Space

    ``Box(-10, 10, (k * d,), float32)``: the ``d`` quantities named in ``observations``, each divided by
    its scale and clipped, for the last ``k = history_length`` steps (newest last; zeros before the
    start), through ``sensors`` (:class:`~flutter_env.envs.actuation.Sensors`: noise, delay).

    | Name            | Quantity                                    | Unit                 | Scale |
    |-----------------|---------------------------------------------|----------------------|-------|
    | `h`             | plunge of the elastic axis (down positive)  | chords               | 0.1   |
    | `h_rate`        | plunge rate                                 | chords per semichord | 0.05  |
    | `theta`         | pitch (nose up)                             | rad                  | 0.25  |
    | `theta_rate`    | pitch rate                                  | rad per semichord    | 0.1   |
    | `cn`, `cm`      | normal force and moment coefficients        | -                    | 1, 0.2|
    | `clearance`     | lowest plate point above the ground         | chords               | 1.0   |
    | `reduced_speed` | measured airspeed, as V                     | -                    | 1.0   |
    | `height`        | altimeter on the support: H, 4 out of range | chords               | 1.0   |

    The default is the four states. The wake is hidden: loads, frames and the measured operating
    point (:data:`OPERATING_POINT`) are what a controller has against that.

    ## Rewards

    From the cost ``c = (theta/0.1)^2 + 0.5 (h/0.05)^2 + 0.1 a^2`` of the true state:
    ``exp(-c)`` (1 at rest, about 0.05 in the near-ground LCO), or with
    ``reward_weights=RewardWeights(form="log")`` the benchmark's log scale of it. Rewards are
    positive, so ending early only loses reward. The spec's ``reward_threshold`` (1800) is the
    return that counts as solved from the default start.

    ## Starting State

    ``start``: ``"lco"`` (the developed open-loop LCO, cached on disk, advanced by a random
    fraction of a cycle; :class:`~flutter_env.envs.lco_cache.NoLimitCycle` where there is none),
    ``"switch_on"`` (the growing oscillation one period before it passes 0.2 rad or reaches the
    ground), ``"auto"`` (the LCO where one exists within ``max_pitch``, else the switch-on state,
    else a disturbance) or ``"disturbance"`` (``|theta_0|`` in [0.01, 0.05] rad, ``|h_0| <= 0.01``
    c, a fresh wake; :mod:`flutter_env.envs.starts`). ``speed_range``, ``height_range`` (on the
    ``draw_grid``) and ``free_air_probability`` draw the operating point at each reset; ``gust``
    adds a frozen vertical gust or turbulence (:mod:`flutter_env.aero.gusts`; near the ground the
    field respects it), drawn anew per reset with ``random_gust``. ``info`` names the ``start``,
    its ``cycle_steps``, the ``reduced_speed`` and ``height``. ``hardware_range``
    (:class:`~flutter_env.envs.actuation.HardwareRange`) draws the actuator and sensors at each
    reset, as factors on ``actuator`` and ``sensors`` (:attr:`hardware`; the reset's ``info``
    holds it as ``"hardware"``). ``plate_range`` (:class:`~flutter_env.envs.plate_range.PlateRange`)
    draws the plate's structural data at each reset (:attr:`plate`, the reset's ``info["plate"]``);
    the episode starts from that plate's own developed motion. Reset options: ``reduced_speed``, ``height``, ``gust``,
    ``initial_state`` (a disturbance start) and ``start``.

    ## Episode End

    Terminated (``info["termination"]``) when the plate comes within ``contact_clearance`` of the
    ground (``"ground"``; default half an element, what the lattice resolves), when
    ``|theta| > max_pitch`` (``"pitch_limit"``, 0.5 rad: beyond it attached flow is not credible),
    when the model fails (``"non_finite"``, ``"corrector"``, ``"wake_ground"``) or, in a vector
    env, when an exception interrupted the batched step (``"interrupted"``). Truncated by the time
    limit only (2000 steps with ``gymnasium.make``; construct the class itself, or pass
    ``max_episode_steps=None`` to the vector env, for none). A ``step`` after termination warns
    and returns reward 0; call ``reset``.

    ## Arguments

    | Argument               | Default              | Meaning                                      |
    |------------------------|----------------------|----------------------------------------------|
    | `render_mode`          | `None`               | `"rgb_array"` or `"human"`                   |
    | `plate`                | `Plate()` (Table 1)  | structural data                              |
    | `reduced_speed`, `height` | `1.95`, `0.5`     | V and H (`None`: no ground) when not drawn |
    | `n_elements`           | `20`                 | bound elements, 2 to 500                     |
    | `wake`, `solver`       | defaults             | free-wake length, far wake; corrector        |
    | `max_control_moment`   | `0.1`                | moment coefficient of action 1               |
    | `control`              | `True`               | `False`: open loop                           |
    | `observations`         | the four states      | names from the table above                   |
    | `history_length`       | `1`                  | stacked observation frames (at most 10,000)  |
    | `reward_weights`       | `RewardWeights()`    | cost weights and the reward's form           |
    | `max_pitch`            | `0.5`                | pitch limit (rad)                            |
    | `contact_clearance`    | `0.5 / n_elements`   | gap (chords) that counts as the ground       |
    | `speed_range`, `height_range` | `None`        | `(low, high)` drawn at each reset            |
    | `free_air_probability` | `0.0`                | chance that a reset draws free air           |
    | `draw_grid`            | `(0.01, 0.05)`       | grid steps of the drawn V and H              |
    | `start`                | `"lco"`              | see Starting State                           |
    | `gust`, `random_gust`  | `None`, `False`      | a gust or turbulence; drawn per reset        |
    | `actuator`, `sensors`  | ideal                | actuator and sensor models                   |
    | `hardware_range`       | `None`               | hardware drawn at each reset                 |
    | `plate_range`          | `None`               | plate drawn at each reset                    |

    Every argument is checked at construction (:class:`~flutter_env.envs.config.EnvConfig`): a
    wrong one raises ``TypeError`` or ``ValueError`` naming it; ``env.config`` holds them.

    ## Version History

    * v0: later releases added checks, gusts, actuator and sensor models, starts, the operating
      point's channels, the log reward, hardware and plate ranges, ``PHYSICS_VERSION`` 2 and 3;
      benchmark v2 draws every channel's noise at every step (new noise per seed in the noisy
      tiers). See ``CHANGELOG.md``.

    ## Example

    >>> import gymnasium as gym
    >>> import flutter_env  # noqa: F401  (registers the environment)
    >>> obs, info = gym.make("PlateFlutterGround-v0", start="disturbance").reset(seed=0)
    >>> obs.shape
    (4,)
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, **arguments: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        unknown = sorted(set(arguments) - {f.name for f in dataclasses.fields(EnvConfig)})
        if unknown:
            raise TypeError(f"PlateFlutterGroundEnv got unknown arguments {unknown}; see its docstring's Arguments")
        given = {k: v for k, v in arguments.items() if not (v is None and k in NONE_IS_DEFAULT)}
        self.config = config = EnvConfig(**given)
        self.render_mode = render_mode
        for f in dataclasses.fields(config):  # the validated arguments, as attributes
            setattr(self, f.name, getattr(config, f.name))
        self._use_hardware(Hardware())
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        bound = np.full(self._observer.size, OBSERVATION_BOUND, dtype=np.float32)
        self.observation_space = spaces.Box(-bound, bound, dtype=np.float32)
        self.sim: Simulation | None = None
        self._renderer: PlateRenderer | None = None
        self._termination: str | None = None
        self._start: Start | None = None  # the start the last reset chose
        self._applied = self._commanded = 0.0

    def _use_hardware(self, hardware: Hardware) -> None:
        """Build the actuator and sensors of ``hardware`` (factors on the configured ones)."""
        config = self.config
        actuator, sensors = hardware.apply(config.actuator, config.sensors)
        self.hardware = hardware  # the hardware of the present episode (as built unless hardware_range)
        self._actuator_state = ActuatorState(actuator, config.step)
        self._observer = Observer(config.observations, config.history_length, sensors)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        config = self.config
        if config.hardware_range is not None:  # drawn first: the plate's and the start's draws follow it
            self._use_hardware(config.hardware_range.draw(self.np_random))
        if config.plate_range is not None:
            self.plate = config.plate_range.draw(self.np_random, config.plate)
            config = dataclasses.replace(config, plate=self.plate)  # the episode's: its starts are that plate's
        self._start = start = draw_start(config, self.np_random, options)
        self.sim = start_simulation(config, start)
        self._termination = None
        self._applied = self._commanded = 0.0
        self._actuator_state.reset()
        self._observer.read(self.sim)
        self._observer.push(self.np_random, reset=True)
        if self.render_mode == "human":
            self.render()
        info = self._info(None)
        if self.config.hardware_range is not None:
            info["hardware"] = self.hardware
        if self.config.plate_range is not None:
            info["plate"] = self.plate
        return self._observer.observation(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        value = self.begin_step(action_value(action))
        if value is None:
            return self.step_after_termination()
        error = None
        assert self.sim is not None  # begin_step refuses a step before reset
        try:
            self.sim.step(self._applied)
        except SimulationError as err:
            error = err.with_traceback(None)  # its frames (this one among them) are not kept
        return self.finish_step(value, error)

    # -- the step protocol: step() is begin_step, the simulation's step, finish_step; the batched
    # vector env calls the same three around its batched physics (docs/design.md) ---------------
    def begin_step(self, value: float) -> float | None:
        """Set the moment to apply (:attr:`applied_moment`) for a checked action value; ``None``
        after termination (then :meth:`step_after_termination` is the step's reply)."""
        if self.sim is None:
            raise RuntimeError("PlateFlutterGroundEnv: call reset() before step()")
        if self._termination is not None:
            return None
        value = min(1.0, max(-1.0, value)) if self.config.control else 0.0
        self._commanded = value * self.config.max_control_moment
        self._applied = self._actuator_state.apply(self._commanded)  # the commanded moment when ideal
        return value

    @property
    def applied_moment(self) -> float:
        """The moment the actuator delivers over the step begun (what the physics receives)."""
        return self._applied

    @property
    def termination(self) -> str | None:
        """Why the episode ended (``None``: it goes on)."""
        return self._termination

    def interrupt(self) -> None:
        """End the episode because an exception interrupted a batched step before its result."""
        self._termination = "interrupted"

    def step_after_termination(self) -> tuple[np.ndarray, float, bool, bool, dict]:
        """The reply to a step after the episode ended: a warning, the last observation, reward 0."""
        ended = ("the episode ended when an exception interrupted the batched step before it"
                 if self._termination == "interrupted"
                 else f"this environment has already returned terminated = True ({self._termination})")  # fmt: skip
        gym.logger.warn(
            f"You are calling 'step()' even though {ended}. Call 'reset()' first; the plate stays where it "
            "ended and the reward is 0."
        )
        return self._observer.observation(), 0.0, True, False, self._info(self._termination)

    def finish_step(self, value: float, error: SimulationError | None) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Observation, reward, termination and info after the physics advanced (or failed)."""
        cause = None if error is None else error.cause
        assert self.sim is not None, "finish_step before reset"
        self._observer.read(self.sim)
        h, theta = self._observer.values[0], self._observer.values[2]
        if cause is None and abs(theta) > self.config.max_pitch:
            cause = "pitch_limit"
        self._termination = cause
        self._observer.push(self.np_random)
        weights = self.config.reward_weights
        reward = weights.reward(weights.cost(theta, h, value))
        if self.render_mode == "human":
            self.render()
        return self._observer.observation(), reward, cause is not None, False, self._info(cause)

    def _info(self, cause: str | None) -> dict[str, Any]:
        h, _, theta, _, cn, cm, gap, _, _ = self._observer.values
        assert self.sim is not None and self._start is not None, "info before reset"
        return {
            "termination": cause,
            "start": self._start.kind,
            "cycle_steps": self._start.cycle_steps,
            "cn": cn,
            "cm": cm,
            "clearance": gap,
            "control_moment": self._applied,
            "commanded_moment": self._commanded,
            "rate_limited": self._actuator_state.rate_limited,
            "wake_size": self.sim.wake_size,
            "corrector_iterations": self.sim.last_iterations,
            "reduced_speed": self.sim.flow.reduced_speed,
            "height": self.sim.flow.height,
            "theta": theta,
            "h": h,
            "gust_u": self._observer.gust[0],
            "gust_w": self._observer.gust[1],
        }

    # -- rendering ----------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self.sim is None:
            raise RuntimeError("PlateFlutterGroundEnv: call reset() before render()")
        if self._renderer is not None and self._renderer.flow != self.sim.flow:
            self.close()  # a reset to another speed, height or gust: a new view
        if self._renderer is None:
            from flutter_env.envs.rendering import PlateRenderer

            self._renderer = PlateRenderer(self.sim, interactive=self.render_mode == "human")
        image = self._renderer.draw(self.sim)
        return image if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_renderer": None}  # figures do not travel to subprocesses
