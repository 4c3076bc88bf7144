"""The environment's arguments, validated once, at construction: :class:`EnvConfig`.

Every argument of :class:`~flutter_env.envs.plate_flutter_ground.PlateFlutterGroundEnv` but
``render_mode`` is a field here; a wrong one raises ``TypeError`` or ``ValueError`` naming it,
before any simulation. What cannot start at all is refused here too: a lowest height at which
the plate would start within the contact clearance of the ground, a history too long to use.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from flutter_env.envs.actuation import Actuator, HardwareRange, Sensors
from flutter_env.envs.checks import is_real, real_pair
from flutter_env.envs.lco_cache import START_PITCH
from flutter_env.envs.observer import OBSERVATION_SCALES
from flutter_env.envs.plate_range import PlateRange
from flutter_env.envs.reward import RewardWeights
from flutter_env.params import GUST_TYPES, Flow, Gust, Plate, SolverSettings, WakeSettings, clearance
from flutter_env.simulation import resolve_contact_clearance

__all__ = [
    "EnvConfig",
    "STARTS",
    "DEFAULT_OBSERVATIONS",
    "DISTURBANCE_PLUNGE",
    "DISTURBANCE_PITCH",
    "MAX_ENV_ELEMENTS",
    "SLOW_ELEMENTS",
    "MAX_HISTORY_LENGTH",
]

# One step's cost grows as N_el^3 (the dense solve): above SLOW_ELEMENTS training becomes
# impractical (a warning), above MAX_ENV_ELEMENTS even an evaluation episode takes hours (an
# error; the physics itself accepts up to flutter_env.params.MAX_ELEMENTS).
SLOW_ELEMENTS = 100
MAX_ENV_ELEMENTS = 500
# The longest observation history (frames): five default episodes; a longer memory holds nothing
# an episode can use, and every frame is copied at every step.
MAX_HISTORY_LENGTH = 10_000
STARTS = ("lco", "switch_on", "auto", "disturbance")
DEFAULT_OBSERVATIONS = ("h", "h_rate", "theta", "theta_rate")
# A disturbance start (the paper's): |h_0| up to this many chords, |theta_0| in this range (rad).
DISTURBANCE_PLUNGE = 0.01
DISTURBANCE_PITCH = (0.01, 0.05)


@dataclass(frozen=True)
class EnvConfig:
    """The environment's settings (their meaning: the env's docstring, Arguments)."""

    plate: Plate = field(default_factory=Plate)
    reduced_speed: float = 1.95
    height: float | None = 0.5
    n_elements: int = 20
    wake: WakeSettings = field(default_factory=WakeSettings)
    solver: SolverSettings = field(default_factory=SolverSettings)
    max_control_moment: float = 0.1
    control: bool = True
    observations: tuple[str, ...] = DEFAULT_OBSERVATIONS
    history_length: int = 1
    reward_weights: RewardWeights = field(default_factory=RewardWeights)
    max_pitch: float = 0.5
    contact_clearance: float | None = None
    speed_range: tuple[float, float] | None = None
    height_range: tuple[float, float] | None = None
    free_air_probability: float = 0.0
    draw_grid: tuple[float, float] = (0.01, 0.05)
    start: str = "lco"
    gust: Gust | None = None
    random_gust: bool = False
    actuator: Actuator = field(default_factory=Actuator)
    sensors: Sensors = field(default_factory=Sensors)
    hardware_range: HardwareRange | None = None
    plate_range: PlateRange | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "n_elements", _check_n_elements(self.n_elements))
        models = (("plate", Plate), ("wake", WakeSettings), ("solver", SolverSettings),
                  ("reward_weights", RewardWeights), ("actuator", Actuator), ("sensors", Sensors))  # fmt: skip
        for name, kind in models:
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        if not (is_real(self.max_control_moment) and math.isfinite(self.max_control_moment)
                and self.max_control_moment > 0):  # fmt: skip
            raise ValueError(f"max_control_moment must be positive and finite, got {self.max_control_moment!r}")
        if not (is_real(self.max_pitch) and 0 < self.max_pitch < math.pi / 2):
            raise ValueError(f"max_pitch must lie in (0, pi/2) rad, got {self.max_pitch!r}")
        if not isinstance(self.control, (bool, np.bool_)):
            raise TypeError(f"control must be a bool (False: open loop), got {self.control!r}")
        set_(self, "observations", _check_observations(self.observations))
        history = self.history_length
        if isinstance(history, bool) or not isinstance(history, (int, np.integer)) or history < 1:
            raise ValueError(f"history_length must be a positive integer, got {history!r}")
        if history > MAX_HISTORY_LENGTH:
            raise ValueError(f"history_length = {history}: at most {MAX_HISTORY_LENGTH} frames (five default "
                             "episodes; a longer memory holds nothing an episode can use)")  # fmt: skip
        set_(self, "max_control_moment", float(self.max_control_moment))
        set_(self, "control", bool(self.control))
        set_(self, "history_length", int(history))
        set_(self, "max_pitch", float(self.max_pitch))
        set_(self, "contact_clearance", resolve_contact_clearance(self.contact_clearance, self.n_elements))
        set_(self, "speed_range", _check_range("speed_range", self.speed_range))
        set_(self, "height_range", _check_range("height_range", self.height_range))
        if not (is_real(self.free_air_probability) and 0.0 <= self.free_air_probability <= 1.0):
            raise ValueError(f"free_air_probability must lie in [0, 1], got {self.free_air_probability!r}")
        set_(self, "free_air_probability", float(self.free_air_probability))
        set_(self, "draw_grid", _check_steps("draw_grid", self.draw_grid))
        if not isinstance(self.start, str) or self.start not in STARTS:
            raise ValueError(f"start must be one of {list(STARTS)}, got {self.start!r}")
        if self.hardware_range is not None and not isinstance(self.hardware_range, HardwareRange):
            raise TypeError(f"hardware_range must be a HardwareRange or None, got {type(self.hardware_range).__name__}")
        if self.plate_range is not None:
            if not isinstance(self.plate_range, PlateRange):
                raise TypeError(f"plate_range must be a PlateRange or None, got {type(self.plate_range).__name__}")
            self.plate_range.check(self.plate)
        check_gust(self.gust)
        if not isinstance(self.random_gust, (bool, np.bool_)):
            raise TypeError(f"random_gust must be a bool, got {self.random_gust!r}")
        if self.random_gust and self.gust is None:
            raise ValueError("random_gust=True needs a gust to draw from (e.g. gust=Turbulence(0.02))")
        set_(self, "random_gust", bool(self.random_gust))
        for name in ("reduced_speed", "height"):  # the nominal operating point, now, not at the first reset
            if getattr(self, name) is not None and not is_real(getattr(self, name)):
                raise TypeError(f"{name} must be a number, got {getattr(self, name)!r}")
        set_(self, "reduced_speed", Flow(reduced_speed=self.reduced_speed, n_elements=self.n_elements).reduced_speed)
        set_(self, "height", Flow(height=self.height).height)
        self._check_lowest_height()

    @property
    def step(self) -> float:
        """Semichords of travel per environment step."""
        return 2.0 / self.n_elements

    def _check_lowest_height(self) -> None:
        """The lowest height a reset can use must leave the plate clear of the ground at any start:
        the largest disturbance, or the one the developed starts grow from (START_PITCH)."""
        name, lowest = ("height", self.height) if self.height_range is None else ("height_range", self.height_range[0])
        if lowest is None:
            return
        pitch = max(DISTURBANCE_PITCH[1], START_PITCH)
        worst = min(clearance(self.plate, lowest, DISTURBANCE_PLUNGE, sign * pitch) for sign in (1, -1))
        gap = self.contact_clearance
        assert gap is not None  # resolved before this check
        if worst <= gap:
            need = lowest - worst + gap
            raise ValueError(
                f"{name}: at H = {lowest:g} c a plate starting {DISTURBANCE_PLUNGE:g} c down and {pitch:g} rad "
                f"off level is within contact_clearance ({gap:.4g} c) of the ground; the lowest height this plate "
                f"and lattice accept is above {need:.4g} c, or choose a smaller contact_clearance"
            )


def check_gust(gust: object) -> Gust | None:
    """``gust`` if it is one of the gusts (or ``None``), else a ``ValueError`` naming them."""
    if gust is not None and not isinstance(gust, GUST_TYPES):
        raise ValueError(f"gust must be one of {[t.__name__ for t in GUST_TYPES]} or None, got {gust!r}")
    return gust


def _check_observations(observations: object) -> tuple[str, ...]:
    if isinstance(observations, str) or not isinstance(observations, (tuple, list)):
        raise TypeError(f"observations must be a tuple of names such as ('theta', 'theta_rate'), got {observations!r}")
    if not observations:
        raise ValueError(f"observations must name at least one quantity of {list(OBSERVATION_SCALES)}")
    if not all(isinstance(name, str) for name in observations):
        raise TypeError(f"observations must be names (str) such as ('theta', 'theta_rate'), got {observations!r}")
    unknown = [name for name in observations if name not in OBSERVATION_SCALES]
    if unknown:
        raise ValueError(f"observations: unknown names {unknown}; choose from {list(OBSERVATION_SCALES)}")
    if len(set(observations)) != len(observations):
        raise ValueError(f"observations: each name at most once, got {observations!r}")
    return tuple(observations)


def _check_steps(name: str, value: object) -> tuple[float, float]:
    """Two grid steps (in V and in H), each positive and finite; their order is free."""
    if not isinstance(value, (tuple, list)) or len(value) != 2 or not all(is_real(v) for v in value):
        raise ValueError(f"{name} must be a pair of grid steps (dV, dH), got {value!r}")
    steps = (float(value[0]), float(value[1]))
    if not all(math.isfinite(v) and v > 0 for v in steps):
        raise ValueError(f"{name} must be two positive, finite grid steps (dV, dH), got {value!r}")
    return steps


def _check_range(name: str, value: object) -> tuple[float, float] | None:
    return None if value is None else real_pair(name, value, positive=True)


def _check_n_elements(value: object) -> int:
    """``n_elements`` checked before anything is derived from it."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"n_elements must be an integer number of bound elements, got {value!r}")
    if not 2 <= value <= MAX_ENV_ELEMENTS:
        raise ValueError(
            f"n_elements must lie in [2, {MAX_ENV_ELEMENTS}], got {value!r} (the default 20 is converged to 0.5 %)"
        )
    if value > SLOW_ELEMENTS:
        warnings.warn(
            f"n_elements = {value}: one step costs about (N/20)^3 times the default's; above {SLOW_ELEMENTS} "
            "elements training is impractical",
            stacklevel=5,
        )
    return int(value)
