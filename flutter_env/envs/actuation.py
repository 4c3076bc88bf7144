"""Actuator and sensor models of the environment: what the controller's command becomes before it
reaches the plate, and what the controller sees of the plate.

Both default to ideal (the moment commanded is the moment applied; the observation is the state,
exactly and at once), which is ``PlateFlutterGround-v0``. Times are in semichords of travel (the
reduced time ``s``), delays in steps (one step is ``2 / N_el`` semichords).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from flutter_env.envs.checks import is_real

__all__ = [
    "Actuator",
    "Sensors",
    "Hardware",
    "HardwareRange",
    "TRAINING_HARDWARE",
    "ActuatorState",
    "SensorState",
    "action_value",
]


@dataclass(frozen=True)
class Actuator:
    """A torque actuator between the action and the plate.

    The command (the action times ``max_control_moment``) is delayed by ``delay`` steps, then
    followed by a first-order lag ``dM/ds = (M_c - M) / time_constant`` whose rate is limited to
    ``|dM/ds| <= rate_limit``. Over each step the plate receives the exact mean of the delivered
    moment for the command held through the step, so the impulse is exact.

    Parameters
    ----------
    time_constant
        Semichords; 0 for no lag.
    rate_limit
        Moment coefficient per semichord; ``None`` for no limit.
    delay
        Transport delay in steps (0 to 1000).
    """

    time_constant: float = 0.0
    rate_limit: float | None = None
    delay: int = 0

    def __post_init__(self) -> None:
        if not (is_real(self.time_constant) and math.isfinite(self.time_constant) and self.time_constant >= 0):
            raise ValueError(f"Actuator.time_constant must be >= 0 semichords, got {self.time_constant!r}")
        if self.rate_limit is not None and not (
            is_real(self.rate_limit) and math.isfinite(self.rate_limit) and self.rate_limit > 0
        ):
            raise ValueError(f"Actuator.rate_limit must be positive (or None), got {self.rate_limit!r}")
        _check_delay("Actuator", self.delay)

    @property
    def ideal(self) -> bool:
        return self.time_constant == 0 and self.rate_limit is None and self.delay == 0


@dataclass(frozen=True)
class Sensors:
    """Noisy, delayed measurements of the observed quantities.

    Parameters
    ----------
    noise
        Standard deviation of the zero-mean Gaussian noise added to each named quantity, in its
        own units (``{"theta": 0.002, "theta_rate": 0.001}``: rad and rad per semichord); names
        not given are exact. Drawn from the environment's seeded generator.
    delay
        Steps between a measurement and the observation that carries it (0 to 1000).
    """

    noise: Mapping[str, float] = field(default_factory=dict)
    delay: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.noise, Mapping):
            raise TypeError(f"Sensors.noise must map names to standard deviations, got {self.noise!r}")
        for name, sigma in self.noise.items():
            if not (is_real(sigma) and math.isfinite(sigma) and sigma >= 0):
                raise ValueError(f"Sensors.noise[{name!r}] must be a standard deviation >= 0, got {sigma!r}")
        object.__setattr__(self, "noise", dict(self.noise))
        _check_delay("Sensors", self.delay)

    @property
    def ideal(self) -> bool:
        return self.delay == 0 and not any(self.noise.values())


@dataclass(frozen=True)
class Hardware:
    """Hardware other than as built: factors on an actuator's rate limit and time constant and
    on its sensors' noise, and steps of actuator delay added (1, 1, 0 and 1: as built)."""

    rate_limit_factor: float = 1.0
    time_constant_factor: float = 1.0
    extra_delay: int = 0
    noise_factor: float = 1.0

    def __post_init__(self) -> None:
        for name in ("rate_limit_factor", "time_constant_factor", "noise_factor"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"Hardware.{name} must be positive and finite, got {value!r}")
        delay = self.extra_delay
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay <= 1000:
            raise ValueError(f"Hardware.extra_delay must be an integer number of steps from 0 to 1000, got {delay!r}")

    @property
    def nominal(self) -> bool:
        return self == Hardware()

    def apply(self, actuator: Actuator, sensors: Sensors) -> tuple[Actuator, Sensors]:
        """``actuator`` and ``sensors`` as this hardware changes them."""
        rate = None if actuator.rate_limit is None else actuator.rate_limit * self.rate_limit_factor
        changed = Actuator(actuator.time_constant * self.time_constant_factor, rate, actuator.delay + self.extra_delay)
        noise = {name: sigma * self.noise_factor for name, sigma in sensors.noise.items()}
        return changed, Sensors(noise=noise, delay=sensors.delay)

    def describe(self) -> str:
        parts = [
            f"{self.rate_limit_factor:g} x rate limit" if self.rate_limit_factor != 1 else "",
            f"{self.time_constant_factor:g} x time constant" if self.time_constant_factor != 1 else "",
            f"+{self.extra_delay} steps of delay" if self.extra_delay else "",
            f"{self.noise_factor:g} x sensor noise" if self.noise_factor != 1 else "",
        ]
        return ", ".join(p for p in parts if p) or "as built"


