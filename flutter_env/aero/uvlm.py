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

The helpers of :func:`advance_wake` and of the step are inlined where they are called
(``inline="always"``): :mod:`flutter_env.coupled` says why.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flutter_env.aero.gusts import add_gust
from flutter_env.aero.kernels import (
    dipole_velocity,
    far_field_coefficients,
    far_field_velocity,
    induced_velocity,
    normal_influence,
)
from flutter_env.arrays import add_into, copy_into
from flutter_env.state import Config, FarWake, Wake, Work

# Free vortices at least this many half chords from the mid-chord (images too) act on the plate
# through the far wake's expansion instead of directly: its terms then fall off at least as
# 1/6^k at the plate, and the 16 of FAR_FIELD_ORDER are exact to 4e-13 of their velocity.
EXPANSION_SEPARATION = 6.0
# Moving-wake elements at least this many times the free wake's radius from its centre act on it
# through one expansion (free air only, so no images): its terms fall off as 1/3^k, so 16 are
# exact to 1e-8 of that far part, itself a few per cent of the velocity.
FEEL_SEPARATION = 3.0

__all__ = ["plate_points", "solve_dense", "solve_plate", "advance_wake", "direct_wake_size", "update_far_field"]


@njit(cache=True, inline="always")
def plate_points(config: Config, z_ea: float, theta: float, s: np.ndarray, x: np.ndarray, z: np.ndarray) -> None:
    """Positions ``(x, z)`` of plate points given by their distances ``s`` from the leading edge."""
    c, sn = math.cos(theta), math.sin(theta)
    for i in range(s.shape[0]):
        xi = s[i] - config.s_elastic_axis
        x[i] = xi * c
        z[i] = z_ea - xi * sn


