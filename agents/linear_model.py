"""A linear model of the plate plus its aerodynamics near the ground, identified from the UVLM.

The model is realised from the response to a small control-moment pulse by the Eigensystem
Realization Algorithm (Juang & Pappa 1985): ``x_{k+1} = A x_k + B u_k``, ``y_k = C x_k`` with
``y`` the environment's observation (scaled h, h', theta, theta') and ``u`` the action, one
environment step per sample. Its states beyond the four structural ones are the aerodynamic lags
of the wake, which the environment does not show; an observer estimates them.

With ``gust=True`` the model also has the gust's channel, realised jointly from the response to a
short gust pulse: ``x_{k+1} = A x_k + B u_k + gust_input w_k`` with ``w`` the free-air gust angle
``w_g / U`` at :data:`GUST_PREVIEW` chords ahead of the leading edge (a frozen gust reaches the
plate later, so the channel is causal).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from flutter_env import Flow, InitialState, Plate, Simulation
from flutter_env.aero.gusts import AHEAD
from flutter_env.envs.observer import OBSERVATION_SCALES
from flutter_env.params import OneMinusCosineGust

__all__ = [
    "LinearModel", "ModelGrid", "identify", "identify_grid", "OUTPUTS", "GUST_PREVIEW", "GUST_PULSE", "GUST_ORDER",
]  # fmt: skip

OUTPUTS = ("h", "h_rate", "theta", "theta_rate")  # the model's outputs, in the env's observation order
_STATE_SCALES = np.array([OBSERVATION_SCALES[k] for k in OUTPUTS])
# Where the gust channel reads the gust, in chords ahead of the leading edge. Near the ground the
# field that keeps the ground impermeable reaches ahead of a gust's front, so the plate moves
# before the front arrives; the gust tables reach this far ahead (flutter_env.aero.gusts.AHEAD).
GUST_PREVIEW = AHEAD
# The identifying gust: a 1 - cos pulse of this gradient length (chords), half a chord long, short
# against the turbulence's shortest synthesised wavelength (a chord), so that its response per
# unit area stands for the impulse response. A sharp-edged gust would not do near the ground: its
# field is cut off at the tables' reach ahead of the front, where its slowly decaying tail is not
# yet small.
GUST_PULSE = 0.25
# States of a model with the gust channel: the gust's convection over the preview and the chord
# needs more than the moment's 8; more states predict another gust's response no better
# (tests/test_gust_lqg.py checks this many).
GUST_ORDER = 16


@dataclass(frozen=True)
class LinearModel:
    """Discrete-time state-space model, one environment step per sample: ``A`` (n, n), ``B``
    (n, 1) per unit action, ``C`` (4, n) to the scaled outputs; ``gust_input`` (n, 1) per unit
    gust angle at :data:`GUST_PREVIEW` chords ahead of the leading edge, or ``None`` (no gust
    channel identified)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    reduced_speed: float
    height: float | None
    n_elements: int
    gust_input: np.ndarray | None = None

    @property
    def growth_rate(self) -> float:
        """Growth rate per semichord of the least-damped mode."""
        return float(np.log(np.max(np.abs(np.linalg.eigvals(self.A)))) / (2.0 / self.n_elements))


