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
    "normal_influence",
    "dipole_velocity",
    "far_field_coefficients",
    "far_field_scratch_shape",
    "far_field_velocity",
]

_TWO_PI = 2.0 * math.pi
# beyond this many core radii squared, 1 - exp(-r2/core2) == 1 in double precision
_CORE_CUTOFF2 = 40.0
# element-images whose far-field terms are formed together: a few SIMD widths, in a scratch
# block that stays in the first-level cache (2 x 16 powers x 32 x 8 bytes)
_FAR_BLOCK = 32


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
    close: np.ndarray | None = None,
) -> None:
    """Add to (u, w) at the points (x, z) the velocity of the first ``n_vortices`` vortices and images.

    A point that coincides with a vortex gets nothing from it, so a set of vortices may be passed
    as its own targets. The loop over points is branch-free (it vectorises); points that come
    within the core cutoff of any vortex or image are then corrected with the cored kernel (a
    point on a vortex is not flagged for it: the plate's and the wake's own vortices are targets).
    ``close`` (bool, at least as long as ``x``) is scratch for those flags, so that the time loop
    allocates nothing; without it one is allocated.
    """
    core2 = core * core
    cut2 = _CORE_CUTOFF2 * core2
    n_points = x.shape[0]
    if close is None:
        close = np.zeros(n_points, dtype=np.bool_)
    else:
        close = close[:n_points]
        close[:] = False
    for j in range(n_vortices):
        xj, zj = xv[j], zv[j]
        gk = gamma[j] / _TWO_PI
        if ground:  # vortex and image in one pass, added in that order at every point
            for i in range(n_points):
                dx = x[i] - xj
                dz = z[i] - zj
                dzi = z[i] + zj
                r2 = dx * dx + dz * dz
                r2i = dx * dx + dzi * dzi
                k = gk / r2 if r2 > 0.0 else 0.0
                ki = -gk / r2i if r2i > 0.0 else 0.0
                u[i] += k * dz
                w[i] -= k * dx
                u[i] += ki * dzi
                w[i] -= ki * dx
                close[i] |= ((r2 < cut2) & (r2 > 0.0)) | (r2i < cut2)
        else:
            for i in range(n_points):
                dx = x[i] - xj
                dz = z[i] - zj
                r2 = dx * dx + dz * dz
                k = gk / r2 if r2 > 0.0 else 0.0
                u[i] += k * dz
                w[i] -= k * dx
                close[i] |= (r2 < cut2) & (r2 > 0.0)
    for i in range(n_points):
        if not close[i]:
            continue
        # inside the cutoff the cored kernel is the plain one times (1 - exp(-r2/core2)): subtract the rest
        for j in range(n_vortices):
            for image in range(2 if ground else 1):
                zj = -zv[j] if image else zv[j]
                g = -gamma[j] if image else gamma[j]
                dx = x[i] - xv[j]
                dz = z[i] - zj
                r2 = dx * dx + dz * dz
                if 0.0 < r2 < cut2:
                    k = g / (_TWO_PI * r2) * math.exp(-r2 / core2)
                    u[i] -= k * dz
                    w[i] += k * dx


@njit(cache=True)
def normal_influence(
    x: np.ndarray,
    z: np.ndarray,
    xv: np.ndarray,
    zv: np.ndarray,
    n_vortices: int,
    core: float,
    ground: bool,
    nx: float,
    nz: float,
    matrix: np.ndarray,
) -> None:
    """``matrix[i, j]``: the velocity along ``(nx, nz)`` at point i of a unit vortex j (and image).

    The arithmetic of :func:`induced_velocity` with ``gamma = 1``, column by column, without its
    per-call set-up: the influence matrix is rebuilt at every corrector iterate.
    """
    core2 = core * core
    cut2 = _CORE_CUTOFF2 * core2
    gk = 1.0 / _TWO_PI
    for j in range(n_vortices):
        xj, zj = xv[j], zv[j]
        for i in range(x.shape[0]):
            dx = x[i] - xj
            dz = z[i] - zj
            r2 = dx * dx + dz * dz
            k = gk / r2 if r2 > 0.0 else 0.0
            u = k * dz
            w = -(k * dx)
            near = r2 < cut2
            if ground:
                dzi = z[i] + zj
                r2i = dx * dx + dzi * dzi
                ki = -gk / r2i if r2i > 0.0 else 0.0
                u += ki * dzi
                w -= ki * dx
                near |= r2i < cut2
            if near:
                for image in range(2 if ground else 1):
                    g = -1.0 if image else 1.0
                    dzc = z[i] + zj if image else z[i] - zj
                    r2c = dx * dx + dzc * dzc
                    if 0.0 < r2c < cut2:
                        kc = g / (_TWO_PI * r2c) * math.exp(-r2c / core2)
                        u -= kc * dzc
                        w += kc * dx
            matrix[i, j] = u * nx + w * nz


