"""The moving far wake of free air: the plate and the free wake feel it (and the older free
vortices) through expansions as through direct sums, and it makes the large-amplitude limit
cycle independent of the free length."""

import numpy as np
import pytest

from flutter_env import Flow, InitialState, Simulation, WakeSettings
from flutter_env.aero.kernels import dipole_velocity, far_field_velocity, induced_velocity
from flutter_env.aero.uvlm import _feel, direct_wake_size
from flutter_env.analysis import lco_amplitude

# the far-wake table's protocol (docs/validation.md): V_c(uncut) + 0.05 from theta0 = 0.2
FAR, NEAR = (2.1526, None), (1.9544, 0.5)


def developed(height: float | None, steps: int = 1500, **wake) -> Simulation:
    speed = FAR[0] if height is None else NEAR[0]
    flow = Flow(reduced_speed=speed, height=height, initial=InitialState(theta=0.2))
    sim = Simulation(flow=flow, wake=WakeSettings(**wake))
    sim.run(steps)
    return sim


def _direct(sim: Simulation, x: np.ndarray, z: np.ndarray, elements: slice) -> tuple[np.ndarray, np.ndarray]:
    """Velocity at (x, z) of the wake ``elements`` (vortices and dipoles), summed directly."""
    wake, config = sim._state.wake, sim.config
    xs, zs, gs = wake.x[elements], wake.z[elements], wake.gamma[elements]
    u, w = np.zeros_like(x), np.zeros_like(x)
    induced_velocity(x, z, xs, zs, gs, xs.size, config.core_radius, config.ground, u, w)
    dipole_velocity(x, z, xs, zs, wake.dipole_x[elements], wake.dipole_z[elements], config.ground, u, w)
    return u, w


@pytest.mark.parametrize("height", [None, 0.5])
def test_the_plate_feels_the_older_wake_through_the_expansion_as_through_direct_sums(height):
    sim = developed(height)
    config, state, k = sim.config, sim._state, sim.wake_size
    n_direct = direct_wake_size(config, state.wake, min(k, config.n_free_max), state.far.centre)
    assert 0 < n_direct < config.n_free_max  # the oldest free vortices act through the expansion
    x, z = (sim.plate_points(41) * sim.n_elements).T.copy()
    u, w = _direct(sim, x, z, slice(k - n_direct, k))
    far_field_velocity(x, z, state.far.centre[0], state.far.centre[1], state.far.coefficients, u, w)
    ur, wr = _direct(sim, x, z, slice(0, k))
    far = state.far
    core, ground = config.core_radius, config.ground
    induced_velocity(x, z, far.residual_x, far.residual_z, far.residual_gamma, 1, core, ground, ur, wr)
    assert np.max(np.hypot(u - ur, w - wr)) < 1e-12 * np.max(np.hypot(ur, wr))


def test_the_free_wake_feels_the_moving_wake_through_its_expansion_as_through_direct_sums():
    sim = developed(None)
    config, wake, k = sim.config, sim._state.wake, sim.wake_size
    first_free = k - config.n_free_max
    first_moving = int(np.argmax(wake.age[:first_free] <= config.max_moving_age))
    moving = slice(first_moving, first_free)
    fx, fz = wake.x[first_free:k].copy(), wake.z[first_free:k].copy()
    u, w = np.zeros_like(fx), np.zeros_like(fx)
    n_far = _feel(config, wake, first_moving, first_free, fx, fz, u, w, sim._work)
    assert 0 < n_far < first_free - first_moving  # both paths are taken
    ur, wr = _direct(sim, fx, fz, moving)
    # the expansion's terms fall off as 1/3^k: 16 of them are exact to ~1e-8 of the far part
    assert np.max(np.hypot(u - ur, w - wr)) < 1e-7 * np.max(np.hypot(ur, wr))


def test_the_wake_moves_behind_the_free_part_in_free_air_only():
    def record(height, **wake):
        sim = developed(height, steps=300, **wake)
        return sim.wake_positions

    np.testing.assert_array_equal(record(0.5), record(0.5, moving_length=None))
    assert not np.array_equal(record(None), record(None, moving_length=None))


def _lco(case: tuple[float, float | None], **wake) -> float:
    speed, height = case
    flow = Flow(reduced_speed=speed, height=height, initial=InitialState(theta=0.2))
    sim = Simulation(flow=flow, wake=WakeSettings(**wake))
    return lco_amplitude(sim.run(8000).theta)[0]


@pytest.mark.slow
@pytest.mark.parametrize("case", [FAR, NEAR], ids=["free air", "H = 0.5"])
def test_the_lco_amplitude_changes_by_less_than_0_3_percent_from_free_length_4_to_8_chords(case):
    assert abs(_lco(case, free_length=4.0) / _lco(case, free_length=8.0) - 1) < 3e-3


@pytest.mark.slow
def test_a_wake_frozen_right_behind_4_free_chords_misses_the_free_air_amplitude_by_percents():
    # the treatment before the moving wake: what the test above would catch
    frozen = {"moving_length": None}
    assert abs(_lco(FAR, free_length=4.0, **frozen) / _lco(FAR, free_length=8.0, **frozen) - 1) > 1e-2


@pytest.mark.slow
def test_holding_the_moving_wake_for_4_steps_agrees_with_refreshing_it_every_step():
    assert abs(_lco(FAR, moving_refresh=4) / _lco(FAR, moving_refresh=1) - 1) < 1e-3