@njit(cache=True, inline="always")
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
    config: Config,
    kinematics: np.ndarray,
    wake: Wake,
    far: FarWake,
    n_free: int,
    gamma_prev: np.ndarray,
    difference_order: int,
    work: Work,
    gamma_out: np.ndarray,
    time: float,
) -> tuple[float, float]:
    """Solve the bound and shed circulations for plate kinematics and return ``(C_n, C_m)``.

    ``kinematics`` holds ``(z_ea, theta, h_rate, theta_rate)``. Of the wake's elements the newest
    ``n_free`` act directly; older ones and the residual vortex act through the far-field
    coefficients. ``gamma_prev[0]`` and ``gamma_prev[1]`` (shape ``(2, N + 1)``) are the
    circulations one and two steps earlier; the time derivative of the potential jump is the
    second-order backward difference (``difference_order=2``), the first-order one (1, the only
    one possible on the first step) or absent (0, the just-started flow at level 0).
    ``gamma_out[0]`` receives the N bound circulations and the shed one, ``gamma_out[1]`` the
    previous level's. ``time`` (steps) is the level's time, at which the gust is read.
    """
    n = config.n_elements
    core = config.core_radius
    ground = config.ground
    z_ea, theta, h_rate, theta_rate = kinematics[0], kinematics[1], kinematics[2], kinematics[3]
    n_wake = wake.count[0]
    first_free = n_wake - n_free

    xv, zv = work.vortex_x, work.vortex_z
    xp, zp, pu, pw = work.points_x, work.points_z, work.points_u, work.points_w
    plate_points(config, z_ea, theta, work.s_points, xp, zp)
    copy_into(xv[:n], xp[n:])  # the bound vortices are sources too
    copy_into(zv[:n], zp[n:])
    plate_points(config, z_ea, theta, work.s_shed, xv[n:], zv[n:])
    xc, zc, uc, wc = xp[:n], zp[:n], pu[:n], pw[:n]
    xb, zb, ub, wb = xp[n:], zp[n:], pu[n:], pw[n:]

    # wake-induced velocity at the control points and bound vortices
    pu[:] = 0.0
    pw[:] = 0.0
    close = work.close
    induced_velocity(
        xp, zp, wake.x[first_free:n_wake], wake.z[first_free:n_wake], wake.gamma[first_free:n_wake],
        n_free, core, ground, pu, pw, close,
    )  # fmt: skip
    if first_free > 0 or far.n_merged[0] > 0:
        far_field_velocity(xp, zp, far.centre[0], far.centre[1], far.coefficients, pu, pw)
    if config.gust.on:  # the gust enters the no-flow condition and the Kutta-Joukowski loads alike
        add_gust(config.gust, xp, zp, time, pu, pw)

    # Neumann condition at the control points: no flow through the moving plate
    c, sn = math.cos(theta), math.sin(theta)
    nx, nz = sn, c
    matrix, rhs = work.matrix, work.rhs
    for i in range(n):
        xi = work.s_points[i] - config.s_elastic_axis
        up = -xi * sn * theta_rate
        wp = -h_rate - xi * c * theta_rate
        rhs[i] = -((1.0 + uc[i] - up) * nx + (wc[i] - wp) * nz)
    # influence of unit bound and shed vortices (with images) on the control points' normal velocity
    normal_influence(xc, zc, xv, zv, n + 1, core, ground, nx, nz, matrix)
    # Kelvin: bound + shed circulation cancels that of the wake and the residual vortex
    matrix[n, :] = 1.0
    if not (_all_finite(rhs, n) and math.isfinite(theta)):
        gamma_out[0, :] = np.nan  # a blown-up state: let the caller report it
        return np.nan, np.nan
    total_wake = far.residual_gamma[0]
    for k in range(n_wake):
        total_wake += wake.gamma[k]
    rhs[n] = -total_wake
    gamma_new = gamma_out[0]
    solve_dense(matrix, rhs, gamma_new)
    copy_into(gamma_out[1], gamma_prev[0])

    # tangential velocity relative to the plate at each bound vortex
    induced_velocity(xb, zb, xv, zv, gamma_new, n + 1, core, ground, ub, wb, close)

    n_force = 0.0
    moment = 0.0
    s_ea = config.s_elastic_axis
    s_bound = work.s_points[n:]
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
    config: Config, kinematics: np.ndarray, gamma: np.ndarray, wake: Wake, far: FarWake, work: Work, time: float
) -> int:
    """Convect the wake one step (explicit Euler, Delta t = 1, with a wall-respecting vertical
    update near the ground) and shed the trailing-edge vortex.

    ``gamma[0]`` holds the present bound circulations and the shed one. The newest
    ``config.n_free_max`` vortices (with the one being shed) move with the velocity induced by the
    plate, the free wake, the moving wake and all their images plus the free stream. Behind them,
    out to the age ``config.max_moving_age``, the moving wake (coarsened elements, free air only)
    keeps rolling up (:func:`_move_wake`). Older, frozen elements drift with the free stream.
    Neighbours of equal weight merge (keeping circulation and dipole moment) while the merged
    length stays below ``config.coarsening`` times their age, and elements older than
    ``config.max_age`` join the residual vortex (Kelvin's theorem is kept). Free and moving
    elements also move with the gust, read at the present level's ``time``. The caller keeps one
    free slot. Returns the number of free vortices after the step.
    """
    n = config.n_elements
    core = config.core_radius
    ground = config.ground
    n_wake = wake.count[0]
    n_free_max = config.n_free_max
    z_ea, theta = kinematics[0], kinematics[1]

    # sources: bound vortices, the shed vortex and the free wake, at the present time level
    n_free_now = min(n_wake, n_free_max)
    first_free = n_wake - n_free_now
    n_src = n + 1 + n_free_now
    sx = work.source_x[:n_src]
    sz = work.source_z[:n_src]
    sg = work.source_gamma[:n_src]
    plate_points(config, z_ea, theta, work.s_points[n:], sx[:n], sz[:n])
    plate_points(config, z_ea, theta, work.s_shed, sx[n : n + 1], sz[n : n + 1])
    copy_into(sg[: n + 1], gamma[0])
    copy_into(sx[n + 1 :], wake.x[first_free:n_wake])
    copy_into(sz[n + 1 :], wake.z[first_free:n_wake])
    copy_into(sg[n + 1 :], wake.gamma[first_free:n_wake])
    # velocity of the shed vortex and the free wake (targets n .. n_src-1)
    tu = work.target_u[:n_src]
    tw = work.target_w[:n_src]
    tu[:] = 0.0
    tw[:] = 0.0
    induced_velocity(sx[n:], sz[n:], sx, sz, sg, n_src, core, ground, tu[n:], tw[n:], work.close)
    if config.gust.on:
        add_gust(config.gust, sx[n:], sz[n:], time, tu[n:], tw[n:])

    # the moving wake: the elements behind the free wake up to the age config.max_moving_age
    first_moving = first_free
    while first_moving > 0 and wake.age[first_moving - 1] <= config.max_moving_age:
        first_moving -= 1
    n_moving = first_free - first_moving
    if n_moving > 0:
        _move_wake(config, wake, work, first_moving, first_free, n_src, time)
    for k in range(first_moving):  # frozen: drift with the free stream
        wake.x[k] += 1.0
    if n_free_now == n_free_max and n_free_max < config.max_moving_age:
        # the oldest free vortex joins the moving wake with its present velocity, held until the next refresh
        wake.u_held[first_free] = tu[n + 1]
        wake.w_held[first_free] = tw[n + 1]
        wake.u_slope[first_free] = 0.0
        wake.w_slope[first_free] = 0.0
    for k in range(n_free_now):
        m = first_free + k
        wake.x[m] = sx[n + 1 + k] + 1.0 + tu[n + 1 + k]
        wake.z[m] = _height_after(sz[n + 1 + k], tw[n + 1 + k], ground)
    for k in range(n_wake):
        wake.age[k] += 1.0
    if far.n_merged[0] > 0:
        far.residual_x[0] += 1.0
    wake.x[n_wake] = sx[n] + 1.0 + tu[n]
    wake.z[n_wake] = _height_after(sz[n], tw[n], ground)
    wake.gamma[n_wake] = gamma[0, n]
    wake.dipole_x[n_wake] = 0.0
    wake.dipole_z[n_wake] = 0.0
    wake.weight[n_wake] = 1.0
    wake.age[n_wake] = 1.0
    if n_moving > 0:  # the moving wake's velocity at it, held until the next refresh
        wake.u_held[n_wake] = work.shed_feel[0]
        wake.w_held[n_wake] = work.shed_feel[1]
        wake.u_slope[n_wake] = work.shed_feel[2]
        wake.w_slope[n_wake] = work.shed_feel[3]
    n_wake += 1

    # elements past the wake length join the residual vortex, which starts where the oldest is
    n_old = 0
    while n_old < n_wake - 1 and wake.age[n_old] > config.max_age:
        if far.n_merged[0] == 0:
            far.residual_x[0] = wake.x[n_old]
            far.residual_z[0] = wake.z[n_old]
        far.residual_gamma[0] += wake.gamma[n_old]
        far.n_merged[0] += 1
        n_old += 1
    if n_old > 0:
        _shift(wake, 0, n_old, n_wake)
        n_wake -= n_old

    # coarsen the wake behind the free part: merge equal neighbours whose merged length is small against their age
    ratio = config.coarsening
    n_frozen = n_wake - min(n_wake, n_free_max)
    i = 0
    while ratio > 0.0 and i < n_frozen - 1:
        w = wake.weight[i]
        if wake.weight[i + 1] == w and 2.0 * w <= ratio * wake.age[i + 1]:
            _merge_into(wake, i, i + 1)
            _shift(wake, i + 1, i + 2, n_wake)
            n_wake -= 1
            n_frozen -= 1
        i += 1
    wake.count[0] = n_wake
    return min(n_wake, n_free_max)


