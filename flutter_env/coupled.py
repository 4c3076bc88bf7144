"""One coupled aeroelastic step: the iterated Hamming predictor-corrector with the UVLM loads
re-evaluated at every iterate (numba; no Python in the loop).

The control moment is held over the step: the histories keep the state rate without control
and its control influence separately, and the multistep formulas see ``f_k + b_k u`` with the
control ``u`` of this step at every past level, so the input is a true zero-order hold.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flutter_env.aero.uvlm import (
    CFG_AERO,
    CFG_GROUND,
    CFG_SE,
    CFG_ZREF,
    N_WAKE,
    STEP,
    Z,
    advance_wake,
    solve_plate,
    update_far_field,
)
from flutter_env.integrator import converged, correct, final_value, modify, predict, push
from flutter_env.structure import control_influence, structural_rhs

# status codes of a step
OK, NOT_CONVERGED, NON_FINITE, WAKE_BELOW_GROUND = 0, 1, 2, 3


@njit(cache=True)
def kinematics_of(cfg: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """Plate kinematics ``(z_ea, theta, h_rate, theta_rate)`` of a structural state."""
    out[0] = cfg[CFG_ZREF] - y[0]
    out[1] = y[2]
    out[2] = y[1]
    out[3] = y[3]


@njit(cache=True)
def _prepare_wake(cfg, y, gamma, wake, counts, residual, far, far_centre, s_bound, s_shed, velocity, kin):
    """Convect and shed from the present level, then expand the far wake about the mid-chord."""
    kinematics_of(cfg, y, kin)
    if cfg[CFG_AERO] == 0.0:
        return 0
    n_free = advance_wake(cfg, kin, gamma, wake, counts, residual, s_bound, s_shed, velocity)
    n = s_bound.shape[0]
    xi_mid = 0.5 * n - cfg[CFG_SE]
    far_centre[0] = xi_mid * math.cos(y[2])
    far_centre[1] = kin[0] - xi_mid * math.sin(y[2])
    update_far_field(cfg, wake, counts, n_free, residual, far_centre, far)
    return n_free


@njit(cache=True)
def _loads(cfg, kin, wake, counts, n_free, residual, far, far_centre, gamma_prev, order, s_bound, s_cp, s_shed,
           matrix, rhs, pts, gamma):  # fmt: skip
    """UVLM loads ``(C_n, C_m)`` of the plate kinematics, or none with the air switched off."""
    if cfg[CFG_AERO] == 0.0:
        return 0.0, 0.0
    return solve_plate(cfg, kin, wake, counts, n_free, residual, far, far_centre, gamma_prev, order,
                       s_bound, s_cp, s_shed, matrix, rhs, pts, gamma)  # fmt: skip


@njit(cache=True)
def _wake_status(cfg: np.ndarray, wake: np.ndarray, counts: np.ndarray) -> int:
    if cfg[CFG_GROUND] != 0.0:
        for k in range(counts[N_WAKE]):
            if wake[Z, k] <= 0.0:
                return WAKE_BELOW_GROUND
    return OK


@njit(cache=True)
def coupled_step(
    cfg, coeffs, scale, tolerance, max_iterations, control,
    y_hist, f_hist, b_hist, pc_prev, loads, gamma,
    wake, counts, residual, far, far_centre,
    s_bound, s_cp, s_shed, matrix, rhs, pts, velocity,
):  # fmt: skip
    """Advance the plate and the air by one step; return ``(status, corrector iterations)``.

    ``y_hist``/``f_hist``/``b_hist`` are newest-first histories of the state, its rate without
    control and the control influence; ``loads`` holds ``(C_n, C_m)`` and ``gamma`` the bound and
    shed circulations of the present level. On return they describe the new level.
    """
    step = counts[STEP]
    kin = np.empty(4)
    n_free = _prepare_wake(cfg, y_hist[0], gamma, wake, counts, residual, far, far_centre, s_bound, s_shed, velocity, kin)
    gamma_prev = gamma.copy()
    order = 2 if step >= 1 else 1

    f_eff = f_hist + b_hist * control
    predicted = np.empty(4)
    iterate = np.empty(4)
    corrected = np.empty(4)
    rate = np.empty(4)
    influence = np.empty(4)
    predict(step, y_hist, f_eff, 1.0, predicted)
    modify(step, predicted, pc_prev, iterate)
    status = NOT_CONVERGED
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        kinematics_of(cfg, iterate, kin)
        cn, cm = _loads(cfg, kin, wake, counts, n_free, residual, far, far_centre, gamma_prev, order,
                         s_bound, s_cp, s_shed, matrix, rhs, pts, gamma)  # fmt: skip
        structural_rhs(iterate, cn, cm, control, coeffs, rate)
        correct(step, y_hist, f_eff, rate, 1.0, corrected)
        if converged(corrected, iterate, scale, tolerance):
            status = OK
            break
        iterate[:] = corrected
    y_new = np.empty(4)
    final_value(step, predicted, corrected, y_new)
    kinematics_of(cfg, y_new, kin)
    cn, cm = _loads(cfg, kin, wake, counts, n_free, residual, far, far_centre, gamma_prev, order,
                         s_bound, s_cp, s_shed, matrix, rhs, pts, gamma)  # fmt: skip
    structural_rhs(y_new, cn, cm, 0.0, coeffs, rate)
    control_influence(y_new, coeffs, influence)
    if step >= 3:
        pc_prev[:] = predicted - corrected
    push(y_hist, y_new)
    push(f_hist, rate)
    push(b_hist, influence)
    loads[0] = cn
    loads[1] = cm
    counts[STEP] = step + 1
    if not (np.all(np.isfinite(y_new)) and math.isfinite(cn) and math.isfinite(cm)):
        return NON_FINITE, iterations
    if status == OK:
        status = _wake_status(cfg, wake, counts)
    return status, iterations


@njit(cache=True)
def prescribed_step(
    cfg, coeffs, y_new, y_hist, f_hist, b_hist, loads, gamma,
    wake, counts, residual, far, far_centre,
    s_bound, s_cp, s_shed, matrix, rhs, pts, velocity,
):  # fmt: skip
    """Advance the air by one step with the plate moved to the given state (prescribed motion)."""
    kin = np.empty(4)
    n_free = _prepare_wake(cfg, y_hist[0], gamma, wake, counts, residual, far, far_centre, s_bound, s_shed, velocity, kin)
    gamma_prev = gamma.copy()
    order = 2 if counts[STEP] >= 1 else 1
    kinematics_of(cfg, y_new, kin)
    cn, cm = _loads(cfg, kin, wake, counts, n_free, residual, far, far_centre, gamma_prev, order,
                         s_bound, s_cp, s_shed, matrix, rhs, pts, gamma)  # fmt: skip
    rate = np.empty(4)
    influence = np.empty(4)
    structural_rhs(y_new, cn, cm, 0.0, coeffs, rate)
    control_influence(y_new, coeffs, influence)
    push(y_hist, y_new)
    push(f_hist, rate)
    push(b_hist, influence)
    loads[0] = cn
    loads[1] = cm
    counts[STEP] += 1
    if not (math.isfinite(cn) and math.isfinite(cm)):
        return NON_FINITE
    return _wake_status(cfg, wake, counts)


@njit(cache=True)
def initial_solution(cfg, coeffs, y_hist, f_hist, b_hist, loads, gamma, wake, counts, far, far_centre,
                     s_bound, s_cp, s_shed, matrix, rhs, pts):  # fmt: skip
    """Level 0: the just-started flow (no wake yet; the impulsive d/dt pulse is not applied)."""
    kin = np.empty(4)
    kinematics_of(cfg, y_hist[0], kin)
    cn, cm = _loads(cfg, kin, wake, counts, 0, np.zeros(3), far, far_centre, gamma.copy(), 0,
                         s_bound, s_cp, s_shed, matrix, rhs, pts, gamma)  # fmt: skip
    structural_rhs(y_hist[0], cn, cm, 0.0, coeffs, f_hist[0])
    control_influence(y_hist[0], coeffs, b_hist[0])
    loads[0] = cn
    loads[1] = cm
