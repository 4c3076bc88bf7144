import math

import numpy as np
import pytest

from flutter_env.aero.kernels import (
    dipole_velocity,
    far_field_coefficients,
    far_field_velocity,
    induced_velocity,
    normal_influence,
    pair_velocity,
    vortex_velocity,
)


def test_point_vortex_is_clockwise_with_the_biot_savart_magnitude():
    u, w = vortex_velocity(0.0, 2.0, 0.0, 0.0, 1.0, 1e-4)  # point above a clockwise vortex
    assert u == pytest.approx(1.0 / (2 * math.pi * 2.0), rel=1e-15) and w == 0.0
    u, w = vortex_velocity(3.0, 0.0, 0.0, 0.0, 1.0, 1e-4)  # point downstream: downwash
    assert u == 0.0 and w == pytest.approx(-1.0 / (2 * math.pi * 3.0), rel=1e-15)


def test_core_is_lamb_oseen_and_vanishes_at_the_centre():
    core = 0.1
    r = 0.05
    u, _ = vortex_velocity(0.0, r, 0.0, 0.0, 1.0, core * core)
    assert u == pytest.approx((1 - math.exp(-((r / core) ** 2))) / (2 * math.pi * r), rel=1e-14)
    assert vortex_velocity(1.0, 1.0, 1.0, 1.0, 1.0, core * core) == (0.0, 0.0)
    # at six core radii and beyond the core changes nothing (exp(-36) is below round-off)
    for r in (0.6, 0.7):
        u, _ = vortex_velocity(0.0, r, 0.0, 0.0, 1.0, core * core)
        assert u == pytest.approx(1.0 / (2 * math.pi * r), rel=1e-15)


def test_images_make_the_ground_a_streamline(rng):
    xv, zv = rng.uniform(-5, 5, 30), rng.uniform(0.1, 3, 30)
    gamma = rng.normal(size=30)
    x = np.linspace(-10, 10, 101)
    z = np.zeros_like(x)
    u, w = np.zeros_like(x), np.zeros_like(x)
    induced_velocity(x, z, xv, zv, gamma, 30, 0.1, True, u, w)
    assert np.max(np.abs(w)) < 1e-15
    assert np.max(np.abs(u)) > 1e-2


