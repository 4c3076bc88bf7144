import numpy as np
import pytest

from flutter_env.integrator import CorrectorDivergence, HammingIntegrator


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