@njit(cache=True)
def dipole_velocity(
    x: np.ndarray,
    z: np.ndarray,
    xe: np.ndarray,
    ze: np.ndarray,
    dipole_x: np.ndarray,
    dipole_z: np.ndarray,
    ground: bool,
    u: np.ndarray,
    w: np.ndarray,
) -> None:
    """Add to (u, w) at the points (x, z) the velocity of dipoles ``D = dipole_x + i dipole_z`` at
    (xe, ze) and, with ground, of their mirrored images.

    A merged wake group of vortices ``Gamma_j`` at ``z_j`` has ``D = sum_j Gamma_j (z_j - z_e)``
    about its position ``z_e``; its velocity beyond the group's own size is the vortex
    ``sum_j Gamma_j`` at ``z_e`` (see :func:`induced_velocity`) plus
    ``u - i w = i D / (2 pi (z - z_e)^2)``; the image, ``-Gamma`` at the mirror point, carries
    ``-conj(D)``. This is the term of :func:`far_field_coefficients` evaluated directly, for
    points anywhere (field plots) rather than near one expansion centre.
    """
    scale = 1j / _TWO_PI
    for j in range(xe.shape[0]):
        d = complex(dipole_x[j], dipole_z[j])
        if d == 0.0:
            continue
        for i in range(x.shape[0]):
            p = complex(x[i], z[i])
            value = scale * d / (p - complex(xe[j], ze[j])) ** 2
            if ground:
                value -= scale * d.conjugate() / (p - complex(xe[j], -ze[j])) ** 2
            u[i] += value.real
            w[i] -= value.imag


@njit(cache=True)
def far_field_scratch_shape(order: int) -> tuple[int, int]:
    """Shape of :func:`far_field_coefficients`' scratch: 7 rows of per-element values, then the
    real and the imaginary parts of ``order`` terms, each row a block of element-images."""
    return 7 + 2 * order, _FAR_BLOCK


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
    scratch: np.ndarray | None = None,
) -> None:
    """Taylor coefficients about z0 of the complex velocity ``u - i w`` of elements ``start:stop``.

    Each element is a vortex ``gamma`` at (xv, zv) with a dipole moment
    ``D = sum_j Gamma_j (z_j - z_element)`` (zero for a single vortex): a group of vortices
    represented to second order. Its velocity is ``u - i w = i/(2 pi) [Gamma/(z - z_e) + D/(z - z_e)^2]``
    (clockwise positive), and the series ``sum_k c_k (z - z0)^k`` holds for points closer to z0 than
    every element and image.

    The terms of a block of elements (and images) are formed one power at a time across the block,
    a loop without a dependence from one element to the next (it vectorises), in the real
    arithmetic of the complex products; they are then summed element by element, in order.
    ``scratch`` (shape ``far_field_scratch_shape(order)``) holds the block, so that the time loop allocates
    nothing; without it one is allocated.
    """
    order = coefficients.shape[0]
    centre = complex(x0, z0)
    if scratch is None:
        scratch = np.empty(far_field_scratch_shape(order))
    # per element-image of a block: 1/(z_e - z0), the power reached, Gamma, D, and its terms
    inv_r, inv_i, pow_r, pow_i, g_b, d_r, d_i = scratch[:7]
    term_r, term_i = scratch[7 : 7 + order], scratch[7 + order :]
    coefficients[:] = 0.0
    per_element = 2 if ground else 1
    for first in range(start, stop, _FAR_BLOCK // per_element):
        m = 0
        for j in range(first, min(stop, first + _FAR_BLOCK // per_element)):
            g = gamma[j]
            d = complex(dipole_x[j], dipole_z[j])
            for image in range(per_element):
                if image:  # -Gamma at the mirror point, with the mirrored dipole
                    g, d = -g, -d.conjugate()
                    inv = 1.0 / (complex(xv[j], -zv[j]) - centre)
                else:
                    inv = 1.0 / (complex(xv[j], zv[j]) - centre)
                inv_r[m], inv_i[m] = inv.real, inv.imag
                pow_r[m], pow_i[m] = inv.real, inv.imag  # inv^(k+1)
                g_b[m], d_r[m], d_i[m] = g, d.real, d.imag
                m += 1
        for k in range(order):
            kk = float(k + 1)
            for e in range(m):
                pr, pi, ir, ii = pow_r[e], pow_i[e], inv_r[e], inv_i[e]
                following_r = pr * ir - pi * ii
                following_i = pr * ii + pi * ir
                # the products of complex numbers term by term, zero parts included, so that every
                # bit is that of  D (k + 1) following - Gamma power  in complex arithmetic
                gp_r = g_b[e] * pr - 0.0 * pi
                gp_i = g_b[e] * pi + 0.0 * pr
                dk_r = d_r[e] * kk - d_i[e] * 0.0
                dk_i = d_r[e] * 0.0 + d_i[e] * kk
                dipole = d_r[e] != 0.0 or d_i[e] != 0.0
                term_r[k, e] = (dk_r * following_r - dk_i * following_i) - gp_r if dipole else -gp_r
                term_i[k, e] = (dk_r * following_i + dk_i * following_r) - gp_i if dipole else -gp_i
                pow_r[e], pow_i[e] = following_r, following_i
        for e in range(m):
            for k in range(order):
                coefficients[k] += complex(term_r[k, e], term_i[k, e])
    scale = 1j / _TWO_PI
    for k in range(order):
        coefficients[k] = scale * coefficients[k]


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