@dataclass(frozen=True)
class HardwareRange:
    """Domain randomisation of the hardware: each reset draws a :class:`Hardware` with every
    factor uniform in its ``(low, high)`` range and the extra delay an integer uniform in its
    range, both ends included; ``(1, 1)`` and ``(0, 0)`` leave a part as built.

    :data:`TRAINING_HARDWARE` is the range the benchmark's training may use: it spans the test
    split's degraded hardware (``agents.splits``), so that those cases lie inside what training
    sees, though none of them is drawn exactly.
    """

    rate_limit_factor: tuple[float, float] = (1.0, 1.0)
    time_constant_factor: tuple[float, float] = (1.0, 1.0)
    extra_delay: tuple[int, int] = (0, 0)
    noise_factor: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name in ("rate_limit_factor", "time_constant_factor", "extra_delay", "noise_factor"):
            value = getattr(self, name)
            if not (isinstance(value, tuple) and len(value) == 2 and value[0] <= value[1]):
                raise ValueError(f"HardwareRange.{name} must be a (low, high) pair with low <= high, got {value!r}")
            for end in value:  # each end must be a valid hardware
                Hardware(**{name: end})

    def draw(self, rng: np.random.Generator) -> Hardware:
        """One hardware of the range, from ``rng`` (four draws, always, so that the stream after
        it does not depend on which ranges are degenerate)."""
        rate, tau, noise = (float(rng.uniform(*r)) for r in (self.rate_limit_factor, self.time_constant_factor,
                                                              self.noise_factor))  # fmt: skip
        delay = int(rng.integers(self.extra_delay[0], self.extra_delay[1], endpoint=True))
        return Hardware(rate, tau, delay, noise)


class ActuatorState:
    """The actuator's memory over one episode: the delayed commands and the delivered moment.

    Each step solves ``dM/ds = clip((M_c - M) / tau, -r, r)`` exactly for the held command: a ramp
    at the rate limit while the lag would be faster than it, then the exponential approach.
    """

    def __init__(self, actuator: Actuator, step: float) -> None:
        self.actuator, self.step = actuator, step
        self.reset()

    def reset(self) -> None:
        self._queue = [0.0] * self.actuator.delay
        self.moment = 0.0  # delivered at the end of the last step
        self.rate_limited = False  # whether the rate limit bound during the last step
        self._ideal = self.actuator.ideal

    def apply(self, command: float) -> float:
        """Advance one step with ``command`` and return the mean moment delivered over it
        (:attr:`rate_limited` says whether the rate limit bound during the step)."""
        self.rate_limited = False
        if self._ideal:  # what the lag below gives for no lag, no rate limit and no delay, sooner
            self.moment = command
            return command
        if self._queue:
            self._queue.append(command)
            command = self._queue.pop(0)
        start, step, rate = self.moment, self.step, self.actuator.rate_limit
        ramp = 0.0 if rate is None else (abs(command - start) - rate * self.actuator.time_constant) / rate
        if ramp <= 0.0:  # within the rate limit all step long
            self.moment, mean = self._lag(start, command, step)
            return mean
        self.rate_limited = True
        assert rate is not None  # a ramp needs a rate limit
        corner = start + math.copysign(rate * min(ramp, step), command - start)
        if ramp >= step:  # rate-limited all step long
            self.moment = corner
            return 0.5 * (start + corner)
        self.moment, mean = self._lag(corner, command, step - ramp)
        return (0.5 * (start + corner) * ramp + mean * (step - ramp)) / step

    def _lag(self, start: float, command: float, duration: float) -> tuple[float, float]:
        """End value and mean of the first-order lag from ``start`` over ``duration``.

        ``1 - exp(-x)`` is written ``-expm1(-x)``: for a slow lag (``x = duration / tau`` small)
        the difference of two numbers near 1 would lose every digit of the mean's correction.
        """
        tau = self.actuator.time_constant
        if tau == 0.0:
            return command, command
        x = duration / tau
        approach = -math.expm1(-x)  # 1 - exp(-x), the share of the gap closed over the duration
        return start + (command - start) * approach, command + (start - command) * approach / x


class SensorState:
    """The sensors' memory over one episode: the measurements still in transit.

    ``names`` are the observed quantities, ``known`` every quantity the sensor suite can
    measure, in a fixed order: a suite may carry the noise of a sensor the controller does not
    read (it applies when that quantity is observed), but a name outside ``known`` is an error.
    Each step draws the noise of every known quantity and keeps the observed ones', so the noise
    a channel gets from a seed does not depend on which other channels are observed (two
    controllers that read different channels meet the same noise).
    """

    def __init__(self, sensors: Sensors, names: tuple[str, ...], known: tuple[str, ...] | None = None) -> None:
        known = tuple(names if known is None else known)
        self.sensors = sensors
        unknown = sorted(set(sensors.noise) - set(known))
        if unknown:
            raise ValueError(f"Sensors.noise names {unknown}, which cannot be observed (observable: {list(known)})")
        self._sigma = np.array([sensors.noise.get(name, 0.0) for name in known])
        self._rows = [known.index(name) for name in names]
        self._queue: list[np.ndarray] = []

    def measure(self, values: np.ndarray, rng: np.random.Generator, reset: bool = False) -> np.ndarray:
        """The observation of ``values`` (true, in their units, in the order of ``names``): noise
        added, then delayed. At a reset the delay line fills with the first measurement."""
        if self._sigma.any():
            measured = values + (self._sigma * rng.standard_normal(self._sigma.shape))[self._rows]
        else:
            measured = values.copy()
        if reset:
            self._queue = [measured] * (self.sensors.delay + 1)
        else:
            self._queue.append(measured)
            self._queue.pop(0)
        return self._queue[0]


def action_value(action: np.ndarray) -> float:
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


def _check_delay(owner: str, delay: object) -> None:
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay <= 1000:
        raise ValueError(f"{owner}.delay must be an integer number of steps from 0 to 1000, got {delay!r}")


# The test split's degraded hardware (agents.splits: 0.7 x rate limit, twice the time constant,
# 3 more steps of delay, three times the sensor noise) at the ends of each range, as built at the
# other end: randomised training sees all of it, each part apart and together.
TRAINING_HARDWARE = HardwareRange(
    rate_limit_factor=(0.7, 1.0), time_constant_factor=(1.0, 2.0), extra_delay=(0, 3), noise_factor=(1.0, 3.0)
)
