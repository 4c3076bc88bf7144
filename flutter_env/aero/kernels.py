"""Induced-velocity kernels of 2-D point vortices with ground images (numba), and nothing else.

Conventions: circulation positive clockwise (the aeronautical sign, lift = rho U Gamma), X
downstream, Z up, ground on Z = 0. A vortex Gamma at (X, Z) has an image -Gamma at (X, -Z), which
makes Z = 0 a streamline. Every induced velocity is desingularised by a Lamb-Oseen core of radius
``core``: the factor ``1 - exp(-r^2/core^2)`` is exactly 1 (to round-off) beyond six core radii,
so the lattice (spacing >= 0.5) is untouched while close wake vortices stay bounded.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "vortex_velocity",
    "pair_velocity",
    "induced_velocity",
    "self_induced_velocity",
    "far_field_coefficients",
    "far_field_velocity",
]

_TWO_PI = 2.0 * math.pi
# beyond this many core radii squared, 1 - exp(-r2/core2) == 1 in double precision
_CORE_CUTOFF2 = 40.0


@njit(cache=True, inline="always")
def vortex_velocity(x: float, z: float, xv: float, zv: float, gamma: float, core2: float) -> tuple[float, float]:
    """Velocity (u, w) at (x, z) induced by a clockwise vortex ``gamma`` at (xv, zv)."""
    dx = x - xv
    dz = z - zv
    r2 = dx * dx + dz * dz
    if r2 == 0.0:
        return 0.0, 0.0
    k = gamma / (_TWO_PI * r2)
    if r2 < _CORE_CUTOFF2 * core2:
        k *= 1.0 - math.exp(-r2 / core2)
    return k * dz, -k * dx


@njit(cache=True, inline="always")
def pair_velocity(
    x: float, z: float, xv: float, zv: float, gamma: float, core2: float, ground: bool
) -> tuple[float, float]:
    """Vortex plus, with ground, its image."""
    u, w = vortex_velocity(x, z, xv, zv, gamma, core2)
    if ground:
        ui, wi = vortex_velocity(x, z, xv, -zv, -gamma, core2)
        u += ui
        w += wi
    return u, w


@njit(cache=True)
def induced_velocity(
    x: np.ndarray,
    z: np.ndarray,
    xv: np.ndarray,
    zv: np.ndarray,
    gamma: np.ndarray,
    n_vortices: int,
    core: float,
    ground: bool,
    u: np.ndarray,
    w: np.ndarray,
) -> None:
    """Add to (u, w) at the points (x, z) the velocity of the first ``n_vortices`` vortices and images."""
    core2 = core * core
    for i in range(x.shape[0]):
        ui = 0.0
        wi = 0.0
        for j in range(n_vortices):
            du, dw = pair_velocity(x[i], z[i], xv[j], zv[j], gamma[j], core2, ground)
            ui += du
            wi += dw
        u[i] += ui
        w[i] += wi


@njit(cache=True)
def self_induced_velocity(
    xv: np.ndarray,
    zv: np.ndarray,
    gamma: np.ndarray,
    n_vortices: int,
    core: float,
    ground: bool,
    u: np.ndarray,
    w: np.ndarray,
) -> None:
    """Add to (u, w) the mutual velocities of a set of vortices (each pair visited once) and images."""
    core2 = core * core
    for i in range(n_vortices):
        if ground:  # a vortex feels its own image
            du, dw = vortex_velocity(xv[i], zv[i], xv[i], -zv[i], -gamma[i], core2)
            u[i] += du
            w[i] += dw
        for j in range(i + 1, n_vortices):
            dx = xv[i] - xv[j]
            dz = zv[i] - zv[j]
            r2 = dx * dx + dz * dz
            if r2 > 0.0:
                k = 1.0 / (_TWO_PI * r2)
                if r2 < _CORE_CUTOFF2 * core2:
                    k *= 1.0 - math.exp(-r2 / core2)
                # antisymmetric kernel: i feels j, j feels i with the opposite geometry
                u[i] += gamma[j] * k * dz
                w[i] -= gamma[j] * k * dx
                u[j] -= gamma[i] * k * dz
                w[j] += gamma[i] * k * dx
            if ground:
                du, dw = vortex_velocity(xv[i], zv[i], xv[j], -zv[j], -gamma[j], core2)
                u[i] += du
                w[i] += dw
                du, dw = vortex_velocity(xv[j], zv[j], xv[i], -zv[i], -gamma[i], core2)
                u[j] += du
                w[j] += dw


@njit(cache=True)
def far_field_coefficients(
    xv: np.ndarray,
    zv: np.ndarray,
    gamma: np.ndarray,
    dipole_x: np.ndarray,
    dipole_z: np.ndarray,
    start: int,
    stop: int,
    x0: float,
    z0: float,
    ground: bool,
    coefficients: np.ndarray,
) -> None:
    """Taylor coefficients about z0 of the complex velocity ``u - i w`` of elements ``start:stop``.

    Each element is a vortex ``gamma`` at (xv, zv) with a dipole moment
    ``D = sum_j Gamma_j (z_j - z_element)`` (zero for a single vortex): a group of vortices
    represented to second order. Its velocity is ``u - i w = i/(2 pi) [Gamma/(z - z_e) + D/(z - z_e)^2]``
    (clockwise positive), and the series ``sum_k c_k (z - z0)^k`` holds for points closer to z0 than
    every element and image.
    """
    order = coefficients.shape[0]
    centre = complex(x0, z0)
    for k in range(order):
        coefficients[k] = 0.0
    scale = 1j / _TWO_PI
    for j in range(start, stop):
        g = gamma[j]
        d = complex(dipole_x[j], dipole_z[j])
        inv = 1.0 / (complex(xv[j], zv[j]) - centre)
        power = inv  # inv^(k+1)
        for k in range(order):
            coefficients[k] += scale * (-g * power + d * (k + 1) * power * inv)
            power *= inv
        if ground:  # image: -Gamma at the mirror point, dipole conj(D) reversed
            inv = 1.0 / (complex(xv[j], -zv[j]) - centre)
            power = inv
            dc = d.conjugate()
            for k in range(order):
                coefficients[k] += scale * (g * power - dc * (k + 1) * power * inv)
                power *= inv


@njit(cache=True)
def far_field_velocity(
    x: np.ndarray, z: np.ndarray, x0: float, z0: float, coefficients: np.ndarray, u: np.ndarray, w: np.ndarray
) -> None:
    """Add to (u, w) at (x, z) the velocity of a far field given by :func:`far_field_coefficients`."""
    order = coefficients.shape[0]
    for i in range(x.shape[0]):
        dz = complex(x[i] - x0, z[i] - z0)
        value = coefficients[order - 1]
        for k in range(order - 2, -1, -1):
            value = value * dz + coefficients[k]
        u[i] += value.real
        w[i] -= value.imag
