"""Gymnasium environment: suppress the flutter of a plunge-pitch plate flying near the ground."""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from flutter_env.envs.actuation import Actuator, ActuatorState, Sensors, SensorState
from flutter_env.envs.lco_cache import START_PITCH, NoLimitCycle, developed_lco, switch_on_state
from flutter_env.params import (
    GUST_TYPES,
    Flow,
    Gust,
    InitialState,
    OneMinusCosineGust,
    Plate,
    SharpEdgedGust,
    SinusoidalGust,
    SolverSettings,
    Turbulence,
    WakeSettings,
    clearance,
)
from flutter_env.registration import MAX_EPISODE_STEPS
from flutter_env.simulation import Simulation, SimulationError, resolve_contact_clearance

__all__ = [
    "PlateFlutterGroundEnv",
    "RewardWeights",
    "OBSERVATION_SCALES",
    "OPERATING_POINT",
    "ALTIMETER_RANGE",
    "MAX_EPISODE_STEPS",
]

# One step costs about 0.13 ms at 20 elements, 0.7 ms at 100, 4 ms at 200 and 3.4 s at 1000 (the
# dense solve grows as N^3): above SLOW_ELEMENTS training becomes impractical (a warning),
# above MAX_ELEMENTS even an evaluation episode takes hours (an error).
SLOW_ELEMENTS = 100
MAX_ELEMENTS = 500

# observation name -> scale (the observation is value / scale)
OBSERVATION_SCALES = {
    "h": 0.1,  # chords
    "h_rate": 0.05,  # chords per semichord of travel
    "theta": 0.25,  # rad
    "theta_rate": 0.1,  # rad per semichord of travel
    "cn": 1.0,
    "cm": 0.2,
    "clearance": 1.0,  # chords
    # the operating point, as an aircraft measures it: airspeed (a pitot-static probe, read as the
    # reduced speed V) and height (a radar altimeter on the support, ALTIMETER_RANGE out of range)
    "reduced_speed": 1.0,
    "height": 1.0,  # chords
}
# The operating-point channels: constant over an episode, so the plate at rest observes them as
# they are (a policy's "rest" zeroes only the other channels).
OPERATING_POINT = ("reduced_speed", "height")
# The altimeter's range in chords: it reads this in free air and above it. The ground's image
# 8 chords away changes the flutter speed by well under 1 %, so beyond it the plate is in free air
# for any controller.
ALTIMETER_RANGE = 4.0
OBSERVATION_BOUND = 10.0  # every scaled observation is clipped to [-10, 10]
# The longest observation history (frames): five default episodes.
MAX_HISTORY_LENGTH = 10_000
# A disturbance start (the paper's): |h_0| up to this many chords, |theta_0| in this range (rad).
DISTURBANCE_PLUNGE = 0.01
DISTURBANCE_PITCH = (0.01, 0.05)
_OPTIONS = {"reduced_speed", "height", "initial_state", "start", "gust"}
STARTS = ("lco", "switch_on", "auto", "disturbance")
# A random discrete gust (random_gust=True) arrives at a uniformly drawn reduced time within this
# many semichords of the episode start: well inside the default 2000-step (200-semichord) episode.
RANDOM_GUST_WINDOW = 100.0
_VALUE_INDEX = {name: i for i, name in enumerate(OBSERVATION_SCALES)}  # order of PlateFlutterGroundEnv._values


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
            if not _is_real(value):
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


class PlateFlutterGroundEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    A rigid flat plate on plunge and pitch springs flies at reduced speed ``V`` with its elastic axis
    ``H`` chords above the ground. Above the flutter speed (about 1.90 at H = 0.5 and 2.10 far from
    the ground for the default plate) it grows into a limit-cycle oscillation (LCO) that brings it
    close to the ground. The agent applies a moment about the elastic axis to suppress it.

    The physics is the 2-D unsteady vortex-lattice aeroelastic model of Nuhait & Mook (J. Aircraft
    47(2), 2010): the plate and its free wake as discrete vortices, the ground by images, plate and
    air integrated together by an iterated Hamming predictor-corrector. One ``step`` is exactly one
    time step of that model (``Delta t = 1``: the air travels one of the ``N_el`` elements, i.e.
    ``2/N_el`` semichords), with the action held over it. The wake is hidden state: see
    Observation Space.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the control moment about the elastic axis (nose up) as a fraction
    of ``max_control_moment``. Out-of-range actions are clipped; a non-finite action raises
    ``ValueError``. With ``control=False`` the action is ignored (open loop).

    The default ``max_control_moment = 0.1`` is a moment coefficient on ``rho U^2 c^2 / 2``. In terms
    of the pitch spring it equals ``K_theta * theta_ref`` with ``theta_ref = 2 V^2 C / (pi mu r^2)``,
    i.e. the full action holds the plate statically 0.048 rad nose up at ``V = 1.95`` (Table 1
    plate): about a fifth of the LCO amplitude.

    ## Observation Space

    ``Box(-10, 10, (k * d,), float32)``: the ``d`` selected quantities, each divided by its scale and
    clipped to [-10, 10], for the last ``k = history_length`` steps (newest last; zeros before the
    episode start). The LCO stays inside |obs| < 3.

    | Name         | Quantity                                   | Unit                  | Scale |
    |--------------|--------------------------------------------|-----------------------|-------|
    | `h`          | plunge of the elastic axis (down positive) | chords                | 0.1   |
    | `h_rate`     | plunge rate                                | chords per semichord  | 0.05  |
    | `theta`      | pitch (nose up)                            | rad                   | 0.25  |
    | `theta_rate` | pitch rate                                 | rad per semichord     | 0.1   |
    | `cn`         | normal-force coefficient (optional)        | -                     | 1.0   |
    | `cm`         | moment coefficient about the axis (opt.)   | -                     | 0.2   |
    | `clearance`  | lowest plate point above ground (optional) | chords                | 1.0   |
    | `reduced_speed` | measured airspeed as V (optional)       | -                     | 1.0   |
    | `height`     | altimeter: H, or 4 out of range (optional) | chords                | 1.0   |

    The default set is ``("h", "h_rate", "theta", "theta_rate")``. The aerodynamic state lives in
    the wake, which the agent does not see: the loads ``cn``, ``cm`` and a history of observations
    (``history_length > 1``) are what an expert would use against that partial observability.
    ``reduced_speed`` and ``height`` (:data:`OPERATING_POINT`) are the operating point as an
    aircraft measures it, with the sensors' noise: a gain-scheduled controller schedules on them.
    The altimeter sits on the support (it reads the flight height ``H``, not the plunging plate)
    and reads ``ALTIMETER_RANGE`` = 4 chords in free air and above.

    ## Rewards

    ``exp(-c)`` with ``c = (theta/0.1)^2 + 0.5 (h/0.05)^2 + 0.1 a^2`` (``a`` the clipped action);
    1 for a plate at rest, about 0.05 in the uncontrolled near-ground LCO. Rewards are positive, so
    ending the episode early (by striking the ground) only loses reward. Weights: ``reward_weights``.
    The registered spec's ``reward_threshold`` (1800 over the default 2000-step episode) is the
    return that counts as solved: every suppressing controller of the evaluation earns more, the
    open loop about 280, a saturated bang-bang or a constant full moment less (a slow test).

    ## Actuator and sensors

    ``actuator=Actuator(time_constant, rate_limit, delay)`` (:mod:`flutter_env.envs.actuation`):
    the command ``action * max_control_moment`` (the actuator's authority) is delayed by ``delay``
    steps and followed by a first-order lag of ``time_constant`` semichords with its rate limited to
    ``rate_limit`` per semichord; the plate receives the exact mean moment of each step, reported
    as ``info["control_moment"]`` beside ``info["commanded_moment"]``. ``sensors=Sensors(noise,
    delay)``: Gaussian noise of the given standard deviation (in each quantity's units) on the named
    observed quantities, drawn from the env's seeded generator, and a measurement delay in steps.
    The reward and the termination always use the true state. Defaults: ideal, as before.

    ## Rendering

    ``render_mode="rgb_array"``: ``render()`` returns a 640 x 240 RGB frame of the plate, its wake
    (coloured by the sign of the circulation, sized by its strength), the ground and any gust, with
    a legend; the background is drawn once and each frame redraws only what moves (about 7 ms a
    frame, ``benchmarks/bench_env.py``). Videos: ``gymnasium.wrappers.RecordVideo`` needs moviepy
    (``pip install -e ".[video]"``). ``render_mode="human"`` draws the same frame in a Matplotlib
    window at every step: it needs an interactive backend (TkAgg with the system's Tk, or
    ``pip install pyqt6``) and a display (``xvfb-run`` on a headless machine).

    ## Starting State

    ``start="lco"`` (default): a fully developed open-loop LCO of the drawn parameters (the whole
    aeroelastic state, wake included), computed once per parameter set, cached on disk (see
    :mod:`flutter_env.envs.lco_cache`), restored and advanced open loop by a random fraction of a
    cycle. Where the open loop has no cycle (it decays, or reaches within ``contact_clearance`` of
    the ground before it settles) ``reset`` raises :class:`~flutter_env.envs.lco_cache.NoLimitCycle`,
    whose ``reason`` says which. ``start="switch_on"``: the developed *growing* oscillation, one
    flutter period before its pitch first passes 0.2 rad (or before it reaches the ground), advanced
    by a random fraction of that period: the controller is switched on in a large oscillation
    where no cycle forms. ``start="auto"``: the LCO where one exists within ``max_pitch``, else the
    switch-on state, else (the open loop decays) a disturbance. ``start="disturbance"``: the
    plate at rest but for a random pitch ``|theta_0|`` in [0.01, 0.05] rad and plunge
    ``|h_0| <= 0.01`` chords (the paper's start), with a fresh wake. ``info["start"]`` names the
    start taken and ``info["cycle_steps"]`` the period of its cycle in steps (``None`` after a
    disturbance). ``V`` and ``H`` are drawn uniformly from ``speed_range`` / ``height_range`` when
    given, on a grid of ``draw_grid`` (default 0.01 in V, 0.05 in H; starts share cached cycles); with
    ``free_air_probability`` a draw is free air (no ground) instead.

    ## Task tiers

    | Id                               | Actuator, sensors                | Envelope, air                  |
    |----------------------------------|----------------------------------|--------------------------------|
    | `PlateFlutterGround-v0`          | ideal; the four states, exact    | V = 1.95, H = 0.5; still       |
    | `PlateFlutterGroundRealistic-v0` | lagging; h, theta, theta', noisy | V 1.9-2.4, H 0.25-1 or free   |
    | `PlateFlutterGroundDisturbed-v0` | as realistic                     | as realistic; turbulence       |

    :mod:`flutter_env.envs.tiers` gives the values and why each is physically reasonable; any
    argument given to ``gymnasium.make`` overrides the tier's.

    ## Disturbances

    ``gust`` adds a vertical gust convected with the stream (frozen; see
    :mod:`flutter_env.aero.gusts`): ``SharpEdgedGust``, ``OneMinusCosineGust``, ``SinusoidalGust``
    or ``Turbulence`` (Dryden or von Karman) from :mod:`flutter_env.params`, angles ``w_g/U`` in
    rad, lengths in chords. Near the ground it is the field that respects the ground (long
    vertical gusts are blocked and turn horizontal). Its timing counts from the episode start
    (after the LCO phase advance), so ``start=5`` reaches the leading edge 5 semichords into the
    episode. With ``random_gust=True`` each reset draws from the env's RNG (same seed, same gust):
    a new turbulence seed, a sinusoid's phase, or a discrete gust's sign and arrival within the
    first 100 semichords. The ``gust`` reset option replaces the gust for one episode.
    ``info["gust_u"]``, ``info["gust_w"]`` give the gust velocity (per U) at the elastic axis.

    ## Episode End

    Terminated (``info["termination"]`` names the cause) when
    1. `"ground"`: the plate reaches the ground: its lowest point comes within ``contact_clearance``
       of Z = 0 (default half an element, ``c / (2 N_el)``: the vortex lattice cannot resolve a
       smaller gap, and its solution stops converging soon after);
    2. `"pitch_limit"`: ``|theta| > max_pitch`` (default 0.5 rad), past which the attached-flow model
       is no longer credible;
    3. `"non_finite"`, `"corrector"`, `"wake_ground"`: the model failed (a non-finite state, the
       corrector did not converge, a wake vortex was pushed through the ground);
    4. `"interrupted"` (in a vector env only): an exception (a ``KeyboardInterrupt``, say) escaped a
       batched step before this plate's result was made; the plate's next ``step`` reports the end.
    Truncated only by the time limit (``max_episode_steps=2000`` when made with ``gymnasium.make``).
    A ``step`` after termination warns, leaves the plate where it ended and returns reward 0 with
    ``terminated=True``; call ``reset``.

    ## Arguments

    | Argument              | Default                  | Meaning                                              |
    |-----------------------|--------------------------|------------------------------------------------------|
    | `render_mode`         | `None`                   | `"rgb_array"` or `"human"`                           |
    | `plate`               | `Plate()` (Table 1)      | structural data                                      |
    | `reduced_speed`       | `1.95`                   | V when no `speed_range` is given                     |
    | `height`              | `0.5`                    | H in chords (`None`: no ground)                      |
    | `n_elements`          | `20`                     | bound elements N_el, 2 to 500 (a warning above 100)  |
    | `wake`                | `WakeSettings()`         | free-wake length and far-wake treatment              |
    | `solver`              | `SolverSettings()`       | corrector tolerance and iteration cap                |
    | `max_control_moment`  | `0.1`                    | moment coefficient of action 1                       |
    | `control`             | `True`                   | `False`: open loop, the action is ignored            |
    | `observations`        | the four states          | names from the table above                           |
    | `history_length`      | `1`                      | number of stacked observations                       |
    | `reward_weights`      | `RewardWeights()`        | cost weights                                         |
    | `max_pitch`           | `0.5`                    | pitch limit in rad                                   |
    | `contact_clearance`   | `0.5 / n_elements`       | gap in chords that counts as touching the ground     |
    | `speed_range`         | `None`                   | `(V_min, V_max)` drawn at each reset                 |
    | `height_range`        | `None`                   | `(H_min, H_max)` drawn at each reset                 |
    | `free_air_probability`| `0.0`                    | chance that a reset draws free air instead of H      |
    | `draw_grid`           | `(0.01, 0.05)`           | grid steps of the drawn V and H                      |
    | `start`               | `"lco"`                  | `"lco"`, `"switch_on"`, `"auto"` or `"disturbance"`  |
    | `gust`                | `None`                   | a gust or turbulence (see Disturbances)              |
    | `random_gust`         | `False`                  | draw the gust's seed, phase or timing at each reset  |
    | `actuator`            | `Actuator()` (ideal)     | lag, rate limit and delay of the moment (see below)  |
    | `sensors`             | `Sensors()` (exact)      | noise per observed quantity and measurement delay    |

    ``reset(seed=..., options=...)`` options: ``reduced_speed``, ``height``, ``gust``, ``initial_state``
    (an :class:`InitialState` with ``|theta| < max_pitch``; it implies, and cannot be combined
    with anything but, ``start="disturbance"``) and ``start``; any other key raises.

    Every argument is checked at construction, and the action at each ``step`` (shape ``(1,)`` or a
    scalar, real, finite): a wrong one raises ``TypeError`` or ``ValueError`` naming it.

    ## Version History

    * v0: initial version. Unchanged dynamics since; later releases of v0 added argument checks,
      typed ``NoLimitCycle`` errors, the contact clearance in the LCO start, the warning on a
      step after termination, and the optional ``gust`` (off by default: still air as before);
      the spec's ``reward_threshold`` (1800), a faster renderer with a legend (same frames' content),
      and the optional ``actuator`` and ``sensors`` models (ideal by default: the same trajectories);
      the ``"switch_on"`` and ``"auto"`` starts, ``free_air_probability``, ``draw_grid``, and ``info["start"]`` /
      ``info["cycle_steps"]`` (defaults unchanged); drawn V and H are rounded to their grid exactly
      (0.3, not 0.30000000000000004). The corrector finds its fixed point by a quasi-Newton
      iteration (``flutter_env.state.PHYSICS_VERSION`` 2, about half the iterates under an exploring
      policy): trajectories agree with the plain iteration's to its tolerance, 1e-9, not bit for
      bit, so cached LCO starts of version 1 are recomputed. ``PHYSICS_VERSION`` 3: in free air
      (the ``free_air_probability`` episodes) the wake behind the free part keeps rolling up out to
      32 chords (``WakeSettings.moving_length``); near the ground trajectories agree with version 2
      to about 1e-15, and cached LCO starts are recomputed.
    * ``PlateFlutterGroundRealistic-v0``, ``PlateFlutterGroundDisturbed-v0``: the first release of
      the realistic and disturbed tiers.

    ## Example

    >>> import gymnasium as gym
    >>> import flutter_env  # noqa: F401  (registers the environment)
    >>> env = gym.make("PlateFlutterGround-v0", start="disturbance")
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> obs.shape
    (4,)
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        plate: Plate | None = None,
        reduced_speed: float = 1.95,
        height: float | None = 0.5,
        n_elements: int = 20,
        wake: WakeSettings | None = None,
        solver: SolverSettings | None = None,
        max_control_moment: float = 0.1,
        control: bool = True,
        observations: tuple[str, ...] = ("h", "h_rate", "theta", "theta_rate"),
        history_length: int = 1,
        reward_weights: RewardWeights | None = None,
        max_pitch: float = 0.5,
        contact_clearance: float | None = None,
        speed_range: tuple[float, float] | None = None,
        height_range: tuple[float, float] | None = None,
        free_air_probability: float = 0.0,
        draw_grid: tuple[float, float] = (0.01, 0.05),
        start: str = "lco",
        gust: Gust | None = None,
        random_gust: bool = False,
        actuator: Actuator | None = None,
        sensors: Sensors | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.n_elements = _check_n_elements(n_elements)
        self.plate = _check_type("plate", Plate() if plate is None else plate, Plate)
        self.wake = _check_type("wake", WakeSettings() if wake is None else wake, WakeSettings)
        self.solver = _check_type("solver", SolverSettings() if solver is None else solver, SolverSettings)
        self.reward_weights = _check_type(
            "reward_weights", RewardWeights() if reward_weights is None else reward_weights, RewardWeights
        )
        if not (_is_real(max_control_moment) and math.isfinite(max_control_moment) and max_control_moment > 0):
            raise ValueError(f"max_control_moment must be positive and finite, got {max_control_moment!r}")
        if not (_is_real(max_pitch) and 0 < max_pitch < math.pi / 2):
            raise ValueError(f"max_pitch must lie in (0, pi/2) rad, got {max_pitch!r}")
        if not isinstance(control, (bool, np.bool_)):
            raise TypeError(f"control must be a bool (False: open loop), got {control!r}")
        if isinstance(observations, str) or not isinstance(observations, (tuple, list)):
            raise TypeError(
                f"observations must be a tuple of names such as ('theta', 'theta_rate'), got {observations!r}"
            )
        if not observations:
            raise ValueError(f"observations must name at least one quantity of {list(OBSERVATION_SCALES)}")
        if not all(isinstance(name, str) for name in observations):
            raise TypeError(f"observations must be names (str) such as ('theta', 'theta_rate'), got {observations!r}")
        unknown = [name for name in observations if name not in OBSERVATION_SCALES]
        if unknown:
            raise ValueError(f"observations: unknown names {unknown}; choose from {list(OBSERVATION_SCALES)}")
        if len(set(observations)) != len(observations):
            raise ValueError(f"observations: each name at most once, got {observations!r}")
        if isinstance(history_length, bool) or not isinstance(history_length, (int, np.integer)) or history_length < 1:
            raise ValueError(f"history_length must be a positive integer, got {history_length!r}")
        if history_length > MAX_HISTORY_LENGTH:
            raise ValueError(
                f"history_length = {history_length}: at most {MAX_HISTORY_LENGTH} frames (five default episodes; a "
                "longer memory holds nothing an episode can use, and every frame is copied at every step)"
            )
        self.max_control_moment = float(max_control_moment)
        self.control = bool(control)
        self.observations = tuple(observations)
        self.history_length = int(history_length)
        self.max_pitch = float(max_pitch)
        self.contact_clearance = resolve_contact_clearance(contact_clearance, self.n_elements)
        self.speed_range = self._check_range("speed_range", speed_range, 0.0)
        self.height_range = self._check_range("height_range", height_range, 0.0)
        if not (_is_real(free_air_probability) and 0.0 <= free_air_probability <= 1.0):
            raise ValueError(f"free_air_probability must lie in [0, 1], got {free_air_probability!r}")
        self.free_air_probability = float(free_air_probability)
        self.draw_grid = self._check_steps("draw_grid", draw_grid)
        self.start = self._check_start(start)
        self.gust = self._check_gust(gust)
        if not isinstance(random_gust, (bool, np.bool_)):
            raise TypeError(f"random_gust must be a bool, got {random_gust!r}")
        if random_gust and gust is None:
            raise ValueError("random_gust=True needs a gust to draw from (e.g. gust=Turbulence(0.02))")
        self.random_gust = bool(random_gust)
        # validate the nominal operating point now, not at the first reset
        for name, value in (("reduced_speed", reduced_speed), ("height", height)):
            if value is not None and not _is_real(value):
                raise TypeError(f"{name} must be a number, got {value!r}")
        self.reduced_speed = Flow(reduced_speed=reduced_speed, n_elements=self.n_elements).reduced_speed
        self.height = Flow(height=height).height
        self._check_lowest_height()

        self.actuator = _check_type("actuator", Actuator() if actuator is None else actuator, Actuator)
        self.sensors = _check_type("sensors", Sensors() if sensors is None else sensors, Sensors)
        self._actuator_state = ActuatorState(self.actuator, 2.0 / self.n_elements)
        self._sensor_state = SensorState(self.sensors, self.observations, tuple(OBSERVATION_SCALES))
        self._ideal_sensors = self.sensors.ideal
        self._commanded = 0.0

        self._scales = [OBSERVATION_SCALES[name] for name in self.observations]
        self._indices = [_VALUE_INDEX[name] for name in self.observations]
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        size = len(self.observations) * history_length
        bound = np.full(size, OBSERVATION_BOUND, dtype=np.float32)
        self.observation_space = spaces.Box(-bound, bound, dtype=np.float32)
        self.sim: Simulation | None = None
        self._frames = np.zeros((self.history_length, len(self.observations)))
        self._renderer = None
        self._termination: str | None = None
        self._start_kind: str | None = None  # the start the last reset chose
        self._cycle_steps: int | None = None  # steps per cycle of the start state (None: a disturbance)

    # -- validation helpers ------------------------------------------------------------------
    def _check_lowest_height(self) -> None:
        """The lowest height a reset can use must leave the plate clear of the ground at any start:
        the largest disturbance, or the one the developed starts grow from (START_PITCH)."""
        named = [("height", self.height)] if self.height_range is None else [("height_range", self.height_range[0])]
        for name, lowest in named:
            if lowest is None:
                continue
            pitch = max(DISTURBANCE_PITCH[1], START_PITCH)
            worst = min(clearance(self.plate, lowest, DISTURBANCE_PLUNGE, sign * pitch) for sign in (1, -1))
            if worst <= self.contact_clearance:
                need = lowest - worst + self.contact_clearance
                raise ValueError(
                    f"{name}: at H = {lowest:g} c a plate starting {DISTURBANCE_PLUNGE:g} c down and {pitch:g} rad "
                    f"off level is within the contact clearance ({self.contact_clearance:.4g} c) of the ground; the "
                    f"lowest height this plate and lattice accept is above {need:.4g} c"
                )

    @staticmethod
    def _check_steps(name: str, value: tuple[float, float]) -> tuple[float, float]:
        """Two grid steps (in V and in H), each positive and finite; their order is free."""
        if not isinstance(value, (tuple, list)) or len(value) != 2 or not all(_is_real(v) for v in value):
            raise ValueError(f"{name} must be a pair of grid steps (dV, dH), got {value!r}")
        steps = tuple(float(v) for v in value)
        if not all(math.isfinite(v) and v > 0 for v in steps):
            raise ValueError(f"{name} must be two positive, finite grid steps (dV, dH), got {value!r}")
        return steps

    @staticmethod
    def _check_range(name: str, value: tuple[float, float] | None, lower: float) -> tuple[float, float] | None:
        if value is None:
            return None
        if not isinstance(value, (tuple, list)) or len(value) != 2 or not all(_is_real(v) for v in value):
            raise ValueError(f"{name} must be a pair (low, high) of numbers, got {value!r}")
        low, high = (float(v) for v in value)
        if not (math.isfinite(low) and math.isfinite(high) and lower < low <= high):
            raise ValueError(f"{name} must be (low, high) with {lower} < low <= high, got {value!r}")
        return low, high

    @staticmethod
    def _check_gust(gust: object) -> Gust | None:
        if gust is not None and not isinstance(gust, GUST_TYPES):
            names = [t.__name__ for t in GUST_TYPES]
            raise ValueError(f"gust must be one of {names} or None, got {gust!r}")
        return gust

    def _episode_gust(self, gust: Gust | None, offset: float) -> Gust | None:
        """The episode's gust: drawn from the env's RNG with ``random_gust``, and timed from the
        episode start (``offset`` semichords into the restored state's clock)."""
        if gust is None:
            return None
        rng = self.np_random
        if self.random_gust:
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

    @staticmethod
    def _check_start(start: str) -> str:
        if not isinstance(start, str) or start not in STARTS:
            raise ValueError(f"start must be one of {list(STARTS)}, got {start!r}")
        return start

    def _developed_start(self, start: str, flow: Flow):
        """The cached state to start from (``None``: a disturbance start) and the start it is.

        ``"auto"`` takes the developed LCO where there is one within ``max_pitch``, the switch-on
        state where the growing motion reaches the ground (or fails, forms no steady cycle, or
        settles on a cycle beyond ``max_pitch``) first, and a disturbance where the open loop decays.
        """
        args = (self.plate, flow.reduced_speed, flow.height, self.n_elements, self.wake, self.solver)
        if start == "lco":
            return developed_lco(*args, contact_clearance=self.contact_clearance), start
        if start == "switch_on":
            return switch_on_state(*args, contact_clearance=self.contact_clearance), start
        try:
            lco = developed_lco(*args, contact_clearance=self.contact_clearance)
            if lco.pitch_amplitude < self.max_pitch:
                return lco, "lco"
        except NoLimitCycle as missing:
            if missing.reason == "decays":
                return None, "disturbance"
        return switch_on_state(*args, contact_clearance=self.contact_clearance), "switch_on"

    # -- gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"reset: options must be a dict of {sorted(_OPTIONS)}, got {type(options).__name__}")
        options = dict(options or {})
        unknown = set(options) - _OPTIONS
        if unknown:
            raise ValueError(f"reset: unknown option(s) {sorted(unknown)}; valid options are {sorted(_OPTIONS)}")
        speed = options.get("reduced_speed", self._draw(self.speed_range, self.reduced_speed, self.draw_grid[0]))
        if "height" in options:
            height = options["height"]
        elif self.free_air_probability > 0 and self.np_random.uniform() < self.free_air_probability:
            height = None
        else:
            height = self._draw(self.height_range, self.height, self.draw_grid[1])
        initial = options.get("initial_state")
        if initial is not None and not isinstance(initial, InitialState):
            raise ValueError(f"reset: initial_state must be an InitialState, got {type(initial).__name__}")
        if initial is not None and options.get("start", "disturbance") != "disturbance":
            raise ValueError("reset: initial_state sets a disturbance start; it cannot be combined with start='lco'")
        start = self._check_start(options.get("start", "disturbance" if initial is not None else self.start))
        if initial is not None and abs(initial.theta) >= self.max_pitch:
            raise ValueError(
                f"reset: initial_state.theta = {initial.theta!r} is beyond max_pitch = {self.max_pitch} rad "
                "(the episode would end at once)"
            )
        gust = self._check_gust(options.get("gust", self.gust))
        flow = Flow(reduced_speed=speed, height=height, n_elements=self.n_elements, initial=initial or InitialState())
        lco, phase, offset = None, 0, 0.0
        if start != "disturbance":
            lco, start = self._developed_start(start, flow)
        if start == "disturbance" and initial is None:
            theta0 = self.np_random.uniform(*DISTURBANCE_PITCH) * self.np_random.choice([-1.0, 1.0])
            initial = InitialState(h=float(self.np_random.uniform(-DISTURBANCE_PLUNGE, DISTURBANCE_PLUNGE)),
                                   theta=float(theta0))  # fmt: skip
            flow = dataclasses.replace(flow, initial=initial)
        if lco is not None:
            phase = int(self.np_random.integers(0, lco.period))  # a random phase of the cycle
            offset = (int(lco.snapshot.state.integrator.step[0]) + phase) * 2.0 / self.n_elements
        flow = dataclasses.replace(flow, gust=self._episode_gust(gust, offset))
        self.sim = Simulation(
            self.plate,
            flow,
            wake=self.wake,
            solver=self.solver,
            record_history=False,
            contact_clearance=self.contact_clearance,
        )
        if lco is not None:
            self.sim.restore(lco.snapshot)
            self.sim.run(phase)
        self._termination = None
        self._start_kind = start
        self._cycle_steps = None if lco is None else lco.period
        self._frames[:] = 0.0
        self._applied = self._commanded = 0.0
        self._actuator_state.reset()
        self._measure()
        self._push_frame(reset=True)
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info(None)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        value = self.begin_step(self._action_value(action))
        if value is None:
            return self.step_after_termination()
        error = None
        try:
            self.sim.step(self._applied)
        except SimulationError as err:
            error = err
        return self.finish_step(value, error)

    # -- the step protocol: step() is begin_step, the simulation's step, finish_step; the batched
    # vector env calls the same three around its batched physics (flutter_env.envs.vector) --------
    def begin_step(self, value: float) -> float | None:
        """Set the moment to apply (:attr:`applied_moment`) for a checked action value; ``None``
        after termination (then :meth:`step_after_termination` is the step's reply)."""
        if self.sim is None:
            raise RuntimeError("PlateFlutterGroundEnv: call reset() before step()")
        if self._termination is not None:
            return None
        value = min(1.0, max(-1.0, value)) if self.control else 0.0
        self._commanded = value * self.max_control_moment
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
        if self._termination == "interrupted":
            ended = "the episode ended when an exception interrupted the batched step before it"
        else:
            ended = f"this environment has already returned terminated = True ({self._termination})"
        gym.logger.warn(
            f"You are calling 'step()' even though {ended}. Call 'reset()' first; the plate stays where it "
            "ended and the reward is 0."
        )
        return self._observation(), 0.0, True, False, self._info(self._termination)

    def finish_step(self, value: float, error: SimulationError | None) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Observation, reward, termination and info after the physics advanced (or failed)."""
        cause = None if error is None else error.cause
        self._measure()
        h, theta = self._values[0], self._values[2]
        if cause is None and abs(theta) > self.max_pitch:
            cause = "pitch_limit"
        self._termination = cause
        self._push_frame()
        w = self.reward_weights
        reward = w.reward(w.cost(theta, h, value))
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, cause is not None, False, self._info(cause)

    @staticmethod
    def _action_value(action: np.ndarray) -> float:
        """The action as one float; a clear error for a wrong shape, a complex or a non-finite value."""
        array = np.asarray(action)
        if array.dtype.kind not in "fiub":
            raise TypeError(f"PlateFlutterGroundEnv.step: the action must be real, got {action!r} ({array.dtype})")
        if array.shape not in ((), (1,)):
            raise ValueError(
                f"PlateFlutterGroundEnv.step: the action must have shape (1,) (or be a scalar), got {array.shape}"
            )
        value = float(array.reshape(-1)[0])
        if not math.isfinite(value):
            raise ValueError(f"PlateFlutterGroundEnv.step: the action must be finite, got {action!r}")
        return value

    def _draw(self, bounds: tuple[float, float] | None, nominal: float | None, grid: float) -> float | None:
        if bounds is None:
            return nominal
        return on_grid(self.np_random.uniform(*bounds), grid, bounds)

    def _measure(self) -> None:
        """Read the quantities the observation, reward and info are made of, once per step."""
        sim = self.sim
        h, h_rate, theta, theta_rate = sim.state
        gap = clearance(sim.plate, sim.flow.height, h, theta)
        height = sim.flow.height
        altitude = ALTIMETER_RANGE if height is None else min(height, ALTIMETER_RANGE)
        self._values = (h, h_rate, theta, theta_rate, sim.cn, sim.cm, gap, sim.flow.reduced_speed, altitude)
        if sim.config.gust.on:  # the gust at the elastic axis, per U
            height = 0.0 if sim.flow.height is None else sim.flow.height
            u, w = sim.gust_velocity(np.zeros(1), np.array([height - h]))
            self._gust = (float(u[0]), float(w[0]))
        else:
            self._gust = (0.0, 0.0)

    def _push_frame(self, reset: bool = False) -> None:
        frame = self._frames
        if self.history_length > 1:
            frame[:-1] = frame[1:]
        row = frame[-1]
        values = [self._values[index] for index in self._indices]
        if not self._ideal_sensors:  # noise from the env's generator, then the delay line
            values = self._sensor_state.measure(np.array(values), self.np_random, reset=reset)
        for i, value in enumerate(values):
            x = value / self._scales[i]
            # NaN only on a failed step (the episode ends there); inf is clearance without ground
            row[i] = 0.0 if x != x else min(OBSERVATION_BOUND, max(-OBSERVATION_BOUND, x))

    def _observation(self) -> np.ndarray:
        return self._frames.reshape(-1).astype(np.float32)

    def _info(self, cause: str | None) -> dict[str, Any]:
        h, _, theta, _, cn, cm, gap, _, _ = self._values
        return {
            "termination": cause,
            "start": self._start_kind,
            "cycle_steps": self._cycle_steps,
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
            "gust_u": self._gust[0],
            "gust_w": self._gust[1],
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
        state = self.__dict__.copy()
        state["_renderer"] = None  # figures do not travel to subprocesses
        return state


def on_grid(value: float, grid: float, bounds: tuple[float, float]) -> float:
    """``value`` moved to the nearest multiple of ``grid`` within ``bounds`` (rounded to 10
    decimals, so that 0.3 is 0.3, not 0.30000000000000004: the LCO cache's keys are the values)."""
    return float(min(max(round(round(value / grid) * grid, 10), bounds[0]), bounds[1]))


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _check_type(name: str, value: object, kind: type) -> object:
    if not isinstance(value, kind):
        raise TypeError(f"{name} must be a {kind.__name__}, got {type(value).__name__}")
    return value


def _check_n_elements(value: object) -> int:
    """``n_elements`` checked before anything is derived from it."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"n_elements must be an integer number of bound elements, got {value!r}")
    if not 2 <= value <= MAX_ELEMENTS:
        raise ValueError(
            f"n_elements must lie in [2, {MAX_ELEMENTS}], got {value!r} (the default 20 is converged to about 0.5 %)"
        )
    if value > SLOW_ELEMENTS:
        warnings.warn(
            f"n_elements = {value}: one step costs about (N/20)^3 times the default's 0.13 ms; "
            f"above {SLOW_ELEMENTS} elements training is impractical",
            stacklevel=3,
        )
    return int(value)