@njit(cache=True, inline="always")
def _move_wake(config: Config, wake: Wake, work: Work, first: int, stop: int, n_src: int, time: float) -> None:
    """Move the moving-wake elements ``first:stop`` one step, and add their velocity at the free
    wake (the targets after the plate's in ``work``) so that the free sheet does not end in a cut.

    Both are computed every ``config.moving_refresh`` steps, for each element and each free
    vortex, and extrapolated linearly in between (from the last two refreshes): they change as the
    wake rolls up, over a flutter period (about 155 steps), not as it is carried downstream, which
    moves the free and the moving wake alike; the linear hold keeps the plate's loads smooth from
    step to step, which the corrector's iterate count needs. A moving element holds its whole
    velocity (from the sources in ``work``, the moving elements' vortices and dipoles, the gust); a
    free vortex holds the moving wake's velocity at it, which the newly shed vortex takes from its
    neighbour (``work.shed_feel``). There is a moving wake only in free air (see
    :func:`flutter_env.state.make_config`).
    """
    n = config.n_elements
    core = config.core_radius
    ground = config.ground  # False (free air only); a variable, not a literal, so no extra compiled kernels
    refresh = config.moving_refresh
    n_moving = stop - first
    n_targets = n_src - n  # the shed vortex, then the free wake (wake elements stop:)
    x = wake.x[first:stop]
    z = wake.z[first:stop]
    gamma = wake.gamma[first:stop]
    dipole_x = wake.dipole_x[first:stop]
    dipole_z = wake.dipole_z[first:stop]
    held = slice(first, stop + n_targets - 1)
    u_held, w_held = wake.u_held[held], wake.w_held[held]
    u_slope, w_slope = wake.u_slope[held], wake.w_slope[held]
    for k in range(n_moving + n_targets - 1):  # extrapolated to this step
        u_held[k] += u_slope[k]
        w_held[k] += w_slope[k]
    youngest = n_moving + n_targets - 2
    if int(time) % refresh == 0:
        u = work.moving_u[:n_moving]
        w = work.moving_w[:n_moving]
        u[:] = 0.0
        w[:] = 0.0
        close = work.moving_close
        # the sources sliced as in advance_wake's call, so that numba compiles no further version
        sx, sz, sg = work.source_x[:n_src], work.source_z[:n_src], work.source_gamma[:n_src]
        induced_velocity(x, z, sx, sz, sg, n_src, core, ground, u, w, close)
        induced_velocity(x, z, x, z, gamma, n_moving, core, ground, u, w, close)
        dipole_velocity(x, z, x, z, dipole_x, dipole_z, ground, u, w)
        if config.gust.on:
            add_gust(config.gust, x, z, time, u, w)
        for k in range(n_moving):
            # steps since the held value was set: the last refresh, or joining from the free wake
            since = max(1.0, min(float(refresh), wake.age[first + k] - config.n_free_max))
            u_slope[k] += (u[k] - u_held[k]) / since
            w_slope[k] += (w[k] - w_held[k]) / since
            u_held[k] = u[k]
            w_held[k] = w[k]
        feel_u = work.moving_u[:n_targets]
        feel_w = work.moving_w[:n_targets]
        feel_u[:] = 0.0
        feel_w[:] = 0.0
        targets_x, targets_z = work.source_x[n:n_src], work.source_z[n:n_src]
        _feel(config, wake, first, stop, targets_x, targets_z, feel_u, feel_w, work)
        for k in range(1, n_targets):
            m = n_moving + k - 1
            u_slope[m] += (feel_u[k] - u_held[m]) / refresh
            w_slope[m] += (feel_w[k] - w_held[m]) / refresh
            u_held[m] = feel_u[k]
            w_held[m] = feel_w[k]
        shed_u, shed_w = feel_u[0], feel_w[0]
    else:
        shed_u, shed_w = u_held[youngest], w_held[youngest]
    shed = work.shed_feel  # the shed vortex's held value and slope: its neighbour's
    shed[0], shed[1], shed[2], shed[3] = shed_u, shed_w, u_slope[youngest], w_slope[youngest]
    tu = work.target_u[n:n_src]
    tw = work.target_w[n:n_src]
    tu[0] += shed_u
    tw[0] += shed_w
    for k in range(1, n_targets):
        tu[k] += u_held[n_moving + k - 1]
        tw[k] += w_held[n_moving + k - 1]
    for k in range(n_moving):
        x[k] += 1.0 + u_held[k]
        z[k] += w_held[k]


