"""LQG design on identified models: the actuator and sensors in the loop, margins, gain schedules.

A design is an LQR on the plant augmented with the actuator's delay and lag and the sensors'
delay, with a steady-state Kalman filter (current-estimator form) on the measured channels;
the rate limit is left out of the linear design (it only acts on large commands). Units: the
plant input is the action (a fraction of ``max_control_moment``), the outputs are the scaled
observations of :data:`~flutter_env.envs.plate_flutter_ground.OBSERVATION_SCALES`, and one sample
is one environment step of ``2 / N_el`` semichords.

A gust-aware design (``turbulence`` given) adds the gust to the plant: the model's gust channel
(:func:`agents.linear_model.identify` with ``gust=True``) driven by a Dryden shaping filter of the
turbulence's intensity and scale, whose states the filter estimates from the plate's motion and
the regulator answers (feedforward on the estimated gust; its feedback on the plate is the
design's without the gust, by the separation of an uncontrollable disturbance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import control
import numpy as np
from scipy.linalg import solve_discrete_are

from agents.linear_model import OUTPUTS, LinearModel, ModelGrid, identify_grid
from flutter_env.envs.actuation import Actuator, Sensors
from flutter_env.envs.observer import OBSERVATION_SCALES
from flutter_env.params import Turbulence

__all__ = [
    "LQGWeights",
    "LQGDesign",
    "Margins",
    "augmented_plant",
    "dryden_filter",
    "design_lqg",
    "loop_margins",
    "GainSchedule",
    "build_schedule",
    "loop_frequency_response",
    "SCHEDULE_SPEEDS",
    "SCHEDULE_HEIGHTS",
]


@dataclass(frozen=True)
class LQGWeights:
    """Cost ``y' Q y + r u^2`` per step and the Kalman filter's noise model.

    ``pitch_weight = 6.25`` on the scaled pitch (scale 0.25 rad) is the env reward's
    ``(theta / 0.1)^2``, ``plunge_weight = 2`` its ``0.5 (h / 0.05)^2`` (scale 0.1 c) and
    ``control_weight`` its effort term. ``process_noise`` is the model error (per state and
    step), ``measurement_floor`` the variance given to an exact channel so that the filter gain
    stays finite.
    """

    pitch_weight: float = 6.25
    plunge_weight: float = 2.0
    control_weight: float = 0.1
    process_noise: float = 1e-4
    measurement_floor: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("pitch_weight", "plunge_weight", "process_noise"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"LQGWeights.{name} must be finite and >= 0, got {getattr(self, name)!r}")
        for name in ("control_weight", "measurement_floor"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"LQGWeights.{name} must be finite and positive, got {getattr(self, name)!r}")


class LQGDesign(NamedTuple):
    """One design: augmented plant ``z+ = A z + B c``, measurement ``o = C z``, state feedback
    ``c = -K z`` and filter gain ``M`` (``z = z_prior + M (o - C z_prior)``). ``measured``: the
    indices of the measured channels among the model outputs (h, h', theta, theta'). ``Q`` and
    ``control_weight``: the cost per step ``z' Q z + control_weight c^2`` that ``K`` minimises
    (:mod:`agents.mpc` plans on it); ``model_states``: the identified model's states, first in
    ``z`` (:func:`augmented_plant`: the lag's moment follows them)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    M: np.ndarray
    measured: tuple[int, ...]
    step: float  # semichords per sample
    Q: np.ndarray
    control_weight: float
    model_states: int


class Margins(NamedTuple):
    """Loop margins at the plant input, valid for an open-loop unstable plant too (its Nyquist
    curve must encircle -1, so the loop has a lower as well as an upper gain margin).

    ``gain_lower``, ``gain_upper``: the loop stays stable for gains between them (factors on
    the controller's output; 0 or inf where there is none); ``phase``: the smallest angle between
    the loop and -1 at a gain crossover (degrees); ``delay``: the smallest extra delay that makes
    the loop pass through -1 (semichords); ``gain_crossover``: where that delay margin is set
    (rad per semichord).
    """

    gain_lower: float
    gain_upper: float
    phase: float
    delay: float
    gain_crossover: float


def augmented_plant(
    model: LinearModel, actuator: Actuator, sensors: Sensors, measured: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]:
    """The plant from the command to the observation, with the actuator and sensor dynamics.

    State ``z = (x, m, q, r)``: the model's states; the lag's moment at the end of the last step
    (with a lag); the commands in the actuator's delay line (newest first); the measured outputs
    in the sensors' delay line (newest first). Returns ``A, B, C``, the measurement-noise
    variances of the measured channels (scaled units) and their output indices.
    """
    unknown = [name for name in measured if name not in OUTPUTS]
    if unknown or not measured:
        raise ValueError(f"augmented_plant: measured channels must be among {OUTPUTS}, got {measured!r}")
    rows = tuple(OUTPUTS.index(name) for name in measured)
    n, p = model.A.shape[0], len(rows)
    step = 2.0 / model.n_elements
    lag = actuator.time_constant > 0
    x = step / actuator.time_constant if lag else math.inf
    decay = math.exp(-x)
    # share of the step's mean from m, -expm1(-x) / x as the actuator's lag has it (exact for slow lags)
    beta = -math.expm1(-x) / x if lag else 0.0
    da, ds = actuator.delay, sensors.delay
    size = n + int(lag) + da + p * ds
    a = np.zeros((size, size))
    b = np.zeros((size, 1))
    im, iq, ir = n, n + int(lag), n + int(lag) + da
    # the command that reaches the lag this step: the oldest in the delay line, or the new one
    delayed = np.zeros(size)
    if da:
        delayed[iq + da - 1] = 1.0
    delayed_b = 0.0 if da else 1.0
    a[:n, :n] = model.A
    a[:n] += model.B @ ((1.0 - beta) * delayed[None, :])
    b[:n, 0] = model.B[:, 0] * (1.0 - beta) * delayed_b
    if lag:
        a[:n, im] += model.B[:, 0] * beta
        a[im, im] = decay
        a[im] += -math.expm1(-x) * delayed
        b[im, 0] = -math.expm1(-x) * delayed_b
    if da:
        b[iq, 0] = 1.0
        for k in range(1, da):
            a[iq + k, iq + k - 1] = 1.0
    measure = model.C[list(rows)]
    if ds:
        a[ir : ir + p, :n] = measure
        for k in range(1, ds):
            a[ir + k * p : ir + (k + 1) * p, ir + (k - 1) * p : ir + k * p] = np.eye(p)
    c = np.zeros((p, size))
    if ds:
        c[:, ir + (ds - 1) * p : ir + ds * p] = np.eye(p)
    else:
        c[:, :n] = measure
    noise = np.array([(sensors.noise.get(name, 0.0) / OBSERVATION_SCALES[name]) ** 2 for name in measured])
    return a, b, c, noise, rows


def dryden_filter(turbulence: Turbulence, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Dryden vertical spectrum's shaping filter, sampled every ``step`` semichords (U = 1):
    ``g+ = A g + B xi``, ``w = C g`` with ``xi`` unit white noise and ``w`` the gust angle; ``A``
    (2, 2), ``B`` (2, 1), ``C`` (1, 2). Its spectrum is ``(1 + 3 (L w)^2) / (1 + (L w)^2)^2`` in
    shape (``L`` the turbulence's scale in semichords, ``w`` in rad per semichord), scaled so that
    its stationary variance is the turbulence's ``intensity^2``. The Dryden form stands in for the
    env's von Karman spectrum of the same intensity and scale, as it does in flight-control design:
    a filter needs a rational spectrum."""
    from scipy.linalg import solve_discrete_lyapunov

    scale = 2.0 * turbulence.scale_length  # chords to semichords
    shaping = control.c2d(control.ss(control.tf([math.sqrt(3.0) * scale, 1.0], [scale**2, 2.0 * scale, 1.0])), step)
    a, b, c = (np.asarray(m, dtype=float) for m in (shaping.A, shaping.B, shaping.C))
    variance = (c @ solve_discrete_lyapunov(a, b @ b.T) @ c.T).item()
    return a, b * (turbulence.intensity / math.sqrt(variance)), c


def design_lqg(
    model: LinearModel,
    actuator: Actuator | None = None,
    sensors: Sensors | None = None,
    measured: tuple[str, ...] = OUTPUTS,
    weights: LQGWeights | None = None,
    turbulence: Turbulence | None = None,
) -> LQGDesign:
    """LQR gain (``control.dlqr``) and steady-state Kalman filter gain on the augmented plant;
    with ``turbulence``, on the plant with the gust's states too (appended after the others;
    ``model`` needs its gust channel)."""
    actuator, sensors, weights = actuator or Actuator(), sensors or Sensors(), weights or LQGWeights()
    a, b, c, noise, rows = augmented_plant(model, actuator, sensors, measured)
    n = model.A.shape[0]
    process = np.zeros_like(a)
    process[:n, :n] = weights.process_noise * np.eye(n)
    if turbulence is not None:
        if model.gust_input is None:
            raise ValueError("design_lqg: a gust-aware design needs the model's gust channel: identify(..., gust=True)")
        a_g, b_g, c_g = dryden_filter(turbulence, 2.0 / model.n_elements)
        size, states = a.shape[0], a.shape[0] + a_g.shape[0]
        a = np.block([[a, np.zeros((size, a_g.shape[0]))], [np.zeros((a_g.shape[0], size)), a_g]])
        a[:n, size:] = model.gust_input @ c_g
        b, c = np.vstack([b, np.zeros((states - size, 1))]), np.hstack([c, np.zeros((c.shape[0], states - size))])
        process = np.block([[process, np.zeros((size, states - size))], [np.zeros((states - size, size)), b_g @ b_g.T]])
    q_y = np.diag([weights.plunge_weight, 0.0, weights.pitch_weight, 0.0])
    q = np.zeros_like(a)
    q[:n, :n] = model.C.T @ q_y @ model.C
    gain, _, _ = control.dlqr(a, b, q, np.array([[weights.control_weight]]))
    process += 1e-12 * np.eye(a.shape[0])  # the delay lines carry no noise; keeps the Riccati solve regular
    r = np.diag(np.maximum(noise, weights.measurement_floor))
    prior = solve_discrete_are(a.T, c.T, process, r)
    filter_gain = prior @ c.T @ np.linalg.inv(c @ prior @ c.T + r)
    return LQGDesign(a, b, c, np.asarray(gain), filter_gain, rows, 2.0 / model.n_elements, q, weights.control_weight, n)


def _controller_system(design: LQGDesign) -> control.StateSpace:
    """The controller from the observation to the command, as a discrete system.

    With ``w_k = z_{k-1}``: ``w+ = (I - M C)(A - B K) w + M o`` and ``c = -K w+``.
    """
    a, b, c, k, m = design.A, design.B, design.C, design.K, design.M
    closed = (np.eye(a.shape[0]) - m @ c) @ (a - b @ k)
    return control.ss(closed, m, -k @ closed, -k @ m, dt=design.step)


def loop_frequency_response(design: LQGDesign, frequencies: np.ndarray) -> np.ndarray:
    """The loop transfer ``L = -K(z) P(z)`` at the plant input at ``frequencies`` (rad per semichord)."""
    loop = -_controller_system(design) * control.ss(design.A, design.B, design.C, 0.0, dt=design.step)
    return np.asarray(loop(np.exp(1j * frequencies * design.step))).reshape(-1)


def loop_margins(design: LQGDesign) -> Margins:
    """Gain, phase and delay margins of the loop broken at the plant input, from every crossover
    ``control.stability_margins`` finds on the loop's response (4000 frequencies up to Nyquist)."""
    frequencies = np.geomspace(1e-4, math.pi / design.step, 4000)
    response = control.frd(loop_frequency_response(design, frequencies), frequencies)
    gains, phases, _, _, crossovers, _ = (np.atleast_1d(x) for x in control.stability_margins(response, returnall=True))
    gains = gains[np.isfinite(gains)]
    lower = float(np.max(gains[gains < 1], initial=0.0))
    upper = float(np.min(gains[gains > 1], initial=math.inf))
    phases, crossovers = phases[np.isfinite(phases)], crossovers[np.isfinite(phases)]
    if phases.size == 0:
        return Margins(lower, upper, math.inf, math.inf, math.nan)
    lag = np.mod(phases, 360.0)  # the phase lag that brings each crossover onto -1
    delays = np.radians(lag) / crossovers
    k = int(np.argmin(delays))
    return Margins(lower, upper, float(np.min(np.abs(phases))), float(delays[k]), float(crossovers[k]))


@dataclass(frozen=True)
class GainSchedule:
    """LQG designs on a grid of reduced speeds and inverse heights (``1/H``; 0 is free air).

    Between grid points the designs are blended bilinearly in ``(V, 1/H)`` by their *outputs*
    (each neighbouring design keeps its own estimate; the command is the weighted sum of theirs).
    Identified models have no common state basis, so their gains cannot be blended entry by
    entry; blending the outputs interpolates the gains' action instead. ``designs[i][j]`` belongs
    to ``speeds[i]``, ``inverse_heights[j]``.
    """

    speeds: tuple[float, ...]
    inverse_heights: tuple[float, ...]
    designs: tuple[tuple[LQGDesign, ...], ...]

    def __post_init__(self) -> None:
        for name in ("speeds", "inverse_heights"):
            grid = getattr(self, name)
            if len(grid) < 2 or any(b <= a for a, b in zip(grid, grid[1:])):
                raise ValueError(f"GainSchedule.{name} must be at least two increasing values, got {grid!r}")
        if len(self.designs) != len(self.speeds) or any(len(row) != len(self.inverse_heights) for row in self.designs):
            raise ValueError("GainSchedule.designs must hold one design per (speed, inverse height)")

    def weights(self, reduced_speed: float, height: float | None) -> dict[tuple[int, int], float]:
        """Bilinear weights of the grid points around an operating point (clamped to the grid)."""
        g = 0.0 if height is None else 1.0 / height
        row = self.weight_matrix(np.array([reduced_speed]), np.array([g]))[0].reshape(len(self.speeds), -1)
        return {(int(i), int(j)): float(row[i, j]) for i, j in zip(*np.nonzero(row > 0))}

    def weight_matrix(self, reduced_speeds: np.ndarray, inverse_heights: np.ndarray) -> np.ndarray:
        """``(n, designs)`` bilinear weights of ``n`` operating points (``(n,)`` speeds and inverse
        heights, 0 in free air; clamped to the grid), designs in the order of ``designs``, speed
        by speed."""
        (i, u), (j, w) = _bracket(self.speeds, reduced_speeds), _bracket(self.inverse_heights, inverse_heights)
        n, columns = len(i), len(self.inverse_heights)
        weights = np.zeros((n, len(self.speeds) * columns))
        rows = np.arange(n)
        for di, dj, share in ((0, 0, (1 - u) * (1 - w)), (1, 0, u * (1 - w)), (0, 1, (1 - u) * w), (1, 1, u * w)):
            weights[rows, (i + di) * columns + j + dj] += share
        return weights


def _bracket(grid: tuple[float, ...], values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the grid interval holding each value (clamped) and the fraction across it."""
    grid_array = np.asarray(grid)
    values = np.clip(np.asarray(values, dtype=float), grid_array[0], grid_array[-1])
    i = np.minimum(np.searchsorted(grid_array, values, side="right") - 1, len(grid) - 2)
    return i, (values - grid_array[i]) / (grid_array[i + 1] - grid_array[i])


# The schedule's grid: the realistic tier's envelope (V in [1.9, 2.4]) in steps of 0.1, and
# heights free air, 1, 0.5 and 0.25 chords: even steps in 1/H, the variable the ground effect
# scales with (its image is 2H away).
SCHEDULE_SPEEDS = (1.9, 2.0, 2.1, 2.2, 2.3, 2.4)
SCHEDULE_HEIGHTS = (None, 1.0, 0.5, 0.25)


def build_schedule(
    actuator: Actuator | None = None,
    sensors: Sensors | None = None,
    measured: tuple[str, ...] = OUTPUTS,
    speeds: tuple[float, ...] = SCHEDULE_SPEEDS,
    heights: tuple[float | None, ...] = SCHEDULE_HEIGHTS,
    weights: LQGWeights | None = None,
    length: int = 1000,
    n_jobs: int = 1,
    turbulence: Turbulence | None = None,
    models: ModelGrid | None = None,
) -> GainSchedule:
    """Identify a model at every grid point (:func:`agents.linear_model.identify_grid`, on
    ``n_jobs`` joblib workers) and design the LQG there with the actuator and sensors in the
    loop; with ``turbulence``, gust-aware designs on models with the gust channel. ``models``:
    that grid when already identified (its speeds, heights, length and gust channel must be
    these)."""
    inverse = [0.0 if h is None else 1.0 / h for h in heights]
    if sorted(inverse) != inverse or len(set(inverse)) != len(inverse):
        raise ValueError(f"build_schedule: heights must go from the highest (None: free air) down, got {heights!r}")
    gust = turbulence is not None
    wanted = (tuple(speeds), tuple(heights), length, gust)
    if models is None:
        models = identify_grid(*wanted, n_jobs=n_jobs)
    elif (models.speeds, models.heights, models.length, models.gust) != wanted:
        raise ValueError(
            f"build_schedule: the models given are identified at speeds {models.speeds}, heights {models.heights}, "
            f"length {models.length}, gust channel {models.gust}; this schedule needs {wanted}"
        )
    rows = tuple(
        tuple(design_lqg(model, actuator, sensors, measured, weights, turbulence) for model in row)
        for row in models.models
    )
    return GainSchedule(tuple(speeds), tuple(inverse), rows)
