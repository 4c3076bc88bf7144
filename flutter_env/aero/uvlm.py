"""2-D unsteady vortex-lattice method of a flat plate with a free wake and ground images.

Everything here is in the paper's units: length ``l = c / N_el`` (one element), time ``l / U``,
velocity ``U``; the time step is 1. The plate has ``N`` elements; on element ``j`` (0-based) the
bound vortex sits at ``s = j + 1/4`` from the leading edge and the control point at ``s = j + 3/4``
(the lumped-vortex rule, which satisfies the Kutta condition at the trailing edge). The vortex shed
in the current step lies in the plane of the plate a quarter element behind the trailing edge, at
``s = N + 1/4``, continuing the lattice; its strength follows from Kelvin's theorem.

Frame: X downstream, Z up, the elastic axis at X = 0 and height ``z_ea`` (``H N - h``), pitch
``theta`` nose up, free stream (1, 0). A point at ``xi`` aft of the elastic axis sits at
``(xi cos theta, z_ea - xi sin theta)``; the plate normal (lift side) is ``(sin theta, cos theta)``.

Loads are the exact integrals over the chord of the unsteady-Bernoulli pressure jump (Eq. 7) of the
lumped vortices, ``Delta C_p = 2 [Q_t gamma + d(Delta phi)/dt]``: the Kutta-Joukowski part
acts at each bound vortex with the tangential velocity relative to the plate there (all vortices
but itself, images, free stream, minus plate motion); the potential jump is the step function
``Delta phi(s) = sum of bound circulations upstream of s``, differenced backward over the step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flutter_env.aero.kernels import (
    far_field_coefficients,
    far_field_velocity,
    induced_velocity,
)

# Rows of the wake array: position, circulation, dipole moment of a merged group, number of
# shed vortices it holds, and the age (steps since shedding) of its youngest member.
X, Z, GAMMA, DIPOLE_X, DIPOLE_Z, WEIGHT, AGE = range(7)
WAKE_ROWS = 7
# Indices into the integer counters and the float configuration array.
N_WAKE, N_FREE_MAX, CAPACITY, N_MERGED, STEP, MAX_AGE = range(6)
CFG_N, CFG_SE, CFG_CORE, CFG_GROUND, CFG_ZREF, CFG_AERO, CFG_COARSENING = range(7)

SHED_OFFSET = 0.25  # shed vortex a quarter element behind the trailing edge
FAR_FIELD_ORDER = 16


def configuration(
    n_elements: int,
    a: float,
    core: float,
    height_chords: float | None,
    aerodynamics: bool = True,
    coarsening: float = 0.0,
) -> np.ndarray:
    """Float configuration shared by the kernels: N, s_ea, core, ground flag, nominal z_ea, air on,
    far-wake coarsening ratio."""
    s_ea = (1.0 + a) * n_elements / 2.0
    ground = height_chords is not None
    z_ref = height_chords * n_elements if ground else 0.0
    return np.array(
        [n_elements, s_ea, core, 1.0 if ground else 0.0, z_ref, 1.0 if aerodynamics else 0.0, coarsening]
    )


@njit(cache=True)
def plate_points(cfg: np.ndarray, z_ea: float, theta: float, s: np.ndarray, x: np.ndarray, z: np.ndarray) -> None:
    """Positions of plate points given by their distances ``s`` from the leading edge."""
    c, sn = math.cos(theta), math.sin(theta)
    for i in range(s.shape[0]):
        xi = s[i] - cfg[CFG_SE]
        x[i] = xi * c
        z[i] = z_ea - xi * sn


@njit(cache=True)
def plate_velocity(
    cfg: np.ndarray, theta: float, h_rate: float, theta_rate: float, s: np.ndarray, u: np.ndarray, w: np.ndarray
) -> None:
    """Velocity of plate points (h positive down, so the elastic axis moves at (0, -h_rate))."""
    c, sn = math.cos(theta), math.sin(theta)
    for i in range(s.shape[0]):
        xi = s[i] - cfg[CFG_SE]
        u[i] = -xi * sn * theta_rate
        w[i] = -h_rate - xi * c * theta_rate


class PlateWork:
    """Preallocated scratch arrays of one plate solve (kept out of the hot loop)."""

    def __init__(self, n: int) -> None:
        self.s_bound = np.arange(n) + 0.25
        self.s_cp = np.arange(n) + 0.75
        self.s_shed = np.array([n + SHED_OFFSET])
        self.matrix = np.zeros((n + 1, n + 1))
        self.rhs = np.zeros(n + 1)
        # rows: x, z of bound vortices + shed vortex; x, z of control points; u, w at both; scratch
        self.points = np.zeros((10, n + 1))


@njit(cache=True)
def solve_dense(matrix: np.ndarray, rhs: np.ndarray, out: np.ndarray) -> None:
    """Solve ``matrix @ out = rhs`` by Gaussian elimination with partial pivoting, in place
    (``matrix`` and ``rhs`` are overwritten; no allocation in the time loop)."""
    m = rhs.shape[0]
    for col in range(m):
        pivot = col
        for r in range(col + 1, m):
            if abs(matrix[r, col]) > abs(matrix[pivot, col]):
                pivot = r
        if pivot != col:
            for k in range(col, m):
                matrix[col, k], matrix[pivot, k] = matrix[pivot, k], matrix[col, k]
            rhs[col], rhs[pivot] = rhs[pivot], rhs[col]
        inv = 1.0 / matrix[col, col]
        for r in range(col + 1, m):
            factor = matrix[r, col] * inv
            if factor != 0.0:
                for k in range(col + 1, m):
                    matrix[r, k] -= factor * matrix[col, k]
                rhs[r] -= factor * rhs[col]
    for r in range(m - 1, -1, -1):
        acc = rhs[r]
        for k in range(r + 1, m):
            acc -= matrix[r, k] * out[k]
        out[r] = acc / matrix[r, r]


@njit(cache=True)
def solve_plate(
    cfg: np.ndarray,
    kinematics: np.ndarray,
    wake: np.ndarray,
    counts: np.ndarray,
    n_free: int,
    residual: np.ndarray,
    far: np.ndarray,
    far_centre: np.ndarray,
    gamma_prev: np.ndarray,
    difference_order: int,
    s_bound: np.ndarray,
    s_cp: np.ndarray,
    s_shed: np.ndarray,
    matrix: np.ndarray,
    rhs: np.ndarray,
    pts: np.ndarray,
    gamma_out: np.ndarray,
) -> tuple[float, float]:
    """Solve the bound and shed circulations for plate kinematics and return ``(C_n, C_m)``.

    ``kinematics`` holds ``(z_ea, theta, h_rate, theta_rate)``. The wake is ``wake[:, :n_wake]``,
    of which the newest ``n_free`` act directly; older vortices and the ``residual`` vortex act
    through the far-field coefficients ``far`` about ``far_centre``. ``gamma_prev[0]`` and ``gamma_prev[1]`` are the
    circulations one and two steps earlier; the time derivative of the potential jump is the
    second-order backward difference (``difference_order=2``), the first-order one (1, the only
    one possible on the first step) or absent (0, the just-started flow at level 0).
    ``gamma_out[0]`` receives the N bound circulations and the shed one, ``gamma_out[1]`` the
    previous level's.
    """
    n = s_bound.shape[0]
    core = cfg[CFG_CORE]
    ground = cfg[CFG_GROUND] != 0.0
    z_ea, theta, h_rate, theta_rate = kinematics[0], kinematics[1], kinematics[2], kinematics[3]
    n_wake = counts[N_WAKE]
    first_free = n_wake - n_free

    # rows 0-1: bound vortices then the shed vortex; rows 2-3: control points
    xv, zv = pts[0], pts[1]
    xb, zb = xv[:n], zv[:n]
    xc, zc = pts[2, :n], pts[3, :n]
    ub, wb, uc, wc = pts[4, :n], pts[5, :n], pts[6, :n], pts[7, :n]
    plate_points(cfg, z_ea, theta, s_bound, xb, zb)
    plate_points(cfg, z_ea, theta, s_cp, xc, zc)
    plate_points(cfg, z_ea, theta, s_shed, xv[n:], zv[n:])

    # wake-induced velocity at control points and bound vortices
    ub[:] = 0.0
    wb[:] = 0.0
    uc[:] = 0.0
    wc[:] = 0.0
    free_x = wake[X, first_free:n_wake]
    free_z = wake[Z, first_free:n_wake]
    free_g = wake[GAMMA, first_free:n_wake]
    induced_velocity(xc, zc, free_x, free_z, free_g, n_free, core, ground, uc, wc)
    induced_velocity(xb, zb, free_x, free_z, free_g, n_free, core, ground, ub, wb)
    if first_free > 0 or counts[N_MERGED] > 0:
        far_field_velocity(xc, zc, far_centre[0], far_centre[1], far, uc, wc)
        far_field_velocity(xb, zb, far_centre[0], far_centre[1], far, ub, wb)

    c, sn = math.cos(theta), math.sin(theta)
    nx, nz = sn, c
    for i in range(n):
        xi = s_cp[i] - cfg[CFG_SE]
        up = -xi * sn * theta_rate
        wp = -h_rate - xi * c * theta_rate
        rhs[i] = -((1.0 + uc[i] - up) * nx + (wc[i] - wp) * nz)
    # influence of unit bound and shed vortices (with images) on the control points' normal velocity
    du, dw = pts[8, :n], pts[9, :n]
    unit = np.ones(1)
    for j in range(n + 1):
        du[:] = 0.0
        dw[:] = 0.0
        induced_velocity(xc, zc, xv[j : j + 1], zv[j : j + 1], unit, 1, core, ground, du, dw)
        for i in range(n):
            matrix[i, j] = du[i] * nx + dw[i] * nz
    matrix[n, :] = 1.0
    if not (np.all(np.isfinite(rhs[:n])) and math.isfinite(theta)):
        gamma_out[0, :] = np.nan  # a blown-up state: let the caller report it
        return np.nan, np.nan
    total_wake = residual[2]
    for k in range(n_wake):
        total_wake += wake[GAMMA, k]
    rhs[n] = -total_wake
    gamma_new = gamma_out[0]
    solve_dense(matrix, rhs, gamma_new)
    gamma_out[1] = gamma_prev[0]

    # tangential velocity relative to the plate at each bound vortex
    induced_velocity(xb, zb, xv, zv, gamma_new, n + 1, core, ground, ub, wb)

    n_force = 0.0
    moment = 0.0
    s_ea = cfg[CFG_SE]
    tail = (n - s_ea) ** 2
    for k in range(n):
        xi = s_bound[k] - s_ea
        up = -xi * sn * theta_rate
        wp = -h_rate - xi * c * theta_rate
        q_t = (1.0 + ub[k] - up) * c - (wb[k] - wp) * sn
        steady = q_t * gamma_new[k]
        n_force += steady
        moment += steady * xi
        if difference_order > 0:
            if difference_order == 2:
                rate = 1.5 * gamma_new[k] - 2.0 * gamma_prev[0, k] + 0.5 * gamma_prev[1, k]
            else:
                rate = gamma_new[k] - gamma_prev[0, k]
            # integral over the plate of the step potential jump (N - s_k), and its moment
            n_force += rate * (n - s_bound[k])
            moment += rate * 0.5 * (tail - xi * xi)
    cn = 2.0 * n_force / n
    cm = -2.0 * moment / (n * n)
    return cn, cm


@njit(cache=True)
def advance_wake(
    cfg: np.ndarray,
    kinematics: np.ndarray,
    gamma: np.ndarray,
    wake: np.ndarray,
    counts: np.ndarray,
    residual: np.ndarray,
    s_bound: np.ndarray,
    s_shed: np.ndarray,
    velocity: np.ndarray,
) -> int:
    """Convect the wake one step (explicit Euler, Delta t = 1, with a wall-respecting vertical
    update near the ground) and shed the trailing-edge vortex.

    ``gamma[0]`` holds the present bound circulations and the shed one. The newest
    ``counts[N_FREE_MAX]`` vortices (with the one being shed) move with the velocity induced by the
    plate, the free wake and all their images plus the free stream. Older, frozen elements drift
    with the free stream; neighbours of equal weight merge (keeping circulation and dipole moment)
    while the merged length stays below ``cfg[CFG_COARSENING]`` times their age, and elements older
    than ``counts[MAX_AGE]`` join the residual vortex (Kelvin's theorem is kept). The caller keeps
    one free column. Returns the number of free vortices after the step.
    """
    n = s_bound.shape[0]
    core = cfg[CFG_CORE]
    ground = cfg[CFG_GROUND] != 0.0
    n_wake = counts[N_WAKE]
    n_free_max = counts[N_FREE_MAX]
    z_ea, theta = kinematics[0], kinematics[1]

    # sources: bound vortices, the shed vortex and the free wake, at the present time level
    n_free_now = min(n_wake, n_free_max)
    first_free = n_wake - n_free_now
    n_src = n + 1 + n_free_now
    sx = velocity[0, :n_src]
    sz = velocity[1, :n_src]
    sg = velocity[2, :n_src]
    plate_points(cfg, z_ea, theta, s_bound, sx[:n], sz[:n])
    plate_points(cfg, z_ea, theta, s_shed, sx[n : n + 1], sz[n : n + 1])
    sg[: n + 1] = gamma[0]
    sx[n + 1 :] = wake[X, first_free:n_wake]
    sz[n + 1 :] = wake[Z, first_free:n_wake]
    sg[n + 1 :] = wake[GAMMA, first_free:n_wake]
    # velocity of the shed vortex and the free wake (targets n .. n_src-1)
    tu = velocity[3, :n_src]
    tw = velocity[4, :n_src]
    tu[:] = 0.0
    tw[:] = 0.0
    induced_velocity(sx[n:], sz[n:], sx, sz, sg, n_src, core, ground, tu[n:], tw[n:])

    for k in range(first_free):  # frozen: drift with the free stream
        wake[X, k] += 1.0
    for k in range(n_free_now):
        m = first_free + k
        wake[X, m] = sx[n + 1 + k] + 1.0 + tu[n + 1 + k]
        wake[Z, m] = _height_after(sz[n + 1 + k], tw[n + 1 + k], ground)
    for k in range(n_wake):
        wake[AGE, k] += 1.0
    if counts[N_MERGED] > 0:
        residual[0] += 1.0
    wake[X, n_wake] = sx[n] + 1.0 + tu[n]
    wake[Z, n_wake] = _height_after(sz[n], tw[n], ground)
    wake[GAMMA, n_wake] = gamma[0, n]
    wake[DIPOLE_X, n_wake] = 0.0
    wake[DIPOLE_Z, n_wake] = 0.0
    wake[WEIGHT, n_wake] = 1.0
    wake[AGE, n_wake] = 1.0
    n_wake += 1

    # elements past the wake length join the residual vortex, which starts where the oldest is
    n_old = 0
    while n_old < n_wake - 1 and wake[AGE, n_old] > counts[MAX_AGE]:
        if counts[N_MERGED] == 0:
            residual[0] = wake[X, n_old]
            residual[1] = wake[Z, n_old]
        residual[2] += wake[GAMMA, n_old]
        counts[N_MERGED] += 1
        n_old += 1
    if n_old > 0:
        wake[:, : n_wake - n_old] = wake[:, n_old:n_wake].copy()
        n_wake -= n_old

    # coarsen the frozen wake: merge equal neighbours whose merged length is small against their age
    ratio = cfg[CFG_COARSENING]
    n_frozen = n_wake - min(n_wake, n_free_max)
    i = 0
    while ratio > 0.0 and i < n_frozen - 1:
        w = wake[WEIGHT, i]
        if wake[WEIGHT, i + 1] == w and 2.0 * w <= ratio * wake[AGE, i + 1]:
            _merge_into(wake, i, i + 1)
            wake[:, i + 1 : n_wake - 1] = wake[:, i + 2 : n_wake].copy()
            n_wake -= 1
            n_frozen -= 1
        i += 1
    counts[N_WAKE] = n_wake
    return min(n_wake, n_free_max)


@njit(cache=True, inline="always")
def _height_after(z: float, w: float, ground: bool) -> float:
    """Height after one step at vertical velocity ``w``.

    Near the ground a vortex's vertical velocity vanishes linearly with its height (w ~ -a z), so
    explicit Euler would overshoot through Z = 0 once a Delta t > 1. With ground the height is
    advanced as ``z exp(w / z)``: exact for that linear behaviour, Euler's to first order
    elsewhere, and never below the ground.
    """
    if ground and z > 0.0:
        return z * math.exp(w / z)
    return z + w


@njit(cache=True)
def _merge_into(wake: np.ndarray, i: int, j: int) -> None:
    """Merge element j into element i: circulations summed, placed at their |circulation|-weighted
    centre (the centroid for a same-signed group), with the dipole moment about it kept exactly."""
    gi, gj = wake[GAMMA, i], wake[GAMMA, j]
    ai, aj = abs(gi), abs(gj)
    if ai + aj == 0.0:
        ai = aj = 1.0
    x = (ai * wake[X, i] + aj * wake[X, j]) / (ai + aj)
    z = (ai * wake[Z, i] + aj * wake[Z, j]) / (ai + aj)
    wake[DIPOLE_X, i] += wake[DIPOLE_X, j] + gi * (wake[X, i] - x) + gj * (wake[X, j] - x)
    wake[DIPOLE_Z, i] += wake[DIPOLE_Z, j] + gi * (wake[Z, i] - z) + gj * (wake[Z, j] - z)
    wake[X, i] = x
    wake[Z, i] = z
    wake[GAMMA, i] = gi + gj
    wake[WEIGHT, i] += wake[WEIGHT, j]
    wake[AGE, i] = wake[AGE, j]


@njit(cache=True)
def update_far_field(
    cfg: np.ndarray,
    wake: np.ndarray,
    counts: np.ndarray,
    n_free: int,
    residual: np.ndarray,
    far_centre: np.ndarray,
    far: np.ndarray,
) -> None:
    """Expansion about ``far_centre`` of the frozen wake and the residual vortex."""
    ground = cfg[CFG_GROUND] != 0.0
    n_frozen = counts[N_WAKE] - n_free
    far_field_coefficients(
        wake[X], wake[Z], wake[GAMMA], wake[DIPOLE_X], wake[DIPOLE_Z], 0, n_frozen,
        far_centre[0], far_centre[1], ground, far,
    )  # fmt: skip
    if counts[N_MERGED] > 0:
        extra = np.zeros_like(far)
        none = np.zeros(1)
        far_field_coefficients(
            residual[0:1], residual[1:2], residual[2:3], none, none, 0, 1, far_centre[0], far_centre[1], ground, extra
        )
        far += extra
