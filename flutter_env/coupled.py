"""One coupled aeroelastic step: the iterated Hamming predictor-corrector with the UVLM loads
re-evaluated at every iterate (numba; no Python in the loop).

The corrector's fixed point is found by Broyden's quasi-Newton iteration
(:func:`~flutter_env.integrator.quasi_newton_iterate`) unless ``SolverSettings(acceleration=False)``
asks for the plain iteration: a control moment that changes from step to step starts the
iteration a few per cent off, from where the plain iteration (contracting by a few hundredths
per iterate) needs about twice the quasi-Newton one's iterates (the speed table of
``benchmarks/bench_simulation.py`` counts both).

The control moment is held over the step: the histories keep the state rate without control
and its control influence separately, and the multistep formulas see ``f_k + b_k u`` with the
control ``u`` of this step at every past level, so the input is a true zero-order hold.

Compile time: numba optimises and emits each compiled function together with everything it
calls, so every level of separately compiled helpers compiles the whole wake and load solution
once more. The helpers that only the step calls are therefore inlined into it
(``inline="always"``, here and in :mod:`~flutter_env.aero.uvlm`, :mod:`~flutter_env.integrator`
and :mod:`~flutter_env.structure`), only the wake's advance, the load solution and the kernels
are compiled on their own, one step function serves free and prescribed motion and the initial
level, and no call passes a literal integer or boolean (numba compiles a callee once more for
each). With the array copies of :mod:`~flutter_env.arrays` this more than halved a first step's
compilation (``benchmarks/bench_revisions.py --compile`` times two trees side by side);
trajectories are bit-identical.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit, typeof

from flutter_env.aero.uvlm import advance_wake, direct_wake_size, solve_plate, update_far_field
from flutter_env.arrays import copy_into
from flutter_env.integrator import converged, correct, final_value, modify, predict, push, quasi_newton_iterate
from flutter_env.state import Config, State, Work
from flutter_env.structure import control_influence, structural_rhs

__all__ = [
    "OK",
    "NOT_CONVERGED",
    "NON_FINITE",
    "WAKE_BELOW_GROUND",
    "step",
    "compiled",
]

# status codes of a step
OK, NOT_CONVERGED, NON_FINITE, WAKE_BELOW_GROUND = 0, 1, 2, 3


def compiled(kernel, *args) -> Callable:
    """The machine-code entry of ``kernel`` for the types of ``args``, compiled if need be.

    Calling it skips numba's per-call typing of the arguments, which for the nested NamedTuples
    of :mod:`flutter_env.state` costs a noticeable share of a step. Valid for
    arguments of the same types only: the state's constructors make every array C-contiguous
    float64 (or int64 or complex128) of fixed dimensions, so a state grown, copied or loaded keeps
    its types.
    """
    types = tuple(typeof(a) for a in args)
    if types not in kernel.overloads:
        kernel.compile(types)
    return kernel.overloads[types].entry_point


@njit(cache=True, inline="always")
def kinematics_of(config: Config, y: np.ndarray, out: np.ndarray) -> None:
    """Plate kinematics ``(z_ea, theta, h_rate, theta_rate)`` of a structural state."""
    out[0] = config.z_reference - y[0]
    out[1] = y[2]
    out[2] = y[1]
    out[3] = y[3]


@njit(cache=True, inline="always")
def _prepare_wake(config: Config, state: State, work: Work, kin: np.ndarray) -> int:
    """Convect and shed from the present level, then expand the far wake about the mid-chord; return
    the number of newest vortices that act on the plate directly."""
    y = state.integrator.y[0]
    kinematics_of(config, y, kin)
    if not config.aerodynamics:
        return 0
    present = float(state.integrator.step[0])
    n_free = advance_wake(config, kin, state.circulation, state.wake, state.far, work, present)
    xi_mid = 0.5 * config.n_elements - config.s_elastic_axis
    state.far.centre[0] = xi_mid * math.cos(y[2])
    state.far.centre[1] = kin[0] - xi_mid * math.sin(y[2])
    n_direct = direct_wake_size(config, state.wake, n_free, state.far.centre)
    update_far_field(config, state.wake, state.far, n_direct, work)
    return n_direct


@njit(cache=True, inline="always")
def _loads(
    config: Config, state: State, work: Work, kin: np.ndarray, n_free: int, gamma_prev: np.ndarray, order: int
) -> tuple[float, float]:
    """UVLM loads ``(C_n, C_m)`` of the plate kinematics at the next level (level 0 before the
    first step, ``order=0``), or none with the air switched off."""
    if not config.aerodynamics:
        return 0.0, 0.0
    time = float(state.integrator.step[0] + 1) if order > 0 else 0.0
    return solve_plate(config, kin, state.wake, state.far, n_free, gamma_prev, order, work, state.circulation, time)


@njit(cache=True, inline="always")
def _wake_status(config: Config, state: State) -> int:
    if config.ground:
        for k in range(state.wake.count[0]):
            if state.wake.z[k] <= 0.0:
                return WAKE_BELOW_GROUND
    return OK


@njit(cache=True, inline="always")
def _finish(config: Config, state: State, work: Work, y_new: np.ndarray, cn: float, cm: float) -> None:
    """Store the new level: its state, its rate without control and the control influence."""
    rate = work.rate
    influence = work.influence
    structural_rhs(y_new, cn, cm, 0.0, config.structure, rate)
    control_influence(y_new, config.structure, influence)
    integrator = state.integrator
    push(integrator.y, y_new)
    push(integrator.rate, rate)
    push(integrator.control_influence, influence)
    state.loads[0] = cn
    state.loads[1] = cm
    integrator.step[0] += 1


@njit(cache=True, inline="always")
def _respond(
    config: Config, state: State, work: Work, control: float, n_free: int, gamma_prev: np.ndarray, order: int
) -> tuple[int, int]:
    """The plate's response over the step: the iterated predictor-corrector, whose final value
    it writes to ``work.y_new``; returns ``(status, corrector iterations)``."""
    integrator = state.integrator
    n = integrator.step[0]
    kin = work.kinematics
    f_eff = work.forcing
    for level in range(f_eff.shape[0]):
        for k in range(4):
            f_eff[level, k] = integrator.rate[level, k] + integrator.control_influence[level, k] * control
    predicted = work.predicted
    iterate = work.iterate
    corrected = work.corrected
    rate = work.rate
    predict(n, integrator.y, f_eff, 1.0, predicted)
    modify(n, predicted, integrator.predictor_error, iterate)
    status = NOT_CONVERGED
    iterations = 0
    for iterations in range(1, config.max_iterations + 1):  # noqa: B007 (reported after the loop)
        kinematics_of(config, iterate, kin)
        cn, cm = _loads(config, state, work, kin, n_free, gamma_prev, order)
        structural_rhs(iterate, cn, cm, control, config.structure, rate)
        correct(n, integrator.y, f_eff, rate, 1.0, corrected)
        if converged(corrected, iterate, config.scale, config.tolerance):
            status = OK
            break
        if config.acceleration:
            quasi_newton_iterate(
                iterate, corrected, config.scale, integrator.corrector_inverse_jacobian,
                work.residual, work.last_residual, work.last_change, iterations == 1,
            )  # fmt: skip
        else:
            copy_into(iterate, corrected)
    final_value(n, predicted, corrected, work.y_new)
    if n >= 3:
        for k in range(4):
            integrator.predictor_error[k] = predicted[k] - corrected[k]
    return status, iterations


@njit(cache=True, inline="always")
def _start(config: Config, state: State, work: Work, gamma_prev: np.ndarray) -> None:
    """Level 0: the just-started flow (no wake yet; the impulsive d/dt pulse is not applied)."""
    integrator = state.integrator
    kin = work.kinematics
    kinematics_of(config, integrator.y[0], kin)
    # the empty wake's size and the level's number (both 0: no backward difference at level 0) read
    # at run time: literal zeros would make numba compile the whole load solution a second time
    cn, cm = _loads(config, state, work, kin, state.wake.count[0], gamma_prev, integrator.step[0])
    structural_rhs(integrator.y[0], cn, cm, 0.0, config.structure, integrator.rate[0])
    control_influence(integrator.y[0], config.structure, integrator.control_influence[0])
    state.loads[0] = cn
    state.loads[1] = cm


@njit(cache=True)
def step(config: Config, state: State, work: Work, control: float, start: bool) -> tuple[int, int]:
    """Advance the plate and the air by one step; return ``(status, corrector iterations)``.

    ``control`` is the control moment coefficient held over the step. With ``config.prescribed``
    the plate does not respond: it moves to the state the caller wrote to ``work.y_new`` and only
    the air advances (no corrector iterations). On return ``state`` describes the new level (also
    after a failed step, whose status says what went wrong). With ``start`` (once, on a new state)
    it solves level 0 instead, the loads and rates of the initial state, and returns ``(OK, 0)``.

    One compiled function serves all three: each entry point links and optimises the whole wake
    and load solution again, which a separate prescribed-motion step compiled in 7 to 10 s more
    and a separate level-0 solution in 1 to 1.4 s. A caller in compiled code passes ``start`` as
    ``np.bool_``: a literal ``False`` would make numba compile the step once more.
    """
    gamma_prev = work.gamma_prev  # the circulations before the step (the wake's advance reads, never writes them)
    for level in range(gamma_prev.shape[0]):
        copy_into(gamma_prev[level], state.circulation[level])
    if start:
        _start(config, state, work, gamma_prev)
        return OK, 0
    n = state.integrator.step[0]
    kin = work.kinematics
    n_free = _prepare_wake(config, state, work, kin)
    order = 2 if n >= 1 else 1
    status, iterations = OK, 0
    if not config.prescribed:
        status, iterations = _respond(config, state, work, control, n_free, gamma_prev, order)
    y_new = work.y_new
    kinematics_of(config, y_new, kin)
    cn, cm = _loads(config, state, work, kin, n_free, gamma_prev, order)
    _finish(config, state, work, y_new, cn, cm)
    if not (np.all(np.isfinite(y_new)) and math.isfinite(cn) and math.isfinite(cm)):
        return NON_FINITE, iterations
    if status == OK:
        status = _wake_status(config, state)
    return status, iterations