@njit(cache=True, inline="always")
def _feel(
    config: Config, wake: Wake, first: int, stop: int, fx: np.ndarray, fz: np.ndarray, fu: np.ndarray,
    fw: np.ndarray, work: Work,
) -> int:  # fmt: skip
    """Add to (fu, fw) at the free wake (fx, fz) the velocity of the moving elements ``first:stop``:
    the oldest, at least ``FEEL_SEPARATION`` times the free wake's radius from its centre, through
    one expansion about that centre, the others directly. Returns how many went through the expansion.

    The kernels get the arrays in the layouts of :func:`advance_wake`'s and :func:`update_far_field`'s
    calls, so that numba compiles no further versions of them.
    """
    ground = config.ground  # False (free air only); a variable, not a literal, so no extra compiled kernels
    n_targets = fx.shape[0]
    x0 = 0.5 * (fx.min() + fx.max())
    z0 = 0.5 * (fz.min() + fz.max())
    radius2 = 0.0
    for k in range(n_targets):
        radius2 = max(radius2, (fx[k] - x0) ** 2 + (fz[k] - z0) ** 2)
    far_enough2 = FEEL_SEPARATION**2 * radius2
    split = first
    while split < stop and (wake.x[split] - x0) ** 2 + (wake.z[split] - z0) ** 2 >= far_enough2:
        split += 1
    if split > first:
        terms, scratch = work.moving_coefficients, work.far_scratch
        far_field_coefficients(
            wake.x, wake.z, wake.gamma, wake.dipole_x, wake.dipole_z, first, split, x0, z0, ground, terms, scratch
        )  # fmt: skip
        far_field_velocity(fx, fz, x0, z0, terms, fu, fw)
    near = slice(split, stop)
    x, z, gamma = wake.x[near], wake.z[near], wake.gamma[near]
    induced_velocity(fx, fz, x, z, gamma, stop - split, config.core_radius, ground, fu, fw, work.close)
    dipole_velocity(fx, fz, x, z, wake.dipole_x[near], wake.dipole_z[near], ground, fu, fw)
    return split - first


