"""Hamming's fourth-order predictor-corrector with its modifier (Carnahan et al. 1969), the
Adams-Bashforth-Moulton starter used for the first three steps, and Broyden's quasi-Newton
acceleration of the corrector's iteration.

The formulas are numba functions on arrays so the coupled aeroelastic step can call them
without Python overhead (``tests/test_integrator.py`` drives them on an ODE with a known solution).
Histories are stored newest first: ``y_hist[0] = y_n``, ``y_hist[1] = y_{n-1}``, ...
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flutter_env.arrays import copy_into

__all__ = [
    "predict",
    "modify",
    "correct",
    "final_value",
    "quasi_newton_iterate",
    "CorrectorDivergence",
    "push",
    "converged",
]

MODIFIER = 112.0 / 121.0
FINAL = 9.0 / 121.0


class CorrectorDivergence(RuntimeError):
    """The iterated corrector did not converge within the allowed iterations."""


@njit(cache=True, inline="always")
def predict(step: int, y_hist: np.ndarray, f_hist: np.ndarray, dt: float, out: np.ndarray) -> None:
    """Predicted value at ``t_{n+1}``; ``step`` is n (steps already taken).

    Steps 0-2 use Adams-Bashforth of orders 1-3 (self-starting); later steps Milne's predictor
    ``p = y_{n-3} + 4 dt/3 (2 f_n - f_{n-1} + 2 f_{n-2})``.
    """
    y, f = y_hist, f_hist
    for k in range(out.shape[0]):
        if step == 0:
            out[k] = y[0, k] + dt * f[0, k]
        elif step == 1:
            out[k] = y[0, k] + dt / 2.0 * (3.0 * f[0, k] - f[1, k])
        elif step == 2:
            out[k] = y[0, k] + dt / 12.0 * (23.0 * f[0, k] - 16.0 * f[1, k] + 5.0 * f[2, k])
        else:
            out[k] = y[3, k] + 4.0 * dt / 3.0 * (2.0 * f[0, k] - f[1, k] + 2.0 * f[2, k])


@njit(cache=True, inline="always")
def modify(step: int, predicted: np.ndarray, pc_prev: np.ndarray, out: np.ndarray) -> None:
    """Hamming's modifier ``m = p - 112/121 (p_n - c_n)``: the first corrector iterate.

    ``pc_prev`` is the previous step's ``p - c`` (zero before the first Hamming step).
    """
    for k in range(out.shape[0]):
        out[k] = predicted[k] if step < 3 else predicted[k] - MODIFIER * pc_prev[k]


@njit(cache=True, inline="always")
def correct(step: int, y_hist: np.ndarray, f_hist: np.ndarray, f_new: np.ndarray, dt: float, out: np.ndarray) -> None:
    """Corrected value at ``t_{n+1}`` from ``f_new = f(t_{n+1}, current iterate)``.

    Steps 0-2: Adams-Moulton of orders 2-4 (trapezoid first); later Hamming's corrector
    ``c = [9 y_n - y_{n-2} + 3 dt (f_{n+1} + 2 f_n - f_{n-1})] / 8``.
    """
    y, f, g = y_hist, f_hist, f_new
    for k in range(out.shape[0]):
        if step == 0:
            out[k] = y[0, k] + dt / 2.0 * (g[k] + f[0, k])
        elif step == 1:
            out[k] = y[0, k] + dt / 12.0 * (5.0 * g[k] + 8.0 * f[0, k] - f[1, k])
        elif step == 2:
            out[k] = y[0, k] + dt / 24.0 * (9.0 * g[k] + 19.0 * f[0, k] - 5.0 * f[1, k] + f[2, k])
        else:
            out[k] = (9.0 * y[0, k] - y[2, k] + 3.0 * dt * (g[k] + 2.0 * f[0, k] - f[1, k])) / 8.0


@njit(cache=True, inline="always")
def final_value(step: int, predicted: np.ndarray, corrected: np.ndarray, out: np.ndarray) -> None:
    """Hamming's final value ``y = c + 9/121 (p - c)`` (the starter keeps ``c``)."""
    for k in range(out.shape[0]):
        out[k] = corrected[k] if step < 3 else corrected[k] + FINAL * (predicted[k] - corrected[k])


@njit(cache=True, inline="always")
def quasi_newton_iterate(
    iterate: np.ndarray,
    corrected: np.ndarray,
    scale: np.ndarray,
    inverse_jacobian: np.ndarray,
    residual: np.ndarray,
    last_residual: np.ndarray,
    last_change: np.ndarray,
    first: bool,
) -> None:
    """Replace ``iterate`` by the next iterate of the corrector's fixed point ``y = c(y)``.

    Broyden's method on the residual ``r = (c(y) - y) / scale`` (shape ``(n,)``, each component
    on its convergence scale): the step is ``-H r``, with ``H`` (``inverse_jacobian``, ``(n, n)``)
    an estimate of the inverse Jacobian of ``r`` that is kept from step to step and corrected by
    each iterate's secant pair (Broyden's second, "bad", update: ``H dr = dy`` with the least
    change of ``H``). ``H = -I`` is the plain iteration ``y = c(y)``; it is restored whenever a
    quasi-Newton step fails to shrink the residual, so the iteration is never worse than plain
    for long. ``first`` marks the first iterate of a step (no secant pair yet); ``residual``,
    ``last_residual`` and ``last_change`` are scratch arrays of shape ``(n,)``. The converged
    value is the corrector's own fixed point: only the way to it changes.
    """
    n = iterate.shape[0]
    size = 0.0
    last_size = 0.0
    for k in range(n):
        residual[k] = (corrected[k] - iterate[k]) / scale[k]
        size = max(size, abs(residual[k]))
        last_size = max(last_size, abs(last_residual[k]))
    plain = False
    if not first:
        if not size < last_size:  # no progress (or NaN): fall back to the plain iteration
            plain = True
        else:
            secant = last_residual  # its last use: from here on the residual's change dr
            norm = 0.0
            for j in range(n):
                secant[j] = residual[j] - secant[j]
                norm += secant[j] ** 2
            if norm > 0.0:
                for k in range(n):
                    mapped = 0.0
                    for j in range(n):
                        mapped += inverse_jacobian[k, j] * secant[j]
                    factor = (last_change[k] - mapped) / norm
                    for j in range(n):
                        inverse_jacobian[k, j] += factor * secant[j]
    if not plain:
        for k in range(n):
            change = 0.0
            for j in range(n):
                change -= inverse_jacobian[k, j] * residual[j]
            last_change[k] = change
            plain = plain or not math.isfinite(change)
    if plain:
        inverse_jacobian[:] = 0.0
        for k in range(n):
            inverse_jacobian[k, k] = -1.0
            last_change[k] = residual[k]
    for k in range(n):
        iterate[k] += last_change[k] * scale[k]
        last_residual[k] = residual[k]


@njit(cache=True, inline="always")
def push(hist: np.ndarray, value: np.ndarray) -> None:
    """Shift a newest-first history by one and store ``value`` as the newest."""
    for i in range(hist.shape[0] - 1, 0, -1):
        copy_into(hist[i], hist[i - 1])
    copy_into(hist[0], value)


@njit(cache=True, inline="always")
def converged(a: np.ndarray, b: np.ndarray, scale: np.ndarray, tolerance: float) -> bool:
    """Whether ``|a - b| <= tolerance * (|b| + scale)`` in every component."""
    for i in range(a.shape[0]):
        if not abs(a[i] - b[i]) <= tolerance * (abs(b[i]) + scale[i]):  # False for NaN
            return False
    return True
