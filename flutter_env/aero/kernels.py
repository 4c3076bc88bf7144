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

from flutter_env.arrays import copy_into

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
    points anywhere (field plots, the moving wake's own velocities) rather than near one expansion
    centre. A point on a dipole gets nothing from it (as in :func:`induced_velocity`), so a set of
    merged elements may be passed as its own targets. In real arithmetic, with the loop over points
    branch-free: it vectorises.
    """
    for j in range(xe.shape[0]):
        dx, dz = dipole_x[j] / _TWO_PI, dipole_z[j] / _TWO_PI
        if dx == 0.0 and dz == 0.0:
            continue
        xj, zj = xe[j], ze[j]
        if ground:  # dipole and image (-conj(D) at the mirror point) in one pass
            for i in range(x.shape[0]):
                a = x[i] - xj
                b = z[i] - zj
                bi = z[i] + zj
                aa = a * a
                r2 = aa + b * b
                r2i = aa + bi * bi
                k = 1.0 / r2 if r2 > 0.0 else 0.0
                ki = 1.0 / r2i if r2i > 0.0 else 0.0
                inv = k * k
                invi = ki * ki
                re = (aa - b * b) * inv
                im = -2.0 * a * b * inv
                rei = (aa - bi * bi) * invi
                imi = -2.0 * a * bi * invi
                u[i] += (-dz * re - dx * im) + (-dz * rei + dx * imi)
                w[i] -= (dx * re - dz * im) + (-dx * rei - dz * imi)
        else:
            for i in range(x.shape[0]):
                # i D / q^2 = i D conj(q)^2 / |q|^4 with q = (a, b) the point relative to the dipole
                a = x[i] - xj
                b = z[i] - zj
                r2 = a * a + b * b
                k = 1.0 / r2 if r2 > 0.0 else 0.0
                inv = k * k  # squared after the division: the loop then vectorises (measured)
                re = (a * a - b * b) * inv
                im = -2.0 * a * b * inv
                u[i] += -dz * re - dx * im
                w[i] -= dx * re - dz * im


@njit(cache=True)
def far_field_scratch_shape(order: int) -> tuple[int, int]:
    """Shape of :func:`far_field_coefficients`' scratch: 7 rows of per-element values, then the
    real and the imaginary parts of ``order`` partial sums, each row a block of element-images."""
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
    every element and image: with ``q = 1 / (z_e - z0)``,
    ``c_k = i/(2 pi) [(k + 1) D q^(k+2) - Gamma q^(k+1)]``.

    The elements (and images) go through in blocks, in real arithmetic: each power is formed
    across a block and added to one partial sum per slot of the block, loops without a dependence
    from one element to the next (they vectorise); the slots are summed at the end. ``scratch``
    (shape ``far_field_scratch_shape(order)``) holds the block and the partial sums, so that the
    time loop allocates nothing; without it one is allocated.
    """
    order = coefficients.shape[0]
    if scratch is None:
        scratch = np.empty(far_field_scratch_shape(order))
    block = scratch.shape[1]
    # per element-image of a block: q, the power reached, Gamma and D
    q_r, q_i, pow_r, pow_i, g_b, d_r, d_i = scratch[:7]
    sum_r, sum_i = scratch[7 : 7 + order], scratch[7 + order : 7 + 2 * order]
    sum_r[:] = 0.0
    sum_i[:] = 0.0
    per_element = 2 if ground else 1
    for first in range(start, stop, block // per_element):
        m = 0
        for j in range(first, min(stop, first + block // per_element)):
            for image in range(per_element):  # the image: -Gamma at the mirror point, with -conj(D)
                a = xv[j] - x0
                b = (-zv[j] if image else zv[j]) - z0
                k = 1.0 / (a * a + b * b)
                q_r[m] = a * k
                q_i[m] = -b * k
                g_b[m] = -gamma[j] if image else gamma[j]
                d_r[m] = -dipole_x[j] if image else dipole_x[j]
                d_i[m] = dipole_z[j]
                m += 1
        copy_into(pow_r[:m], q_r)
        copy_into(pow_i[:m], q_i)
        for k in range(order):
            kk = float(k + 1)
            partial_r = sum_r[k]
            partial_i = sum_i[k]
            for e in range(m):
                pr, pi = pow_r[e], pow_i[e]
                following_r = pr * q_r[e] - pi * q_i[e]
                following_i = pr * q_i[e] + pi * q_r[e]
                partial_r[e] += kk * (d_r[e] * following_r - d_i[e] * following_i) - g_b[e] * pr
                partial_i[e] += kk * (d_r[e] * following_i + d_i[e] * following_r) - g_b[e] * pi
                pow_r[e], pow_i[e] = following_r, following_i
    for k in range(order):
        total_r = 0.0
        total_i = 0.0
        for e in range(block):
            total_r += sum_r[k, e]
            total_i += sum_i[k, e]
        coefficients[k] = complex(-total_i, total_r) / _TWO_PI  # times i / (2 pi)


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
