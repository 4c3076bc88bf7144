"""What the controller sees of the plate: the quantities measured, the sensor model and the
stacked frames of the observation (:class:`Observer`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flutter_env.envs.actuation import Sensors, SensorState
from flutter_env.params import clearance
from flutter_env.simulation import Simulation

__all__ = ["Observer", "OBSERVATION_SCALES", "OPERATING_POINT", "ALTIMETER_RANGE", "OBSERVATION_BOUND"]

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


class Observer:
    """Reads the simulation once per step (:meth:`read`), then makes the observation: the
    observed quantities through the sensor model (noise from the env's generator, then the delay
    line), scaled, clipped and stacked into ``history_length`` frames, newest last.

    ``values`` are the true quantities in the order of :data:`OBSERVATION_SCALES` (what the
    reward, the termination and the info use); ``gust`` the gust velocity (per U) at the axis.
    """

    def __init__(self, observations: tuple[str, ...], history_length: int, sensors: Sensors) -> None:
        self.observations, self.history_length = observations, history_length
        self._scales = [OBSERVATION_SCALES[name] for name in observations]
        self._indices = [list(OBSERVATION_SCALES).index(name) for name in observations]
        self._sensor_state = SensorState(sensors, observations, tuple(OBSERVATION_SCALES))
        self._ideal = sensors.ideal
        self.frames = np.zeros((history_length, len(observations)))
        self.values: tuple[float, ...] = (0.0,) * len(OBSERVATION_SCALES)
        self.gust = (0.0, 0.0)

    @property
    def size(self) -> int:
        return len(self.observations) * self.history_length

    def read(self, sim: Simulation) -> None:
        """Read the quantities the observation, reward and info are made of, once per step."""
        h, h_rate, theta, theta_rate = sim.state
        gap = clearance(sim.plate, sim.flow.height, h, theta)
        height = sim.flow.height
        altitude = ALTIMETER_RANGE if height is None else min(height, ALTIMETER_RANGE)
        self.values = (h, h_rate, theta, theta_rate, sim.cn, sim.cm, gap, sim.flow.reduced_speed, altitude)
        if sim.config.gust.on:  # the gust at the elastic axis, per U
            axis = 0.0 if height is None else height
            u, w = sim.gust_velocity(np.zeros(1), np.array([axis - h]))
            self.gust = (float(u[0]), float(w[0]))
        else:
            self.gust = (0.0, 0.0)

    def push(self, rng: np.random.Generator, reset: bool = False) -> None:
        """Measure the values read into the newest frame (the oldest drops out); at a reset the
        frames start from zeros and the sensors' delay line fills with the first measurement."""
        frames = self.frames
        if reset:
            frames[:] = 0.0
        if self.history_length > 1:
            frames[:-1] = frames[1:]
        row = frames[-1]
        values: Sequence[float] | np.ndarray = [self.values[index] for index in self._indices]
        if not self._ideal:  # noise from the env's generator, then the delay line
            values = self._sensor_state.measure(np.array(values), rng, reset=reset)
        for i, value in enumerate(values):
            x = value / self._scales[i]
            # NaN only on a failed step (the episode ends there); inf is clearance without ground
            row[i] = 0.0 if x != x else min(OBSERVATION_BOUND, max(-OBSERVATION_BOUND, x))

    def observation(self) -> np.ndarray:
        return self.frames.reshape(-1).astype(np.float32)