def test_cored_kernel_is_used_wherever_points_come_close(rng):
    # the vectorised sum with its cored fix-up equals the scalar cored kernel pair by pair
    n = 40
    xv, zv, gamma = rng.uniform(0, 3, n), rng.uniform(0.02, 1, n), rng.normal(size=n)
    x, z = rng.uniform(0, 3, 60), rng.uniform(0.0, 1, 60)
    for ground in (False, True):
        u, w = np.zeros(60), np.zeros(60)
        induced_velocity(x, z, xv, zv, gamma, n, 0.2, ground, u, w)
        ur, wr = np.zeros(60), np.zeros(60)
        for i in range(60):
            for j in range(n):
                du, dw = pair_velocity(x[i], z[i], xv[j], zv[j], gamma[j], 0.04, ground)
                ur[i] += du
                wr[i] += dw
        np.testing.assert_allclose(u, ur, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(w, wr, rtol=1e-11, atol=1e-11)


def test_influence_matrix_is_the_induced_velocity_of_unit_vortices_bit_for_bit(rng):
    # the solver's matrix kernel repeats induced_velocity's arithmetic: equal to the last bit,
    # close pairs (inside the core) and a point on a vortex included
    n, m = 21, 20
    xv, zv = rng.uniform(0, 3, n), rng.uniform(0.05, 1, n)
    x, z = rng.uniform(0, 3, m), rng.uniform(0.0, 1, m)
    x[0], z[0] = xv[3], zv[3]
    nx, nz = math.sin(0.1), math.cos(0.1)
    for ground in (False, True):
        matrix = np.zeros((m, n))
        normal_influence(x, z, xv, zv, n, 0.2, ground, nx, nz, matrix)
        for j in range(n):
            u, w = np.zeros(m), np.zeros(m)
            induced_velocity(x, z, xv[j : j + 1], zv[j : j + 1], np.ones(1), 1, 0.2, ground, u, w)
            np.testing.assert_array_equal(matrix[:, j], u * nx + w * nz)
        # a point on vortex 3 gets nothing from it, only from its image
        assert (matrix[0, 3] != 0.0) if ground else (matrix[0, 3] == 0.0)


def test_vortices_as_their_own_targets_conserve_linear_impulse(rng):
    # sum Gamma_i v_i = 0 for free vortices: the impulse of the system is invariant
    n = 40
    xv, zv, gamma = rng.uniform(0, 10, n), rng.uniform(-2, 2, n), rng.normal(size=n)
    u, w = np.zeros(n), np.zeros(n)
    induced_velocity(xv, zv, xv, zv, gamma, n, 0.2, False, u, w)
    assert abs(np.dot(gamma, u)) < 1e-13 and abs(np.dot(gamma, w)) < 1e-13


def test_far_field_expansion_matches_direct_sum(rng):
    n = 300
    xv = rng.uniform(80, 400, n)  # a wake 4 to 20 chords behind a 20-element plate
    zv = rng.uniform(8, 12, n)
    gamma = rng.normal(size=n)
    x, z = np.linspace(-6, 14, 40), np.linspace(9, 11, 40)
    for ground in (False, True):
        coeffs = np.zeros(16, dtype=complex)
        none = np.zeros(n)
        far_field_coefficients(xv, zv, gamma, none, none, 0, n, 4.0, 10.0, ground, coeffs)
        u, w = np.zeros(40), np.zeros(40)
        far_field_velocity(x, z, 4.0, 10.0, coeffs, u, w)
        ur, wr = np.zeros(40), np.zeros(40)
        induced_velocity(x, z, xv, zv, gamma, n, 0.1, ground, ur, wr)
        scale = np.max(np.hypot(ur, wr))
        assert np.max(np.hypot(u - ur, w - wr)) < 1e-12 * scale + 1e-17


def test_dipole_velocity_is_the_complex_dipole_field_and_skips_its_own_point(rng):
    n, m = 30, 7
    x, z = rng.normal(size=n) * 10, rng.uniform(1, 10, n)
    xe, ze = rng.normal(size=m) * 10, rng.uniform(1, 10, m)
    x[:m], z[:m] = xe, ze  # points on the dipoles too
    dx, dz = rng.normal(size=m), rng.normal(size=m)
    for ground in (False, True):
        u, w = np.zeros(n), np.zeros(n)
        dipole_velocity(x, z, xe, ze, dx, dz, ground, u, w)
        expected = np.zeros(n, dtype=complex)  # u - i w
        p = x + 1j * z
        for j in range(m):
            d = complex(dx[j], dz[j])
            q = p - complex(xe[j], ze[j])
            own = q == 0
            expected += np.where(own, 0.0, 1j * d / (2 * np.pi * np.where(own, 1.0, q) ** 2))
            if ground:
                expected -= 1j * d.conjugate() / (2 * np.pi * (p - complex(xe[j], -ze[j])) ** 2)
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(w))
        np.testing.assert_allclose(u - 1j * w, expected, rtol=1e-12, atol=1e-14)


def _group_errors(rng_seed: int, distance: float) -> dict[str, float]:
    rng = np.random.default_rng(rng_seed)
    xg, zg = distance + rng.uniform(0, 4, 8), rng.uniform(9.5, 10.5, 8)
    gg = rng.normal(size=8)
    xe, ze = xg.mean(), zg.mean()
    dipole = np.sum(gg * ((xg - xe) + 1j * (zg - ze)))
    x, z = np.linspace(-6, 14, 20), np.full(20, 10.0)
    ur, wr = np.zeros(20), np.zeros(20)
    induced_velocity(x, z, xg, zg, gg, 8, 0.1, False, ur, wr)  # images would add a power of decay
    errors = {}
    for name, d in (("monopole", 0j), ("dipole", dipole)):
        coeffs = np.zeros(16, dtype=complex)
        far_field_coefficients(
            np.array([xe]),
            np.array([ze]),
            np.array([gg.sum()]),
            np.array([d.real]),
            np.array([d.imag]),
            0,
            1,
            4.0,
            10.0,
            False,
            coeffs,
        )
        u, w = np.zeros(20), np.zeros(20)
        far_field_velocity(x, z, 4.0, 10.0, coeffs, u, w)
        errors[name] = np.max(np.hypot(u - ur, w - wr))
    return errors


def test_merged_group_with_dipole_is_second_order_accurate():
    # a group of 8 vortices over 4 units replaced by one element: with its dipole moment the error
    # is the quadrupole's field, ~ distance^-3; without it the dipole's, ~ distance^-2
    near, far = _group_errors(7, 200.0), _group_errors(7, 400.0)
    assert near["dipole"] < 0.1 * near["monopole"]
    assert 2.6 < np.log2(near["dipole"] / far["dipole"]) < 3.4
    assert 1.6 < np.log2(near["monopole"] / far["monopole"]) < 2.4
