import numpy as np
import pytest

from flutter_env import Flow, InitialState, Simulation, WakeSettings, harmonic_motion


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def fixed_plate(alpha: float, n_elements: int = 20, height: float | None = None, wake: WakeSettings | None = None):
    """An impulsively started plate held at angle ``alpha`` (a prescribed motion)."""
    return Simulation(
        flow=Flow(n_elements=n_elements, height=height, initial=InitialState(theta=alpha)),
        wake=wake,
        motion=lambda s: (0.0, 0.0, alpha, 0.0),
    )


__all__ = ["fixed_plate", "harmonic_motion"]
