"""Gusts and turbulence against Kussner, Sears, linearity, the ground's impermeability and the spectra."""

import math

import numpy as np
import pytest
from scipy.signal import welch

from flutter_env import Flow, InitialState, Simulation
from flutter_env.aero.gusts import gust_field, turbulence_psd
from flutter_env.params import OneMinusCosineGust, SharpEdgedGust, SinusoidalGust, Turbulence
from flutter_env.stability import sinusoidal_gust_lift
from flutter_env.theodorsen import kussner_function, sears_function

# the steady lift of a plate at H = 0.5 over that far from the ground (tests/test_uvlm.py: image theory)
GROUND_FACTOR_H05 = 1.1908


def held(gust, n_elements: int = 20, height: float | None = None) -> Simulation:
    """A rigid plate held level (prescribed motion) in the gust."""
    flow = Flow(n_elements=n_elements, height=height, initial=InitialState(theta=0.0), gust=gust)
    return Simulation(flow=flow, motion=lambda s: (0.0, 0.0, 0.0, 0.0))


def kussner_errors(n_elements: int) -> tuple[np.ndarray, np.ndarray]:
    history = held(SharpEdgedGust(0.01), n_elements).run(int(30 * n_elements / 2))
    s = history.s[1:]
    return s, history.cn[1:] / (2 * math.pi * 0.01) / kussner_function(s) - 1


@pytest.mark.slow
def test_kussner_lift_matches_the_exact_function():
    s20, e20 = kussner_errors(20)
    # at N_el = 20: within 1.3 % for every s >= 2 but the one step at s = 2.00, when the front
    # crosses the last control point beside the Kutta edge (4.4 %, a one-sample spike); 0.5 %
    # from s = 4
    after = s20 > 2.0 + 1e-9
    assert np.max(np.abs(e20[after])) < 0.013
    assert np.max(np.abs(e20[s20 >= 2.0])) < 0.05
    assert np.max(np.abs(e20[s20 >= 4.0])) < 0.005


@pytest.mark.slow
def test_kussner_error_is_first_order_in_n_el():
    s20, e20 = kussner_errors(20)
    s40, e40 = kussner_errors(40)
    for low in (2.0, 2.2, 4.0):
        assert np.max(np.abs(e40[s40 >= low])) < 0.6 * np.max(np.abs(e20[s20 >= low]))


@pytest.mark.slow
def test_kussner_function_against_direct_quadrature():
    k = np.linspace(1e-7, 200.0, 1_000_001)
    integrand = np.real(sears_function(k) * np.exp(-1j * k)) / k
    for s in (0.5, 2.0, 10.0):
        direct = 2 / math.pi * np.trapezoid(integrand * np.sin(k * s), k)
        assert kussner_function(s) == pytest.approx(direct, abs=2e-4)
    assert kussner_function(0.0) == 0.0 and kussner_function(200.0) == pytest.approx(1.0, abs=0.01)


def sears_errors(k: float, n_elements: int) -> tuple[float, float]:
    """Lift amplitude (relative) and phase (deg) errors against ``2 pi S(k)``, the gust's phase
    referred to the mid-chord."""
    ratio = sinusoidal_gust_lift(k, n_elements=n_elements) / (2 * math.pi * sears_function(k))
    return abs(ratio) - 1, math.degrees(np.angle(ratio))


@pytest.mark.parametrize("k", [pytest.param(k, marks=pytest.mark.slow) for k in (0.1, 0.5)] + [1.0])  # long periods
def test_sears_lift_amplitude_and_phase(k):
    amplitude, phase = sears_errors(k, 20)
    assert abs(amplitude) < 0.03 and abs(phase) < 3.0


@pytest.mark.slow
@pytest.mark.parametrize("k", [0.5, 1.0])  # where the error is not already at the fit's noise
def test_sears_error_is_first_order_in_n_el(k):
    coarse, fine = sears_errors(k, 20), sears_errors(k, 40)
    assert abs(fine[0]) < 0.6 * abs(coarse[0]) and abs(fine[1]) < 0.6 * abs(coarse[1])


def test_weak_gust_response_superposes_linearly():
    def run(angle):
        flow = Flow(reduced_speed=1.7, initial=InitialState(theta=0.0), gust=OneMinusCosineGust(angle, 2.0))
        return Simulation(flow=flow).run(2000)

    one, two = run(1e-4), run(2e-4)
    for name in ("theta", "h", "cn"):
        a, b = getattr(one, name), getattr(two, name)
        assert np.max(np.abs(b - 2 * a)) < 1e-6 * np.max(np.abs(2 * a))


def test_one_minus_cosine_response_below_flutter_decays():
    flow = Flow(reduced_speed=1.7, initial=InitialState(theta=0.0), gust=OneMinusCosineGust(0.02, 2.0))
    history = Simulation(flow=flow).run(8000)
    peak = np.max(np.abs(history.theta))
    assert peak > 0.005  # the gust does move the plate
    assert np.max(np.abs(history.theta[-1000:])) < 0.05 * peak