@njit(cache=True, inline="always")
def _shift(wake: Wake, to: int, start: int, stop: int) -> None:
    """Move elements ``start:stop`` down to ``to`` (``to < start``), in every field."""
    for k in range(stop - start):
        wake.x[to + k] = wake.x[start + k]
        wake.z[to + k] = wake.z[start + k]
        wake.gamma[to + k] = wake.gamma[start + k]
        wake.dipole_x[to + k] = wake.dipole_x[start + k]
        wake.dipole_z[to + k] = wake.dipole_z[start + k]
        wake.weight[to + k] = wake.weight[start + k]
        wake.age[to + k] = wake.age[start + k]
        wake.u_held[to + k] = wake.u_held[start + k]
        wake.w_held[to + k] = wake.w_held[start + k]
        wake.u_slope[to + k] = wake.u_slope[start + k]
        wake.w_slope[to + k] = wake.w_slope[start + k]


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


@njit(cache=True, inline="always")
def _merge_into(wake: Wake, i: int, j: int) -> None:
    """Merge element j into element i: circulations summed, placed at their |circulation|-weighted
    centre (the centroid for a same-signed group), with the dipole moment about it kept exactly."""
    gi, gj = wake.gamma[i], wake.gamma[j]
    ai, aj = abs(gi), abs(gj)
    if ai + aj == 0.0:
        ai = aj = 1.0
    x = (ai * wake.x[i] + aj * wake.x[j]) / (ai + aj)
    z = (ai * wake.z[i] + aj * wake.z[j]) / (ai + aj)
    wake.dipole_x[i] += wake.dipole_x[j] + gi * (wake.x[i] - x) + gj * (wake.x[j] - x)
    wake.dipole_z[i] += wake.dipole_z[j] + gi * (wake.z[i] - z) + gj * (wake.z[j] - z)
    wake.u_held[i] = (ai * wake.u_held[i] + aj * wake.u_held[j]) / (ai + aj)
    wake.w_held[i] = (ai * wake.w_held[i] + aj * wake.w_held[j]) / (ai + aj)
    wake.u_slope[i] = (ai * wake.u_slope[i] + aj * wake.u_slope[j]) / (ai + aj)
    wake.w_slope[i] = (ai * wake.w_slope[i] + aj * wake.w_slope[j]) / (ai + aj)
    wake.x[i] = x
    wake.z[i] = z
    wake.gamma[i] = gi + gj
    wake.weight[i] += wake.weight[j]
    wake.age[i] = wake.age[j]


