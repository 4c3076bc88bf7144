"""Reference cases of the aerodynamic and structural model against analytic theory.

Each function runs one canonical case and returns its error against an independent reference
(Wagner's function, Theodorsen's harmonic loads, linear ground-image theory, energy conservation).
The tests bound these errors; ``docs/regenerate.py`` prints them in docs/validation.md.
"""

from __future__ import annotations

import math

import numpy as np

from flutter_env.analysis import matrix_pencil
from flutter_env.params import Flow, InitialState, Plate, SolverSettings, WakeSettings
from flutter_env.simulation import Simulation, harmonic_motion
from flutter_env.structure import mechanical_energy, natural_frequencies
from flutter_env.theodorsen import harmonic_loads

__all__ = [
    "WAGNER",
    "LINEAR_IMAGE_THEORY",
    "fixed_plate",
    "wagner_errors",
    "steady_lift_ratio",
    "harmonic_errors",
    "energy_drift",
    "in_vacuo_frequencies",
]

WAGNER_ANGLE = 0.01  # rad: small enough for the linear theory, large enough above round-off
# Wagner's function phi(s) at these reduced times (semichords), the exact values tabulated from
# the Fourier integral of C(k) (not an exponential fit).
WAGNER = {1: 0.60061, 2: 0.66929, 4: 0.75797, 10: 0.87504, 20: 0.93665, 50: 0.97676}
# Steady lift of a flat plate at small angle at height h/c over its free-air lift, from linear
# thin-aerofoil theory with an image plate (the tests' independent reference).
LINEAR_IMAGE_THEORY = {0.25: 1.5208, 0.5: 1.1908, 1.0: 1.0574}
GROUND_EFFECT_ANGLE = math.radians(0.1)  # rad: the linear limit of ground effect
HARMONIC_AMPLITUDE = 0.01  # pitch (rad) or plunge h/b of the prescribed harmonic motions
HARMONIC_ELASTIC_AXIS = -0.4  # the Table 1 plate's a: moments about its elastic axis
# The energy case: in vacuo, a large motion (nonlinear terms matter) at V = 2 for 2000 semichords.
ENERGY_START = InitialState(h=0.1, theta=0.4, theta_rate=0.05)
ENERGY_LENGTH = 2000.0
IN_VACUO = SolverSettings(aerodynamics=False)


def fixed_plate(
    alpha: float, n_elements: int = 20, height: float | None = None, wake: WakeSettings | None = None
) -> Simulation:
    """An impulsively started plate held at angle ``alpha`` (rad; a prescribed motion)."""
    return Simulation(
        flow=Flow(n_elements=n_elements, height=height, initial=InitialState(theta=alpha)),
        wake=wake,
        motion=lambda s: (0.0, 0.0, alpha, 0.0),
    )


def wagner_errors(n_elements: int) -> dict[int, float]:
    """``C_l / (2 pi alpha) / phi(s) - 1`` of an impulsively started plate, far from the ground,
    at each reduced time of :data:`WAGNER`."""
    sim = fixed_plate(WAGNER_ANGLE, n_elements)
    history = sim.run(max(WAGNER) * n_elements // 2)
    lift = history.cn / (2 * math.pi * WAGNER_ANGLE)
    return {s: float(lift[int(round(s * n_elements / 2))] / phi - 1) for s, phi in WAGNER.items()}


def steady_lift_ratio(height: float | None, n_elements: int = 20) -> float:
    """Steady lift at :data:`GROUND_EFFECT_ANGLE` and ``height`` (chords) over ``2 pi alpha``,
    after 100 chords of travel (the starting vortex and its image are then negligible)."""
    sim = fixed_plate(GROUND_EFFECT_ANGLE, n_elements, height=height)
    sim.run(100 * n_elements)
    return float(sim.cn / (2 * math.pi * GROUND_EFFECT_ANGLE))


def _fit(s: np.ndarray, signal: np.ndarray, k: float) -> complex:
    basis = np.column_stack([np.cos(k * s), -np.sin(k * s), np.ones_like(s)])
    coef, *_ = np.linalg.lstsq(basis, signal, rcond=None)
    return complex(coef[0], coef[1])


def harmonic_errors(kind: str, k: float, n_elements: int) -> tuple[float, float, float, float]:
    """Lift and moment of prescribed harmonic pitch (``kind="pitch"``, about the elastic axis) or
    plunge against Theodorsen at reduced frequency ``k``: relative amplitude error and phase error
    (degrees) of ``C_l``, then of ``C_m``; fitted over periods 3-6."""
    if kind == "pitch":
        motion = harmonic_motion(k, pitch=HARMONIC_AMPLITUDE)
        reference = harmonic_loads(k, HARMONIC_ELASTIC_AXIS, pitch=-1j * HARMONIC_AMPLITUDE)
    elif kind == "plunge":
        motion = harmonic_motion(k, plunge=HARMONIC_AMPLITUDE / 2)  # h in chords: h/b = 0.01
        reference = harmonic_loads(k, HARMONIC_ELASTIC_AXIS, plunge=-1j * HARMONIC_AMPLITUDE)
    else:
        raise ValueError(f"harmonic_errors: kind must be 'pitch' or 'plunge', got {kind!r}")
    sim = Simulation(flow=Flow(n_elements=n_elements, initial=InitialState(theta=0.0)), motion=motion)
    period = 2 * math.pi / k
    history = sim.run(int(6 * period * n_elements / 2))
    window = history.s > 3 * period
    cl = _fit(history.s[window], history.cn[window], k)
    cm = _fit(history.s[window], history.cm[window], k)
    cl_t, cm_t = reference
    return (
        abs(cl) / abs(cl_t) - 1,
        math.degrees(np.angle(cl / cl_t)),
        abs(cm) / abs(cm_t) - 1,
        math.degrees(np.angle(cm / cm_t)),
    )


def energy_drift(plate: Plate, n_elements: int) -> float:
    """Peak-to-peak mechanical energy over its start, in vacuo from :data:`ENERGY_START`."""
    flow = Flow(reduced_speed=2.0, n_elements=n_elements, initial=ENERGY_START)
    history = Simulation(plate, flow, solver=IN_VACUO).run(int(ENERGY_LENGTH * n_elements / 2))
    energies = mechanical_energy(history, plate, 2.0)
    return float(np.ptp(energies) / energies[0])


def in_vacuo_frequencies(plate: Plate, v: float = 2.0, n_elements: int = 20) -> tuple[np.ndarray, np.ndarray, float]:
    """Frequencies (per semichord) fitted to a small linear motion in vacuo and the coupled
    natural frequencies of the mass and stiffness matrices, both sorted, and the largest fitted
    growth rate in magnitude (there is no damping)."""
    sim = Simulation(
        plate,
        Flow(reduced_speed=v, n_elements=n_elements, initial=InitialState(h=0.01, theta=0.01)),
        solver=SolverSettings(aerodynamics=False, geometric_nonlinearity=False),
    )
    history = sim.run(6000)
    fit = matrix_pencil(history.theta, 2.0 / n_elements, n_modes=2)
    return np.sort(fit.omega), np.sort(natural_frequencies(plate) / v), float(np.max(np.abs(fit.rate)))
