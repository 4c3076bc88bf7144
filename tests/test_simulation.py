"""The simulation object: Kelvin's theorem, determinism, snapshots, bounded memory, failures."""

import math

import numpy as np
import pytest

from flutter_env import Flow, InitialState, Simulation, SimulationError, SolverSettings, WakeSettings


def near_ground(**kwargs) -> Simulation:
    return Simulation(flow=Flow(reduced_speed=1.95, height=0.5, initial=InitialState(theta=0.1)), **kwargs)


@pytest.mark.parametrize("height", [None, 0.5])
def test_kelvin_total_circulation_is_zero_every_step(height):
    # a short wake so that merging and the residual vortex are exercised too
    sim = Simulation(flow=Flow(reduced_speed=2.0, height=height), wake=WakeSettings(free_length=2.0, length=10.0))
    scale = abs(sim.bound_circulation.sum())
    for _ in range(600):
        sim.step()
        assert abs(sim.total_circulation) < 1e-13 * scale
    assert sim.residual_vortex[2] != 0.0 and np.any(sim.wake_weights > 1)


def run_record(sim: Simulation, n: int) -> np.ndarray:
    rows = []
    for i in range(n):
        sim.step(0.002 * math.sin(0.1 * i))
        rows.append((*sim.state, sim.cn, sim.cm))
    return np.array(rows)


def test_same_inputs_give_the_same_bits():
    a, b = near_ground(), near_ground()
    np.testing.assert_array_equal(run_record(a, 400), run_record(b, 400))
    np.testing.assert_array_equal(a.wake_positions, b.wake_positions)


def test_restore_continues_bit_identically():
    sim = near_ground()
    run_record(sim, 1500)  # the far wake has begun to merge
    snap = sim.snapshot()
    first = run_record(sim, 300)
    wake = sim.wake_positions.copy()
    sim.restore(snap)
    np.testing.assert_array_equal(run_record(sim, 300), first)
    np.testing.assert_array_equal(sim.wake_positions, wake)
    # a fresh simulation with the same settings continues from the snapshot too
    other = near_ground()
    other.restore(snap)
    np.testing.assert_array_equal(run_record(other, 300), first)


def test_quasi_newton_corrector_reaches_the_plain_fixed_point_in_fewer_iterates():
    # a control moment that jumps every step, as an exploring policy's does
    controls = np.random.default_rng(0).uniform(-0.05, 0.05, 400)
    runs = {}
    for acceleration in (True, False):
        sim = near_ground(solver=SolverSettings(acceleration=acceleration))
        rows, iterations = [], []
        for u in controls:
            sim.step(float(u))
            rows.append(sim.state)
            iterations.append(sim.last_iterations)
        runs[acceleration] = (np.array(rows), np.mean(iterations[10:]))
    (fast, fast_iterations), (plain, plain_iterations) = runs[True], runs[False]
    np.testing.assert_allclose(fast, plain, rtol=0, atol=1e-10)  # both stop at the same 1e-9 test
    assert fast_iterations < 0.7 * plain_iterations, (fast_iterations, plain_iterations)


def test_snapshot_is_a_copy():
    sim = near_ground()
    sim.run(50)
    snap = sim.snapshot()
    before = snap.state.wake.x.copy()
    sim.run(50)
    np.testing.assert_array_equal(snap.state.wake.x, before)


def test_restore_rejects_other_settings():
    snap = near_ground().snapshot()
    with pytest.raises(ValueError, match="other settings"):
        Simulation(flow=Flow(n_elements=10)).restore(snap)


@pytest.mark.slow
def test_memory_stays_bounded_over_long_runs():
    sim = Simulation(flow=Flow(reduced_speed=2.0, height=0.5), record_history=False)
    sizes = []
    for _ in range(6):
        sim.run(4000)
        sizes.append(sim.wake_size)
    assert max(sizes) < 300  # 24,000 steps of wake held in under 300 elements
    assert sim.history.theta.size == 1


def test_uncut_free_wake_keeps_every_vortex():
    sim = Simulation(flow=Flow(reduced_speed=2.0, n_elements=10), wake=WakeSettings(free_length=None))
    sim.run(700)
    assert sim.wake_size == 700 and np.all(sim.wake_weights == 1)


def test_history_is_in_user_units():
    flow = Flow(reduced_speed=2.0, n_elements=20, initial=InitialState(h=0.02, theta=0.05, theta_rate=0.01))
    history = Simulation(flow=flow).run(40)
    assert history.s[-1] == pytest.approx(4.0)  # 40 elements of travel = 4 semichords
    assert (history.h[0], history.theta[0], history.theta_rate[0]) == pytest.approx((0.02, 0.05, 0.01))
    # rates are derivatives per semichord of travel
    dtheta = np.gradient(history.theta, history.s)
    np.testing.assert_allclose(dtheta[5:-5], history.theta_rate[5:-5], atol=2e-4)


