import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.special import kv

from flutter_env import Plate
from flutter_env.theodorsen import flutter_solution, harmonic_loads, theodorsen_function, vg_analysis


def test_theodorsen_function_matches_modified_bessel_form():
    # C(k) = K1(ik) / (K0(ik) + K1(ik)), the paper's form, independent of the Hankel form used
    k = np.array([0.05, 0.1, 0.388, 1.0, 3.0])
    c_bessel = kv(1, 1j * k) / (kv(0, 1j * k) + kv(1, 1j * k))
    np.testing.assert_allclose(theodorsen_function(k), c_bessel, rtol=1e-12)


def test_theodorsen_function_limits():
    assert abs(theodorsen_function(1e-6) - 1.0) < 1e-4
    assert abs(theodorsen_function(200.0) - 0.5) < 1e-3
    # tabulated (Bisplinghoff et al.): C(0.5) = 0.5979 - 0.1507 i
    assert abs(theodorsen_function(0.5) - (0.5979 - 0.1507j)) < 2e-4


def test_table_1_flutter_point_matches_paper():
    sol = flutter_solution(Plate())
    assert sol.k == pytest.approx(0.388, abs=5e-4)
    assert sol.omega_ratio == pytest.approx(1.23, abs=5e-3)
    assert sol.V_c == pytest.approx(2.09, abs=5e-3)
    assert sol.V_c == pytest.approx(1.0 / (sol.k * sol.omega_ratio), rel=1e-12)


def test_flutter_point_is_a_zero_of_the_vg_damping():
    sol = flutter_solution(Plate())
    data = vg_analysis(Plate(), np.array([sol.k]))
    assert np.min(np.abs(data.damping)) < 1e-9


def test_critical_speed_is_lowest_near_x0_0_2():
    x0 = np.round(np.arange(0.05, 0.41, 0.05), 2)
    speeds = np.array([flutter_solution(Plate(x0=float(x))).V_c for x in x0])
    assert 0.15 <= x0[np.argmin(speeds)] <= 0.25


def test_quasi_steady_limit_of_harmonic_loads():
    # k -> 0: C_l -> 2 pi alpha, and the moment about the elastic axis -> 2 pi alpha (a + 1/2) / 2
    cl, cm = harmonic_loads(1e-6, a=-0.4, pitch=0.01)
    assert cl == pytest.approx(2 * np.pi * 0.01, rel=1e-4)
    assert cm == pytest.approx(np.pi * 0.1 * 0.01, rel=1e-3)


def test_cli_prints_json():
    out = subprocess.run(
        [sys.executable, "-m", "flutter_env.theodorsen", "--json", "--x0", "0.25"],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(out.stdout)
    assert set(data) == {"V_c", "k", "omega_ratio"}
    assert "Warning" not in out.stderr  # e.g. runpy's "found in sys.modules" when the package imports it
    assert data["V_c"] == pytest.approx(flutter_solution(Plate(x0=0.25)).V_c)


def test_cli_rejects_impossible_plate():
    out = subprocess.run([sys.executable, "-m", "flutter_env.theodorsen", "--mu", "-1"], capture_output=True, text=True)
    assert out.returncode != 0 and "mu" in out.stderr


def test_mass_balanced_plate_has_no_flutter_point():
    # with the centre of mass 0.2 semichords ahead of the elastic axis the only sign change of g
    # is a pole (a root's real part through zero, 1/(k ratio) -> 1e7), not a flutter point
    plate = Plate(x0=-0.2)
    data = vg_analysis(plate, np.geomspace(0.02, 5.0, 800))
    changes = np.nonzero(np.diff(np.sign(data.damping), axis=0))
    assert changes[0].size >= 1  # the sign change is there ...
    assert np.all(np.abs(data.damping[changes]) > 1.0)  # ... but across a pole, not a zero
    with pytest.raises(ValueError, match="no flutter"):
        flutter_solution(plate)
