"""Open-loop flutter onset: small-amplitude growth rates, critical speeds, limit cycles.

Each function runs the time-domain simulation; none of them tunes anything to a target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flutter_env.analysis import (
    CrossingFit,
    critical_speed_eq12,
    growth_rate,
    lco_amplitude,
    matrix_pencil,
    oscillation_amplitudes,
    zero_crossing,
)
from flutter_env.params import Flow, InitialState, Plate, SolverSettings, WakeSettings
from flutter_env.simulation import Simulation

__all__ = ["growth_rate_at", "critical_speed_from_damping", "LimitCycle", "limit_cycle", "critical_speed_from_lcos"]


def growth_rate_at(
    reduced_speed: float,
    height: float | None = None,
    plate: Plate | None = None,
    n_elements: int = 20,
    wake: WakeSettings | None = None,
    theta0: float = 0.01,
    skip: float = 100.0,
    window: float = 400.0,
) -> float:
    """Growth rate (per semichord of travel) of the least-damped mode after a small pitch disturbance.

    The first ``skip`` semichords (the impulsive start) are discarded and the next ``window``
    fitted by the matrix pencil method. ``theta0 = 0.01`` keeps the motion linear: the rate differs
    from that at ``theta0 = 0.001`` by less than 1e-6.
    """
    sim = Simulation(
        plate, Flow(reduced_speed=reduced_speed, height=height, n_elements=n_elements, initial=InitialState(theta=theta0)),
        wake=wake,
    )  # fmt: skip
    per_semichord = n_elements / 2.0
    history = sim.run(int(round((skip + window) * per_semichord)))
    first = int(round(skip * per_semichord))
    return growth_rate(history.theta[first:], 2.0 / n_elements)


def critical_speed_from_damping(speeds, height: float | None = None, **kwargs) -> tuple[CrossingFit, np.ndarray]:
    """Zero crossing of the growth rate fitted over ``speeds``; returns the fit and the rates."""
    rates = np.array([growth_rate_at(float(v), height, **kwargs) for v in speeds])
    return zero_crossing(np.asarray(speeds, dtype=float), rates), rates


@dataclass(frozen=True)
class LimitCycle:
    """A limit cycle: pitch (rad) and plunge (chords) amplitudes, frequency per semichord, and
    whether the amplitude test judged it steady."""

    reduced_speed: float
    pitch_amplitude: float
    plunge_amplitude: float
    frequency: float
    steady: bool
    steps: int


def limit_cycle(
    reduced_speed: float,
    height: float | None = None,
    plate: Plate | None = None,
    n_elements: int = 20,
    wake: WakeSettings | None = None,
    solver: SolverSettings | None = None,
    theta0: float = 0.05,
    chunk: float = 1000.0,
    max_length: float = 20000.0,
    tolerance: float = 1e-3,
) -> LimitCycle:
    """Run until the pitch amplitude is steady and return the limit cycle.

    Steadiness: the mean amplitude of the last 10 oscillations differs from that of the 10 before
    by less than ``tolerance`` (relative), checked every ``chunk`` semichords up to ``max_length``.
    A motion that decays to rest returns zero amplitudes.
    """
    flow = Flow(reduced_speed=reduced_speed, height=height, n_elements=n_elements, initial=InitialState(theta=theta0))
    sim = Simulation(plate, flow, wake=wake, solver=solver)
    per_semichord = n_elements / 2.0
    steps_per_chunk = int(round(chunk * per_semichord))
    steady = False
    while not steady and sim.reduced_time < max_length:
        history = sim.run(steps_per_chunk)
        amplitude, steady = lco_amplitude(history.theta, tolerance=tolerance)
        if amplitude < 1e-3 * theta0:  # decayed to rest
            return LimitCycle(reduced_speed, 0.0, 0.0, 0.0, True, sim.step_count)
    tail = history.s > history.s[-1] - 0.25 * chunk
    plunge = oscillation_amplitudes(history.h[tail])
    fit = matrix_pencil(history.theta[tail], 2.0 / n_elements, n_modes=1)
    frequency = float(fit.omega[np.argmax(fit.amplitude)])
    return LimitCycle(reduced_speed, amplitude, float(plunge[-10:].mean()), frequency, steady, sim.step_count)


def critical_speed_from_lcos(first: LimitCycle, second: LimitCycle) -> float:
    """Eq. (12) from two supercritical limit cycles."""
    return critical_speed_eq12(
        first.reduced_speed, first.pitch_amplitude, second.reduced_speed, second.pitch_amplitude
    )
