"""Plunge-pitch equations of motion of the plate, Eqs. (1)-(2), in the paper's units.

With length ``l = c/N``, time ``l/U`` and ``' = d/dt``::

    h'' + (N/2) x0 (theta'' cos(theta) - theta'^2 sin(theta)) + (4 sigma^2/(N^2 V^2)) h = -(2/(pi mu N)) C_n cos(theta)
    r^2 theta'' + (2/N) x0 cos(theta) h'' + (4 r^2/(N^2 V^2)) theta = (8/(pi mu N^2)) (C_m + C_control)

(h in units of l, positive down; the derivation from Eqs. (1)-(2) is in ``NOTES.md``). Cubic
springs and viscous damping enter the restoring terms. The state is ``y = (h, h', theta, theta')``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flutter_env.params import Plate

__all__ = ["structural_coefficients", "structural_rhs", "control_influence", "mass_stiffness", "natural_frequencies", "mechanical_energy"]

# indices into the coefficient array
_N, _R2, _X0, _KH, _KT, _BH, _BT, _CH, _CT, _FN, _FM, _NONLIN = range(12)


def structural_coefficients(plate: Plate, reduced_speed: float, n_elements: int, nonlinear: bool) -> np.ndarray:
    """Pack the dimensionless coefficients of the equations of motion for :func:`structural_rhs`."""
    n, v = float(n_elements), reduced_speed
    return np.array(
        [
            n,
            plate.r2,
            plate.x0,
            4.0 * plate.sigma**2 / (n * n * v * v),
            4.0 * plate.r2 / (n * n * v * v),
            plate.plunge_cubic / (n / 2.0) ** 2,  # cubic term with h in semichords
            plate.pitch_cubic,
            4.0 * plate.plunge_damping * plate.sigma / (n * v),
            4.0 * plate.pitch_damping * plate.r2 / (n * v),
            2.0 / (math.pi * plate.mu * n),
            8.0 / (math.pi * plate.mu * n * n),
            1.0 if nonlinear else 0.0,
        ]
    )


@njit(cache=True)
def structural_rhs(y: np.ndarray, cn: float, cm: float, control: float, k: np.ndarray, out: np.ndarray) -> None:
    """``out = y'`` for the state ``y = (h, h', theta, theta')`` under loads ``C_n``, ``C_m``.

    ``control`` is a moment coefficient about the elastic axis added to ``C_m``.
    """
    h, hd, th, thd = y[0], y[1], y[2], y[3]
    if k[_NONLIN] != 0.0:
        c, s = math.cos(th), math.sin(th)
    else:
        c, s = 1.0, 0.0
    half_n = 0.5 * k[_N]
    x0, r2 = k[_X0], k[_R2]
    r1 = -k[_FN] * cn * c + half_n * x0 * s * thd * thd - k[_KH] * h * (1.0 + k[_BH] * h * h) - k[_CH] * hd
    r2_ = k[_FM] * (cm + control) - k[_KT] * th * (1.0 + k[_BT] * th * th) - k[_CT] * thd
    det = r2 - x0 * x0 * c * c
    out[0] = hd
    out[1] = (r2 * r1 - half_n * x0 * c * r2_) / det
    out[2] = thd
    out[3] = (r2_ - x0 * c * r1 / half_n) / det


@njit(cache=True)
def control_influence(y: np.ndarray, k: np.ndarray, out: np.ndarray) -> None:
    """``out = d(y')/d(control)``: the state rate per unit control moment coefficient."""
    c = math.cos(y[2]) if k[_NONLIN] != 0.0 else 1.0
    x0 = k[_X0]
    det = k[_R2] - x0 * x0 * c * c
    out[0] = 0.0
    out[1] = -0.5 * k[_N] * x0 * c * k[_FM] / det
    out[2] = 0.0
    out[3] = k[_FM] / det


def mass_stiffness(plate: Plate) -> tuple[np.ndarray, np.ndarray]:
    """Linear mass and stiffness matrices for ``(h/b, theta)`` in units of ``m`` and ``m omega_theta^2``."""
    mass = np.array([[1.0, plate.x0], [plate.x0, plate.r2]])
    stiffness = np.diag([plate.sigma**2, plate.r2])
    return mass, stiffness


def natural_frequencies(plate: Plate) -> np.ndarray:
    """Coupled natural frequencies in vacuo, as fractions of ``omega_theta`` (ascending)."""
    from scipy.linalg import eigh

    mass, stiffness = mass_stiffness(plate)
    return np.sqrt(eigh(stiffness, mass, eigvals_only=True))


def mechanical_energy(motion, plate: Plate, reduced_speed: float) -> np.ndarray:
    """Kinetic plus spring energy per ``m U^2`` of a motion in user units.

    ``motion`` has arrays ``h`` (chords), ``h_rate``, ``theta``, ``theta_rate`` (per semichord of
    travel), e.g. a :class:`~flutter_env.simulation.History`. In semichords ``h_b = 2 h``::

        T = h_b'^2 / 2 + x0 h_b' theta' cos(theta) + r^2 theta'^2 / 2
        U = (sigma/V)^2 h_b^2 (1 + plunge_cubic h_b^2 / 2) / 2 + (r/V)^2 theta^2 (1 + pitch_cubic theta^2 / 2) / 2
    """
    hb, hbd = 2.0 * np.asarray(motion.h), 2.0 * np.asarray(motion.h_rate)
    th, thd = np.asarray(motion.theta), np.asarray(motion.theta_rate)
    v2 = reduced_speed**2
    kinetic = 0.5 * hbd**2 + plate.x0 * hbd * thd * np.cos(th) + 0.5 * plate.r2 * thd**2
    springs = 0.5 * plate.sigma**2 / v2 * hb**2 * (1.0 + 0.5 * plate.plunge_cubic * hb**2)
    springs += 0.5 * plate.r2 / v2 * th**2 * (1.0 + 0.5 * plate.pitch_cubic * th**2)
    return kinetic + springs