def identify(
    reduced_speed: float,
    height: float | None,
    plate: Plate | None = None,
    n_elements: int = 20,
    max_control_moment: float = 0.1,
    order: int | None = None,
    length: int = 1600,
    pulse: float = 1e-3,
    gust: bool = False,
) -> LinearModel:
    """Realise a linear model at one operating point from the UVLM's pulse response.

    Parameters
    ----------
    order : int, optional
        Number of states kept (4 structural + the aerodynamic lags); default 8, or
        :data:`GUST_ORDER` with the gust channel.
    length : int
        Steps of pulse response recorded (the Hankel matrices use half of it each way); with the
        gust channel, :data:`GUST_PREVIEW` chords' worth of steps more, the gust's way to the plate.
    pulse : float
        Action (fraction of ``max_control_moment``) applied during the first step, and the gust
        pulse's peak angle: small, so the response is linear.
    gust : bool
        Identify the gust's channel too (``LinearModel.gust_input``), jointly with the moment's.
    """
    order = order or (GUST_ORDER if gust else 8)
    flow = Flow(reduced_speed=reduced_speed, height=height, n_elements=n_elements, initial=InitialState(theta=0.0))
    preview = int(round(GUST_PREVIEW * n_elements)) if gust else 0  # a chord is n_elements steps
    steps = length + preview
    moment = _response(Simulation(plate, flow), steps, pulse * max_control_moment) / pulse
    if not gust:
        a, b, c = _realise(moment[:, :, None], order)
        return LinearModel(a, b, c, reduced_speed, height, n_elements)
    # the pulse's front passes the reference point at step 0 and its centre a gradient length later;
    # its area (the gradient length, in steps) turns its response into the impulse response's
    centre = int(round(GUST_PULSE * n_elements))
    shape = OneMinusCosineGust(angle=pulse, gradient_length=GUST_PULSE, start=2.0 * GUST_PREVIEW)
    gust_response = _response(Simulation(plate, replace(flow, gust=shape)), steps + centre, 0.0)
    impulse = gust_response[centre:] / (pulse * GUST_PULSE * n_elements)
    a, b, c = _realise(np.stack([moment, impulse], axis=2), order)
    return LinearModel(a, b[:, :1], c, reduced_speed, height, n_elements, gust_input=b[:, 1:])


@dataclass(frozen=True)
class ModelGrid:
    """Models identified over a grid of operating points: ``models[i][j]`` at ``speeds[i]`` and
    ``heights[j]`` (``None``: free air), each from ``length`` steps of pulse response, with the
    gust channel or without. Designs that differ only in their weights share one grid, for the
    identification is what takes the time."""

    speeds: tuple[float, ...]
    heights: tuple[float | None, ...]
    length: int
    gust: bool
    models: tuple[tuple[LinearModel, ...], ...]

    def __post_init__(self) -> None:
        if len(self.models) != len(self.speeds) or any(len(row) != len(self.heights) for row in self.models):
            raise ValueError("ModelGrid.models must hold one model per (speed, height)")


def identify_grid(
    speeds: tuple[float, ...],
    heights: tuple[float | None, ...],
    length: int = 1000,
    gust: bool = False,
    n_jobs: int = 1,
) -> ModelGrid:
    """:func:`identify` at every ``(speed, height)`` of the grid, on ``n_jobs`` joblib workers."""
    from joblib import Parallel, delayed

    flat = Parallel(n_jobs=n_jobs)(delayed(identify)(v, h, length=length, gust=gust) for v in speeds for h in heights)
    rows = tuple(tuple(flat[i * len(heights) : (i + 1) * len(heights)]) for i in range(len(speeds)))
    return ModelGrid(tuple(speeds), tuple(heights), length, gust, rows)


def _response(sim: Simulation, steps: int, first_moment: float) -> np.ndarray:
    """``(steps, 4)`` scaled outputs after each step, the moment applied in the first step only."""
    outputs = []
    for k in range(steps):
        sim.step(first_moment if k == 0 else 0.0)
        outputs.append(np.array(sim.state) / _STATE_SCALES)
    return np.array(outputs)


def _realise(markov: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ERA on ``(length, outputs, inputs)`` Markov parameters (``markov[k]``: the outputs after
    step ``k`` per unit input at step 0): ``A`` (order, order), ``B`` (order, inputs), ``C``
    (outputs, order)."""
    length, p, inputs = markov.shape
    m = length // 2 - 1
    lags = np.add.outer(np.arange(m), np.arange(m))  # block (i, j) of the Hankel matrix is Y_{i+j}
    h0 = markov[lags].transpose(0, 2, 1, 3).reshape(m * p, m * inputs)
    h1 = markov[lags + 1].transpose(0, 2, 1, 3).reshape(m * p, m * inputs)
    u, s, vt = np.linalg.svd(h0, full_matrices=False)
    u, s, vt = u[:, :order], s[:order], vt[:order]
    root = np.sqrt(s)
    a = (u / root).T @ h1 @ (vt.T / root)
    b = (root[:, None] * vt)[:, :inputs]
    c = (u * root)[:p]
    return a, b, c