@njit(cache=True, inline="always")
def _all_finite(values: np.ndarray, count: int) -> bool:
    for i in range(count):
        if not math.isfinite(values[i]):
            return False
    return True


@njit(cache=True, inline="always")
def direct_wake_size(config: Config, wake: Wake, n_free: int, centre: np.ndarray) -> int:
    """How many of the ``n_free`` newest vortices act on the plate directly: the others (the
    oldest, contiguous) lie, with their images, at least ``EXPANSION_SEPARATION`` half chords from
    the mid-chord ``centre`` and act through its expansion, whose terms then fall off at least as
    ``1 / EXPANSION_SEPARATION^k`` at the plate."""
    n_wake = wake.count[0]
    reach2 = (EXPANSION_SEPARATION * 0.5 * config.n_elements) ** 2
    x0, z0 = centre[0], centre[1]
    k = n_wake - n_free
    while k < n_wake and (wake.x[k] - x0) ** 2 + (wake.z[k] - z0) ** 2 >= reach2:
        if config.ground and (wake.x[k] - x0) ** 2 + (wake.z[k] + z0) ** 2 < reach2:
            break
        k += 1
    return n_wake - k


@njit(cache=True, inline="always")
def update_far_field(config: Config, wake: Wake, far: FarWake, n_free: int, work: Work) -> None:
    """Expansion about ``far.centre`` of every wake element but the newest ``n_free`` (those that act
    on the plate directly, :func:`direct_wake_size`), and of the residual vortex."""
    n_expanded = wake.count[0] - n_free
    # the bounds as runtime integers (np.int64), as _feel's are: a literal one would make numba
    # compile the kernel once more for it
    first = np.int64(0)
    far_field_coefficients(
        wake.x,
        wake.z,
        wake.gamma,
        wake.dipole_x,
        wake.dipole_z,
        first,
        n_expanded,
        far.centre[0],
        far.centre[1],
        config.ground,
        far.coefficients,
        work.far_scratch,
    )
    if far.n_merged[0] > 0:
        extra = work.far_extra
        none = work.zero  # a single vortex has no dipole
        far_field_coefficients(
            far.residual_x,
            far.residual_z,
            far.residual_gamma,
            none,
            none,
            first,
            far.residual_x.shape[0],
            far.centre[0],
            far.centre[1],
            config.ground,
            extra,
            work.far_scratch,
        )
        add_into(far.coefficients, extra)
