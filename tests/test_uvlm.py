"""The aerodynamic model against analytic theory: Wagner, Theodorsen, ground images."""

import math

import numpy as np
import pytest

from flutter_env import Flow, Simulation, WakeSettings
from flutter_env.validation import (
    LINEAR_IMAGE_THEORY,
    WAGNER_ANGLE,
    fixed_plate,
    harmonic_errors,
    steady_lift_ratio,
    wagner_errors,
)

ALPHA = WAGNER_ANGLE


def test_wagner_function_within_one_percent_at_20_elements():
    errors = wagner_errors(20)
    for s in (2, 4, 10, 20, 50):
        assert abs(errors[s]) < 0.01, (s, errors[s])


def test_wagner_error_converges_at_first_order():
    coarse, fine = wagner_errors(20), wagner_errors(40)
    for s in (1, 2, 4):
        assert 1.7 < coarse[s] / fine[s] < 2.3


def test_steady_lift_tends_to_two_pi_alpha():
    sim = fixed_plate(ALPHA, 20)
    history = sim.run(2000)
    s, cl = history.s, history.cn
    # Wagner's tail is 1 - O(1/s): extrapolate C_l = C_inf - B/s from s = 100 and 200
    i1, i2 = np.searchsorted(s, [100.0, 200.0])
    c_inf = (s[i2] * cl[i2] - s[i1] * cl[i1]) / (s[i2] - s[i1])
    assert c_inf == pytest.approx(2 * math.pi * ALPHA, rel=2e-3)
    # lift grows monotonically, up to the quadrupole error of far-wake merges (~1e-5 of C_l)
    assert np.all(np.diff(cl[5:]) > -1e-5 * cl[6:])


@pytest.mark.parametrize("kind", ["pitch", "plunge"])
@pytest.mark.parametrize("k", [pytest.param(0.1, marks=pytest.mark.slow), 0.5, 1.0])  # k = 0.1: 6 long periods
def test_harmonic_loads_match_theodorsen(kind, k):
    # at N_el = 40 the lift is within 0.8 % and 0.25 deg of Theodorsen for k <= 1 and the moment
    # within 2.0 % and 1.8 deg (it converges at first order, see the next test)
    cl_amp, cl_phase, cm_amp, cm_phase = harmonic_errors(kind, k, 40)
    assert abs(cl_amp) < 0.01 and abs(cl_phase) < 0.5
    assert abs(cm_amp) < 0.025 and abs(cm_phase) < 2.0


def test_harmonic_moment_error_converges():
    coarse = harmonic_errors("plunge", 1.0, 20)
    fine = harmonic_errors("plunge", 1.0, 40)
    assert abs(fine[2]) < 0.6 * abs(coarse[2]) and abs(fine[3]) < 0.6 * abs(coarse[3])


def test_ground_plane_has_zero_normal_velocity():
    sim = Simulation(flow=Flow(reduced_speed=1.95, height=0.5))
    for _ in range(300):
        sim.step()
    x = np.linspace(-2.0, 20.0, 200)
    u, w = sim.induced_velocity(x, np.zeros_like(x), free_stream=True)
    assert np.max(np.abs(w)) < 1e-15
    assert np.min(u) > 0.5  # the stream still flows along the ground


def test_steady_lift_rises_as_height_falls():
    lifts = [steady_lift_ratio(h) for h in (2.0, 1.0, 0.5, 0.25)]
    assert np.all(np.diff(lifts) > 0)
    assert lifts[0] > 1.0


@pytest.mark.parametrize("height", sorted(LINEAR_IMAGE_THEORY))
def test_linear_ground_effect_matches_image_theory(height):
    assert steady_lift_ratio(height, 20) == pytest.approx(LINEAR_IMAGE_THEORY[height], rel=0.01)


def test_wake_vortices_carry_the_shed_circulation_unchanged():
    sim = Simulation(flow=Flow(reduced_speed=2.0, n_elements=10), wake=WakeSettings(free_length=2.0, length=2.0))
    shed = []
    for _ in range(30):
        sim.step()
        shed.append(sim.shed_circulation)
    # the newest wake vortex is the one shed a step earlier; older ones keep their strength
    np.testing.assert_array_equal(sim.wake_circulation[-10:], shed[-11:-1])