@pytest.mark.parametrize("gust", [OneMinusCosineGust(0.02, 1.0), SinusoidalGust(0.02, 0.3), Turbulence(0.02, 4.0)])
def test_ground_stays_impermeable_with_the_gust(gust):
    sim = Simulation(flow=Flow(reduced_speed=1.8, height=0.5, initial=InitialState(theta=0.0), gust=gust))
    x = np.linspace(-2.0, 10.0, 121)
    for _ in range(4):
        sim.run(150)
        u_gust, w_gust = sim.gust_velocity(x, np.zeros_like(x))
        _, w_vortices = sim.induced_velocity(x, np.zeros_like(x))
        assert np.max(np.abs(w_gust + w_vortices)) < 1e-15
    assert np.max(np.abs(u_gust)) > 1e-3  # the blocked updraft turns along the ground


def test_ground_gust_is_divergence_free_and_reaches_free_air_far_above():
    from flutter_env.aero.gusts import gust_at

    # a short gust (0.5 chord, mean content M = angle * H_g) seen from up to 3 chords (60 elements)
    angle, n = 0.01, 20
    gust = OneMinusCosineGust(angle, 0.25)
    near, far = gust_field(gust, n, 6.0, 2.0), gust_field(gust, n, 6.0, None)
    moment = angle * 0.25 * n  # integral of w_g over the gust, in element lengths
    xs = np.linspace(-12.0, 0.0, 49)
    t = 10.0  # the gust (10 elements long) then lies over these points
    deviation = {}
    for z in (25.0, 50.0):
        high = np.array([gust_at(near, x, z, t)[1] for x in xs])
        free = np.array([gust_at(far, x, z, t)[1] for x in xs])
        deviation[z] = np.max(np.abs(high - free))
        # far above the gust the image's share is that of a line source: M / (pi z)
        assert deviation[z] == pytest.approx(moment / (math.pi * z), rel=0.1)
    assert deviation[50.0] < 0.55 * deviation[25.0]  # the free-air gust is reached as 1/z
    # incompressible: du/dX + dw/dZ = 0, by centred differences off the table's nodes
    h, gradient = 0.5, angle / 10.0  # the gust's velocity gradient scale: its angle over its length
    rates = []
    for x in xs[::3]:
        dudx = (gust_at(near, x + h, 10.2, t)[0] - gust_at(near, x - h, 10.2, t)[0]) / (2 * h)
        dwdz = (gust_at(near, x, 10.2 + h, t)[1] - gust_at(near, x, 10.2 - h, t)[1]) / (2 * h)
        assert abs(dudx + dwdz) < 0.02 * gradient
        rates.append(abs(dwdz))
    assert max(rates) > 0.1 * gradient  # the derivatives themselves are not negligible


def test_sharp_edged_gust_over_the_ground_matches_its_closed_form():
    # w = w0 [H(eta) - 1/2 - arctan(eta / z) / pi]: the step minus its Poisson-kernel average
    from flutter_env.aero.gusts import gust_at

    angle, n, s_ea = 0.01, 20, 6.0
    field = gust_field(SharpEdgedGust(angle), n, s_ea, 0.5)
    front = -s_ea  # the front reaches the leading edge at t = 0
    t = 100.0
    for z in (2.0, 10.0, 25.0):
        for eta in (-30.0, -5.0, -0.6, 0.6, 5.0, 30.0):
            x = front - eta + t
            expected = angle * ((eta > 0) - 0.5 - math.atan(eta / z) / math.pi)
            assert gust_at(field, x, z, t)[1] == pytest.approx(expected, abs=2e-3 * angle)


def test_periodic_and_finite_ground_fields_agree():
    # the Fourier route (periodic gusts) and the Poisson-kernel route (finite gusts) are one field
    from flutter_env.aero.gusts import _finite_ground_field, _periodic_ground_field

    d, z = 0.25, np.array([0.0, 2.0, 10.0])
    eta = np.arange(4096) * d

    def shape(e):
        return np.sin(2 * math.pi * e / (256 * d)) * np.exp(-(((e - eta.mean()) / 120.0) ** 2))

    w_p, u_p = _periodic_ground_field(shape(eta), d, z)
    w_f, u_f = _finite_ground_field(shape(eta), shape(eta + 0.5 * d), d, z)
    middle = slice(1000, 3000)
    # above the ground (the plate never sits on it) they agree to 0.2 % of the gust's amplitude
    np.testing.assert_allclose(w_f[1:, middle], w_p[1:, middle], atol=2e-3)
    np.testing.assert_allclose(u_f[1:, middle], u_p[1:, middle], atol=2e-3)


def _lift_amplitude(k: float, height: float | None) -> float:
    return abs(sinusoidal_gust_lift(k, angle=0.001, height=height, periods=6.0, settle=3.0))


