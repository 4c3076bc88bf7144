"""Plunge-pitch equations of motion of the plate, Eqs. (1)-(2), in the paper's units.

With length ``l = c/N``, time ``l/U`` and ``' = d/dt``::

    h'' + (N/2) x0 (theta'' cos(theta) - theta'^2 sin(theta)) + (4 sigma^2/(N^2 V^2)) h = -(2/(pi mu N)) C_n cos(theta)
    r^2 theta'' + (2/N) x0 cos(theta) h'' + (4 r^2/(N^2 V^2)) theta = (8/(pi mu N^2)) (C_m + C_control)

(h in units of l, positive down; the derivation from Eqs. (1)-(2) is in ``NOTES.md``). Cubic
springs and viscous damping enter the restoring terms. The state is ``y = (h, h', theta, theta')``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from flutter_env.params import Plate

__all__ = [
    "Structure",
    "structural_coefficients",
    "structural_rhs",
    "control_influence",
    "mass_stiffness",
    "natural_frequencies",
    "mechanical_energy",
]


class Structure(NamedTuple):
    """Dimensionless coefficients of the equations above, for :func:`structural_rhs`."""

    n_elements: float  # N_el as a float
    r2: float  # squared radius of gyration (semichords^2)
    x0: float  # centre-of-mass offset (semichords)
    plunge_stiffness: float  # 4 sigma^2 / (N V)^2
    pitch_stiffness: float  # 4 r^2 / (N V)^2
    plunge_cubic: float  # cubic coefficient with h in element lengths
    pitch_cubic: float
    plunge_damping: float  # 4 zeta_h sigma / (N V)
    pitch_damping: float  # 4 zeta_theta r^2 / (N V)
    force_factor: float  # 2 / (pi mu N): C_n -> plunge acceleration
    moment_factor: float  # 8 / (pi mu N^2): C_m -> pitch acceleration
    nonlinear: bool  # keep cos(theta), sin(theta)


def structural_coefficients(plate: Plate, reduced_speed: float, n_elements: int, nonlinear: bool) -> Structure:
    """The coefficients of the equations of motion of ``plate`` at ``reduced_speed``."""
    n, v = float(n_elements), reduced_speed
    return Structure(
        n_elements=n,
        r2=plate.r2,
        x0=plate.x0,
        plunge_stiffness=4.0 * plate.sigma**2 / (n * n * v * v),
        pitch_stiffness=4.0 * plate.r2 / (n * n * v * v),
        plunge_cubic=plate.plunge_cubic / (n / 2.0) ** 2,  # cubic term with h in semichords
        pitch_cubic=plate.pitch_cubic,
        plunge_damping=4.0 * plate.plunge_damping * plate.sigma / (n * v),
        pitch_damping=4.0 * plate.pitch_damping * plate.r2 / (n * v),
        force_factor=2.0 / (math.pi * plate.mu * n),
        moment_factor=8.0 / (math.pi * plate.mu * n * n),
        nonlinear=bool(nonlinear),
    )


@njit(cache=True, inline="always")
def structural_rhs(y: np.ndarray, cn: float, cm: float, control: float, k: Structure, out: np.ndarray) -> None:
    """``out = y'`` for the state ``y = (h, h', theta, theta')`` under loads ``C_n``, ``C_m``.

    ``control`` is a moment coefficient about the elastic axis added to ``C_m``.
    """
    h, hd, th, thd = y[0], y[1], y[2], y[3]
    if k.nonlinear:
        c, s = math.cos(th), math.sin(th)
    else:
        c, s = 1.0, 0.0
    half_n = 0.5 * k.n_elements
    x0, r2 = k.x0, k.r2
    r1 = (
        -k.force_factor * cn * c
        + half_n * x0 * s * thd * thd
        - k.plunge_stiffness * h * (1.0 + k.plunge_cubic * h * h)
        - k.plunge_damping * hd
    )
    r2_ = (
        k.moment_factor * (cm + control)
        - k.pitch_stiffness * th * (1.0 + k.pitch_cubic * th * th)
        - k.pitch_damping * thd
    )
    det = r2 - x0 * x0 * c * c
    out[0] = hd
    out[1] = (r2 * r1 - half_n * x0 * c * r2_) / det
    out[2] = thd
    out[3] = (r2_ - x0 * c * r1 / half_n) / det


@njit(cache=True, inline="always")
def control_influence(y: np.ndarray, k: Structure, out: np.ndarray) -> None:
    """``out = d(y')/d(control)``: the state rate per unit control moment coefficient."""
    c = math.cos(y[2]) if k.nonlinear else 1.0
    x0 = k.x0
    det = k.r2 - x0 * x0 * c * c
    out[0] = 0.0
    out[1] = -0.5 * k.n_elements * x0 * c * k.moment_factor / det
    out[2] = 0.0
    out[3] = k.moment_factor / det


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
