"""The plate's equations of motion: derivation, in vacuo dynamics, damping, control input."""

import math

import numpy as np
import pytest

from flutter_env import Flow, InitialState, Plate, Simulation, SolverSettings
from flutter_env.analysis import matrix_pencil
from flutter_env.structure import (
    control_influence,
    structural_coefficients,
    structural_rhs,
)
from flutter_env.validation import energy_drift, in_vacuo_frequencies

IN_VACUO = SolverSettings(aerodynamics=False)


def notes_rhs(y, cn, cm, plate, v, n):
    """The explicit dimensionless Eqs. (3)-(4) as corrected in NOTES.md (independent transcription)."""
    h, hd, th, thd = y
    x0, r2, s2, pm = plate.x0, plate.r2, plate.sigma**2, math.pi * plate.mu
    c, s = math.cos(th), math.sin(th)
    d = r2 - x0**2 * c**2
    hdd = (
        (n / 2) * x0 * r2 * s * thd**2
        - (4 / n**2) * (s2 / v**2) * r2 * h
        + (2 / n) / v**2 * x0 * r2 * c * th
        - (2 / n) / pm * r2 * cn * c
        - (4 / n) / pm * x0 * cm * c
    ) / d
    thdd = (
        -(x0**2) * c * s * thd**2
        + (8 / n**3) * (s2 / v**2) * x0 * c * h
        - (4 / n**2) / v**2 * r2 * th
        + (4 / n**2) / pm * x0 * cn * c**2
        + (8 / n**2) / pm * cm
    ) / d
    return np.array([hd, hdd, thd, thdd])


def test_rhs_matches_the_corrected_paper_equations(rng):
    plate = Plate()
    for _ in range(20):
        n, v = int(rng.integers(4, 60)), float(rng.uniform(0.5, 4))
        y = rng.normal(size=4) * np.array([n / 4, 0.1, 0.3, 0.02])
        cn, cm = rng.normal(size=2)
        out = np.empty(4)
        structural_rhs(y, cn, cm, 0.0, structural_coefficients(plate, v, n, True), out)
        np.testing.assert_allclose(out, notes_rhs(y, cn, cm, plate, v, n), rtol=1e-12, atol=1e-15)


def test_control_enters_beside_the_aerodynamic_moment(rng):
    k = structural_coefficients(Plate(), 2.0, 20, True)
    y = np.array([1.0, 0.01, 0.2, 0.003])
    with_control, without, influence = np.empty(4), np.empty(4), np.empty(4)
    structural_rhs(y, 0.3, 0.02, 0.05, k, with_control)
    structural_rhs(y, 0.3, 0.07, 0.0, k, without)  # the same as C_m + control
    np.testing.assert_allclose(with_control, without, rtol=1e-14)
    structural_rhs(y, 0.3, 0.02, 0.0, k, without)
    control_influence(y, k, influence)
    np.testing.assert_allclose(with_control, without + 0.05 * influence, rtol=1e-13)


def test_in_vacuo_motion_has_the_coupled_natural_frequencies():
    fitted, expected, rate = in_vacuo_frequencies(Plate())
    np.testing.assert_allclose(fitted, expected, rtol=1e-6)
    assert rate < 1e-7


@pytest.mark.parametrize("cubic", [0.0, 3.0])
def test_in_vacuo_energy_is_conserved_at_large_amplitude(cubic):
    # Hamming's method is not symplectic: the drift is its truncation error, 4th order in the step
    plate = Plate(plunge_cubic=cubic, pitch_cubic=cubic)
    coarse, fine = energy_drift(plate, 20), energy_drift(plate, 40)
    assert coarse < 1e-4
    assert coarse / fine > 10.0


def test_viscous_damping_decays_at_its_ratio():
    # no inertial coupling (x0 = 0): the plunge mode decays as exp(-zeta omega_h t)
    zeta, v = 0.02, 2.0
    plate = Plate(x0=0.0, plunge_damping=zeta)
    sim = Simulation(plate, Flow(reduced_speed=v, initial=InitialState(h=0.05, theta=0.0)), solver=IN_VACUO)
    history = sim.run(8000)
    fit = matrix_pencil(history.h, 0.1, n_modes=1)
    omega_h = plate.sigma / v
    assert fit.rate[0] == pytest.approx(-zeta * omega_h, rel=1e-4)
    assert fit.omega[0] == pytest.approx(omega_h * math.sqrt(1 - zeta**2), rel=1e-5)


def test_constant_control_moment_sets_the_static_pitch():
    v, control = 2.0, 0.01
    plate = Plate(pitch_damping=0.2, plunge_damping=0.2)
    sim = Simulation(plate, Flow(reduced_speed=v, initial=InitialState(theta=0.0)), solver=IN_VACUO)
    sim.run(20000, control_moment=control)
    # K_theta theta = M: theta = 2 V^2 C / (pi mu r^2)
    assert sim.state[2] == pytest.approx(2 * v**2 * control / (math.pi * plate.mu * plate.r2), rel=1e-4)
    assert sim.state[0] == pytest.approx(0.0, abs=1e-7)