@pytest.mark.slow
def test_near_ground_lift_per_local_gust_exceeds_free_air_and_tends_to_the_steady_factor():
    ratios = []
    for k in (0.05, 0.1, 0.2):
        local = 1.0 - math.exp(-2 * k * 0.5)  # the vertical gust left at H = 0.5 (wavenumber 2k per chord)
        ratios.append(_lift_amplitude(k, 0.5) / (local * _lift_amplitude(k, None)))
    assert all(r > 1.0 for r in ratios)  # above the free-air lift, per unit of the local gust
    assert ratios[0] < ratios[1] < ratios[2]  # and falling toward the steady ground effect as k -> 0
    assert ratios[0] == pytest.approx(GROUND_FACTOR_H05, rel=0.1)


@pytest.mark.parametrize("spectrum", ["dryden", "von_karman"])
def test_turbulence_spectrum_matches_its_psd(spectrum):
    turbulence = Turbulence(0.05, scale_length=4.0, spectrum=spectrum, seed=3, length=4096.0)
    n = 20
    field = gust_field(turbulence, n, 6.0, None)
    w = field.w[0, :-1]
    d_chords = field.d_eta / n
    freq, psd = welch(w, fs=1.0 / d_chords, nperseg=32768)  # cycles per chord, one-sided
    omega = 2 * math.pi * freq
    reference = turbulence_psd(omega, turbulence) * 2 * math.pi  # per cycle/chord
    # a decade around the spectrum's knee 1/L, in bands of a fifth of a decade (Welch's scatter
    # averages out within a band)
    edges = np.geomspace(0.3, 3.0, 6) / turbulence.scale_length
    for low, high in zip(edges[:-1], edges[1:]):
        band = (omega >= low) & (omega < high)
        assert np.mean(psd[band]) == pytest.approx(np.mean(reference[band]), rel=0.1)
    # the variance is the spectrum's integral up to the shortest wavelength synthesised
    from scipy.integrate import quad

    from flutter_env.aero.gusts import SHORTEST_WAVELENGTH

    cutoff = 2 * math.pi / SHORTEST_WAVELENGTH * n  # rad per chord
    variance = quad(lambda o: float(turbulence_psd(o, turbulence)), 0.0, cutoff, limit=200)[0]
    assert np.std(w) == pytest.approx(math.sqrt(variance), rel=0.02)
    assert 0.9 * 0.05 < np.std(w) < 0.05  # most of the intensity is resolved


def test_turbulence_is_reproducible_from_its_seed():
    make = lambda seed: gust_field(Turbulence(0.02, seed=seed), 20, 6.0, 0.5)  # noqa: E731
    a, b, c = make(1), make(1), make(2)
    np.testing.assert_array_equal(a.w, b.w)
    np.testing.assert_array_equal(a.u, b.u)
    assert not np.array_equal(a.w, c.w)
    runs = []
    for _ in range(2):
        flow = Flow(reduced_speed=1.8, height=0.5, initial=InitialState(theta=0.0), gust=Turbulence(0.02, seed=1))
        runs.append(Simulation(flow=flow).run(500).theta)
    np.testing.assert_array_equal(*runs)


def test_kelvin_holds_in_turbulence():
    flow = Flow(reduced_speed=1.8, height=0.5, initial=InitialState(theta=0.0), gust=Turbulence(0.03, 2.0))
    sim = Simulation(flow=flow)
    for _ in range(400):
        sim.step()
        assert abs(sim.total_circulation) < 1e-13 * np.abs(sim.bound_circulation).sum()


def test_gust_velocity_can_be_queried_at_any_time():
    sim = held(OneMinusCosineGust(0.01, 1.0), 20)
    leading_edge = np.array([-0.3])  # the Table 1 plate's elastic axis is 0.3 c behind it
    # the gust is 2 chords (4 semichords) long: at its middle, s = 2, the full angle
    assert sim.gust_velocity(leading_edge, np.zeros(1), s=2.0)[1][0] == pytest.approx(0.01)
    assert sim.gust_velocity(leading_edge, np.zeros(1), s=5.0)[1][0] == 0.0  # it has passed
    assert sim.gust_velocity(leading_edge, np.zeros(1))[1][0] == 0.0  # now (s = 0): at the front


def test_gusts_reject_impossible_parameters():
    with pytest.raises(ValueError, match="angle"):
        SharpEdgedGust(0.5)
    with pytest.raises(ValueError, match="gradient_length"):
        OneMinusCosineGust(0.01, 0.0)
    with pytest.raises(ValueError, match="spectrum"):
        Turbulence(0.01, spectrum="kaimal")
    with pytest.raises(ValueError, match="seed"):
        Turbulence(0.01, seed=-1)
    with pytest.raises(TypeError, match="gust"):
        Flow(gust=0.01)
