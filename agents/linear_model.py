"""A linear model of the plate plus its aerodynamics near the ground, identified from the UVLM.

The model is realised from the response to a small control-moment pulse by the Eigensystem
Realization Algorithm (Juang & Pappa 1985): ``x_{k+1} = A x_k + B u_k``, ``y_k = C x_k`` with
``y`` the environment's observation (scaled h, h', theta, theta') and ``u`` the action, one
environment step per sample. Its states beyond the four structural ones are the aerodynamic lags
of the wake, which the environment does not show; an observer estimates them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flutter_env import Flow, InitialState, Plate, Simulation
from flutter_env.envs.observer import OBSERVATION_SCALES

__all__ = ["LinearModel", "identify", "OUTPUTS"]

OUTPUTS = ("h", "h_rate", "theta", "theta_rate")  # the model's outputs, in the env's observation order
_STATE_SCALES = np.array([OBSERVATION_SCALES[k] for k in OUTPUTS])


@dataclass(frozen=True)
class LinearModel:
    """Discrete-time state-space model, one environment step per sample."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    reduced_speed: float
    height: float | None
    n_elements: int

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
    order: int = 8,
    length: int = 1600,
    pulse: float = 1e-3,
) -> LinearModel:
    """Realise a linear model at one operating point from the UVLM's pulse response.

    Parameters
    ----------
    order : int
        Number of states kept (4 structural + the aerodynamic lags).
    length : int
        Steps of pulse response recorded (the Hankel matrices use half of it each way).
    pulse : float
        Action (fraction of ``max_control_moment``) applied during the first step: small, so the
        response is linear.
    """
    sim = Simulation(
        plate, Flow(reduced_speed=reduced_speed, height=height, n_elements=n_elements, initial=InitialState(theta=0.0))
    )
    outputs = []
    for k in range(length):
        sim.step(pulse * max_control_moment if k == 0 else 0.0)
        outputs.append(np.array(sim.state) / _STATE_SCALES)
    markov = np.array(outputs) / pulse  # y_{k+1} per unit action at step k: Y_1, Y_2, ...
    p, m = markov.shape[1], length // 2 - 1
    lags = np.add.outer(np.arange(m), np.arange(m))  # block (i, j) of the Hankel matrix is Y_{i+j}
    h0 = markov[lags].transpose(0, 2, 1).reshape(m * p, m)
    h1 = markov[lags + 1].transpose(0, 2, 1).reshape(m * p, m)
    u, s, vt = np.linalg.svd(h0, full_matrices=False)
    u, s, vt = u[:, :order], s[:order], vt[:order]
    root = np.sqrt(s)
    a = (u / root).T @ h1 @ (vt.T / root)
    b = (root[:, None] * vt)[:, :1]
    c = (u * root)[:p]
    return LinearModel(a, b, c, reduced_speed, height, n_elements)
