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


def assert_usage_error(main, args: list[str], message: str, capsys) -> None:
    """``main(args)`` stops at parse time with argparse's exit code 2 and ``message`` on stderr."""
    with pytest.raises(SystemExit) as exit_:
        main(args)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


__all__ = ["fixed_plate", "harmonic_motion", "assert_usage_error"]
