from collections.abc import Callable

import numpy as np
import pytest

from flutter_env.integrator import (
    CorrectorDivergence,
    converged,
    correct,
    final_value,
    modify,
    predict,
    push,
    quasi_newton_iterate,
)


class HammingIntegrator:
    """The package's Hamming kernels driven on any ODE (the coupled step drives them on the plate and
    its wake): iterated Hamming predictor-corrector for ``y' = rhs(t, y)`` with a fixed step.

    Parameters
    ----------
    rhs : callable
        ``rhs(t, y) -> ndarray``.
    y0 : array_like
        Initial state.
    dt : float
        Time step.
    tolerance : float
        Relative convergence tolerance of the corrector iteration.
    scale : array_like, optional
        Absolute scale of each component in the convergence test (default 1).
    max_iterations : int
        Corrector iterations per step before :class:`CorrectorDivergence` is raised.
    start : array_like, optional
        Known values at ``dt, 2 dt, 3 dt`` (shape ``(3, n)``), used instead of the starter.
    """

    def __init__(
        self,
        rhs: Callable[[float, np.ndarray], np.ndarray],
        y0: np.ndarray,
        dt: float,
        tolerance: float = 1e-12,
        scale: np.ndarray | None = None,
        max_iterations: int = 50,
        start: np.ndarray | None = None,
    ) -> None:
        self.rhs = rhs
        self.dt = float(dt)
        self.t = 0.0
        self.step_count = 0
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        y0 = np.asarray(y0, dtype=float)
        self.scale = np.ones_like(y0) if scale is None else np.asarray(scale, dtype=float)
        self.y_hist = np.zeros((4, y0.size))
        self.f_hist = np.zeros((3, y0.size))
        self.y_hist[0] = y0
        self.f_hist[0] = rhs(0.0, y0)
        self.pc_prev = np.zeros(y0.size)
        if start is not None:
            for y in np.asarray(start, dtype=float):
                self.t += self.dt
                self.step_count += 1
                push(self.y_hist, y)
                push(self.f_hist, rhs(self.t, y))

    @property
    def y(self) -> np.ndarray:
        return self.y_hist[0].copy()

    def step(self) -> int:
        """Advance one step; return the number of corrector iterations."""
        n, dt = self.step_count, self.dt
        t_new = self.t + dt
        predicted = np.empty_like(self.y_hist[0])
        predict(n, self.y_hist, self.f_hist, dt, predicted)
        iterate = np.empty_like(predicted)
        modify(n, predicted, self.pc_prev, iterate)
        corrected = np.empty_like(iterate)
        for iteration in range(1, self.max_iterations + 1):  # noqa: B007 (returned after the loop)
            correct(n, self.y_hist, self.f_hist, self.rhs(t_new, iterate), dt, corrected)
            if converged(corrected, iterate, self.scale, self.tolerance):
                break
            iterate = corrected.copy()
        else:
            raise CorrectorDivergence(f"corrector did not converge in {self.max_iterations} iterations at step {n + 1}")
        y_new = np.empty_like(corrected)
        final_value(n, predicted, corrected, y_new)
        self.pc_prev = predicted - corrected if n >= 3 else np.zeros_like(corrected)
        push(self.y_hist, y_new)
        push(self.f_hist, self.rhs(t_new, y_new))
        self.t, self.step_count = t_new, n + 1
        return iteration


def oscillator(t, y):
    return np.array([y[1], -y[0]])


def error_after(dt: float, t_end: float = 10.0) -> float:
    integ = HammingIntegrator(oscillator, [1.0, 0.0], dt, tolerance=1e-14)
    for _ in range(int(round(t_end / dt))):
        integ.step()
    return abs(integ.y[0] - np.cos(t_end))


def test_converges_and_is_at_least_third_order():
    # the self-starting Adams-Moulton steps (orders 2-4) bound the order at 3; Hamming itself is 4th
    errors = [error_after(dt) for dt in (0.2, 0.1, 0.05)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 2.8), orders


def test_hamming_part_is_fourth_order():
    # with exact starting values only Hamming's predictor-modifier-corrector acts
    errors = []
    for dt in (0.2, 0.1, 0.05):
        t = dt * np.arange(1, 4)
        integ = HammingIntegrator(
            oscillator, [1.0, 0.0], dt, tolerance=1e-14, start=np.column_stack([np.cos(t), -np.sin(t)])
        )
        for _ in range(int(round(10.0 / dt)) - 3):
            integ.step()
        errors.append(abs(integ.y[0] - np.cos(10.0)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.8), orders


def test_nonconvergence_is_reported():
    stiff = HammingIntegrator(lambda t, y: -50.0 * y, [1.0], 1.0, max_iterations=5)
    with pytest.raises(CorrectorDivergence):
        stiff.step()


def _solve_by_quasi_newton(matrix, offset, inverse_jacobian, max_iterations=50):
    """Iterate ``y = matrix @ y + offset`` with :func:`quasi_newton_iterate`; return (y, iterates)."""
    n = offset.size
    y, scale = np.zeros(n), np.ones(n)
    residual, last_residual, last_change = np.zeros(n), np.zeros(n), np.zeros(n)
    for iterations in range(1, max_iterations + 1):
        corrected = matrix @ y + offset
        if np.max(np.abs(corrected - y)) <= 1e-13:
            return corrected, iterations
        quasi_newton_iterate(
            y, corrected, scale, inverse_jacobian, residual, last_residual, last_change, iterations == 1
        )
    raise AssertionError("no convergence")


def test_quasi_newton_finds_a_slow_fixed_point_in_few_iterates():
    # a linear map contracting by 0.9: the plain iteration needs ~280 iterates for 1e-13,
    # Broyden's method at most 2 n on a linear problem
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    matrix = q @ np.diag([0.9, -0.5, 0.3, 0.1]) @ q.T
    offset = rng.normal(size=4)
    exact = np.linalg.solve(np.eye(4) - matrix, offset)
    y, iterations = _solve_by_quasi_newton(matrix, offset, -np.eye(4))
    np.testing.assert_allclose(y, exact, rtol=0, atol=1e-11)
    assert iterations <= 2 * 4 + 2, iterations


def test_quasi_newton_falls_back_to_the_plain_iteration_when_the_residual_grows():
    # an estimate that steps the wrong way grows the residual: the next iterate is the plain one,
    # the estimate is reset to -I, and the iteration still reaches the fixed point
    matrix = np.diag([0.2, 0.1])
    offset = np.array([1.0, -2.0])
    y, scale = np.zeros(2), np.ones(2)
    residual, last_residual, last_change = np.zeros(2), np.zeros(2), np.zeros(2)
    wrong = 5.0 * np.eye(2)
    quasi_newton_iterate(y, matrix @ y + offset, scale, wrong, residual, last_residual, last_change, True)
    corrected = matrix @ y + offset
    assert np.max(np.abs(corrected - y)) > np.max(np.abs(last_residual))  # the wrong step grew it
    quasi_newton_iterate(y, corrected, scale, wrong, residual, last_residual, last_change, False)
    np.testing.assert_array_equal(wrong, -np.eye(2))
    np.testing.assert_allclose(y, corrected, rtol=1e-15, atol=0)
    y, _ = _solve_by_quasi_newton(matrix, offset, 5.0 * np.eye(2))
    np.testing.assert_allclose(y, np.linalg.solve(np.eye(2) - matrix, offset), rtol=0, atol=1e-12)