def test_non_finite_control_is_rejected():
    sim = near_ground()
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="control_moment"):
            sim.step(bad)


def test_a_control_that_is_not_one_real_number_is_named():
    sim = near_ground()
    for bad in (np.array([0.1]), np.zeros(2), 0.1j, True, np.bool_(False), "0.1"):
        with pytest.raises((TypeError, ValueError), match="control_moment"):
            sim.step(bad)
    sim.step(np.float32(0.01))  # a NumPy scalar (0-d) is a real number
    assert sim.step_count == 1


def test_field_points_must_be_finite():
    sim = near_ground()
    for query in (sim.induced_velocity, sim.gust_velocity):
        with pytest.raises(ValueError, match="finite"):
            query(np.array([0.5, np.nan]), np.array([0.2, 0.3]))
        with pytest.raises(ValueError, match="finite"):
            query(np.array([np.inf]), np.array([0.2]))


def test_corrector_failure_is_reported():
    sim = Simulation(flow=Flow(reduced_speed=2.0), solver=SolverSettings(tolerance=1e-12, max_iterations=1))
    with pytest.raises(SimulationError, match="did not converge") as err:
        sim.step()
    assert err.value.cause == "corrector"


def test_blow_up_is_reported_not_returned():
    sim = Simulation(
        flow=Flow(initial=InitialState(theta=0.0)),
        motion=lambda s: (0.0, 0.0, math.nan, 0.0) if s > 1 else (0.0, 0.0, 0.0, 0.0),
    )
    with pytest.raises(SimulationError) as err:
        sim.run(20)
    assert err.value.cause == "non_finite"


def test_wake_pushed_through_the_ground_is_reported():
    sim = near_ground()
    sim.run(20)
    snap = sim.snapshot()
    snap.state.wake.z[3] = -0.1
    sim.restore(snap)
    with pytest.raises(SimulationError) as err:
        sim.step()
    assert err.value.cause == "wake_ground"


def test_clearance_and_plate_points():
    sim = Simulation(flow=Flow(height=0.5, initial=InitialState(theta=0.1)))
    edges = sim.plate_points(2)
    assert edges[0, 0] == pytest.approx(-0.3 * math.cos(0.1))  # leading edge 0.3 c ahead of the axis
    assert sim.clearance == pytest.approx(0.5 - 0.7 * math.sin(0.1))
    assert Simulation().clearance == math.inf


def test_prescribed_motion_takes_no_control():
    sim = Simulation(motion=lambda s: (0.0, 0.0, 0.01, 0.0))
    with pytest.raises(ValueError, match="prescribed"):
        sim.step(0.1)


def test_ground_contact_is_reported_before_the_plate_goes_under():
    sim = Simulation(flow=Flow(reduced_speed=2.2, height=0.2, initial=InitialState(theta=0.1)))
    with pytest.raises(SimulationError) as err:
        sim.run(20000)
    assert err.value.cause == "ground"
    assert 0.0 < sim.clearance <= 0.5 / 20  # within half an element, not below the ground


def test_start_inside_the_contact_clearance_is_rejected():
    with pytest.raises(ValueError, match="contact clearance"):
        Simulation(flow=Flow(height=0.02, initial=InitialState(theta=0.0)))
    with pytest.raises(ValueError, match="smaller contact_clearance"):  # the argument to change, by name
        Simulation(flow=Flow(height=0.5, initial=InitialState(theta=0.0)), contact_clearance=1.0)


def test_a_failed_simulation_is_freed_as_soon_as_it_is_dropped():
    """A failure must not tie the simulation into a reference cycle with the exception raised,
    whose traceback holds the simulation's frames: a training env's plates strike the ground
    again and again, and simulations kept until the garbage collector next runs pile up in a
    training process's memory."""
    import gc
    import weakref

    from flutter_env import Plate

    gc.disable()
    try:
        sim = Simulation(Plate(), Flow(reduced_speed=2.5, height=0.3, initial=InitialState(theta=0.3)))
        cause = None
        try:
            for _ in range(2000):
                sim.step(0.1)
        except SimulationError as err:
            cause = err.cause
        assert cause == "ground" and sim.failed
        gone = weakref.ref(sim)
        del sim
        assert gone() is None
    finally:
        gc.enable()
