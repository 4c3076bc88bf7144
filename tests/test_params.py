import math

import pytest

from flutter_env import Flow, InitialState, Plate, Simulation, SolverSettings, WakeSettings


def test_defaults_are_table_1():
    plate = Plate()
    assert (plate.mu, plate.sigma, plate.r2, plate.a, plate.x0) == (20.0, 0.6, 0.25, -0.4, 0.2)


@pytest.mark.parametrize(
    "factory, field",
    [
        (lambda: Plate(mu=0.0), "mu"),
        (lambda: Plate(mu=-1.0), "mu"),
        (lambda: Plate(r2=0.04, x0=0.2), "r2"),
        (lambda: Plate(a=1.0), "a"),
        (lambda: Plate(sigma=math.nan), "sigma"),
        (lambda: Plate(pitch_damping=-0.1), "pitch_damping"),
        (lambda: Flow(n_elements=1), "n_elements"),
        (lambda: Flow(n_elements=10**6), "n_elements"),
        (lambda: Flow(reduced_speed=0.0), "reduced_speed"),
        (lambda: Flow(reduced_speed=math.inf), "reduced_speed"),
        (lambda: Flow(height=0.0), "height"),
        (lambda: Flow(height=-0.3), "height"),
        (lambda: InitialState(theta=math.nan), "theta"),
        (lambda: WakeSettings(free_length=0.0), "free_length"),
        (lambda: WakeSettings(core_radius=0.5), "core_radius"),
        (lambda: WakeSettings(moving_length=0.0), "moving_length"),
        (lambda: WakeSettings(moving_length=math.nan), "moving_length"),
        (lambda: WakeSettings(moving_refresh=0), "moving_refresh"),
        (lambda: WakeSettings(moving_refresh=8), "moving_refresh"),
        (lambda: SolverSettings(tolerance=0.0), "tolerance"),
        (lambda: SolverSettings(max_iterations=0), "max_iterations"),
    ],
)
def test_impossible_values_name_the_field(factory, field):
    with pytest.raises(ValueError, match=field):
        factory()


@pytest.mark.parametrize(
    "factory, field",
    [
        (lambda: Flow(n_elements=20.0), "n_elements"),
        (lambda: Flow(n_elements="20"), "n_elements"),
        (lambda: Flow(reduced_speed="2"), "reduced_speed"),
        (lambda: Flow(reduced_speed=2 + 0j), "reduced_speed"),
        (lambda: Flow(initial=0.05), "initial"),
        (lambda: Plate(mu=None), "mu"),
        (lambda: SolverSettings(aerodynamics=1), "aerodynamics"),
        (lambda: SolverSettings(acceleration=1), "acceleration"),
        (lambda: SolverSettings(max_iterations=True), "max_iterations"),
        (lambda: WakeSettings(moving_refresh=2.0), "moving_refresh"),
        (lambda: WakeSettings(moving_refresh=True), "moving_refresh"),
    ],
)
def test_wrong_types_name_the_field(factory, field):
    with pytest.raises((TypeError, ValueError), match=field):
        factory()


def test_numpy_scalars_become_plain_numbers():
    import numpy as np

    flow = Flow(reduced_speed=np.float32(1.5), n_elements=np.int64(10))
    assert type(flow.reduced_speed) is float and type(flow.n_elements) is int


def test_infinite_height_means_no_ground():
    assert Flow(height=math.inf).height is None
    assert not Flow(height=math.inf).ground


def test_plate_starting_below_ground_is_rejected():
    # nose up 0.3 rad puts the trailing edge 0.7 c * sin(0.3) = 0.21 c below the elastic axis
    flow = Flow(height=0.2, initial=InitialState(theta=0.3))
    with pytest.raises(ValueError, match="height"):
        Simulation(flow=flow)
    Simulation(flow=Flow(height=0.25, initial=InitialState(theta=0.3)))  # clears by 0.043 c


def test_parameters_are_frozen():
    with pytest.raises(AttributeError):
        Plate().mu = 3.0  # type: ignore[misc]


def test_simulation_rejects_wrong_types():
    with pytest.raises(TypeError, match="flow"):
        Simulation(flow=Plate())  # type: ignore[arg-type]
