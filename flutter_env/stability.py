"""Flutter stability of the time-domain model: growth rates, critical speeds, limit cycles, the
onset sweep over heights, and loads over a limit cycle against the same motion imposed far from
the ground.

Each function runs the simulation; none of them tunes anything to a target. The drivers (the
onset CLI, the figures) sit above this module.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from flutter_env.analysis import (
    CrossingFit,
    WorkPerCycle,
    critical_speed_eq12,
    growth_rate,
    last_cycle,
    lco_amplitude,
    matrix_pencil,
    oscillation_amplitudes,
    work_per_cycle,
    zero_crossing,
)
from flutter_env.clusters import run_all
from flutter_env.onset_results import (
    BoundaryMap,
    CriticalSpeedLevel,
    Extrapolation,
    GrowthRate,
    HeightOnset,
    LimitCycle,
    OnsetSweep,
)
from flutter_env.params import Flow, InitialState, Plate, SinusoidalGust, SolverSettings, SweepSettings, WakeSettings
from flutter_env.simulation import History, Simulation, SimulationError, recorded_motion
from flutter_env.theodorsen import flutter_solution

__all__ = [
    "growth_rate_at",
    "critical_speed_from_damping",
    "bracketed",
    "extrapolated_critical_speeds",
    "boundary_map",
    "MAP_PARAMETERS",
    "LimitCycle",
    "SettleCriteria",
    "settle",
    "limit_cycle",
    "critical_speed_from_lcos",
    "imposed_motion_comparison",
    "sinusoidal_gust_lift",
    "SweepSettings",
    "critical_speeds",
    "onset_sweep",
]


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
    from that at ``theta0 = 0.001`` by less than 1e-6. The window ends early once the pitch exceeds
    ten times ``theta0`` (no longer small) or the run fails; with less than two flutter periods
    left the rate is returned as ``inf`` (strongly unstable).
    """
    sim = Simulation(
        plate,
        Flow(reduced_speed=reduced_speed, height=height, n_elements=n_elements, initial=InitialState(theta=theta0)),
        wake=wake,
    )
    per_semichord = n_elements / 2.0
    first = int(round(skip * per_semichord))
    total = first + int(round(window * per_semichord))
    limit = 10.0 * abs(theta0)
    try:
        while sim.step_count < total:
            sim.step()
            if abs(sim.state[2]) > limit:
                break
    except SimulationError:
        pass
    theta = sim.history.theta[first:]
    if theta.size * 2.0 / n_elements < 2 * 2 * math.pi / 0.4:  # two periods at k ~ 0.4
        return math.inf
    return growth_rate(theta, 2.0 / n_elements)


def critical_speed_from_damping(speeds, height: float | None = None, **kwargs) -> tuple[CrossingFit, np.ndarray]:
    """Zero crossing of the growth rate fitted over ``speeds``; returns the fit and the rates."""
    rates = np.array([growth_rate_at(float(v), height, **kwargs) for v in speeds])
    return zero_crossing(np.asarray(speeds, dtype=float), rates), rates


@dataclass(frozen=True)
class SettleCriteria:
    """When a run counts as settled on a limit cycle (or at rest).

    Every ``chunk`` semichords of travel, the pitch amplitude of the last ``cycles`` oscillations
    is compared with that of the ``cycles`` before (:func:`~flutter_env.analysis.lco_amplitude`):
    steady when they differ by less than ``tolerance`` (relative); at rest when it is below
    ``rest_amplitude`` (rad). A run that is neither after ``max_length`` semichords is unsteady.
    """

    chunk: float = 1000.0
    max_length: float = 20000.0
    tolerance: float = 1e-3
    rest_amplitude: float = 5e-5
    cycles: int = 10

    def __post_init__(self) -> None:
        for name in ("chunk", "max_length", "tolerance", "rest_amplitude"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value > 0)
            ):
                raise ValueError(f"SettleCriteria.{name} must be a positive number, got {value!r}")
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, int) or self.cycles < 2:
            raise ValueError(f"SettleCriteria.cycles must be an integer >= 2, got {self.cycles!r}")


def settle(sim: Simulation, criteria: SettleCriteria) -> tuple[History, float, bool, bool]:
    """Run ``sim`` in chunks until its pitch LCO is steady, has decayed to rest, or the maximum
    length has passed (see :class:`SettleCriteria`).

    Returns the history, the amplitude, whether it is steady and whether it decayed. A
    ``SimulationError`` (the plate reaching the ground, say) propagates to the caller.
    """
    per_semichord = sim.n_elements / 2.0
    chunk_steps = int(round(criteria.chunk * per_semichord))
    max_steps = math.ceil(criteria.max_length * per_semichord)
    while True:
        history = sim.run(chunk_steps)
        amplitude, steady = lco_amplitude(history.theta, cycles=criteria.cycles, tolerance=criteria.tolerance)
        decayed = amplitude < criteria.rest_amplitude
        if steady or decayed or sim.step_count >= max_steps:
            return history, amplitude, steady, decayed


def limit_cycle(
    reduced_speed: float,
    height: float | None = None,
    plate: Plate | None = None,
    n_elements: int = 20,
    wake: WakeSettings | None = None,
    solver: SolverSettings | None = None,
    theta0: float = 0.05,
    criteria: SettleCriteria | None = None,
) -> LimitCycle:
    """Run from a pitch disturbance ``theta0`` until the pitch amplitude is steady and return the
    limit cycle (:class:`SettleCriteria`; by default steady to 0.1 % over 10 oscillations, checked
    every 1000 semichords up to 20000). A motion that decays to rest returns zero amplitudes.
    """
    criteria = criteria or SettleCriteria(rest_amplitude=1e-3 * abs(theta0))
    flow = Flow(reduced_speed=reduced_speed, height=height, n_elements=n_elements, initial=InitialState(theta=theta0))
    sim = Simulation(plate, flow, wake=wake, solver=solver)
    try:
        history, amplitude, steady, decayed = settle(sim, criteria)
    except SimulationError as err:
        if err.cause != "ground":
            raise
        history = sim.history
        amplitude = float(np.max(np.abs(history.theta)))
        return LimitCycle(
            reduced_speed, amplitude, float(np.max(np.abs(history.h))), 0.0, False, sim.step_count, ground_strike=True
        )
    if decayed:
        return LimitCycle(reduced_speed, 0.0, 0.0, 0.0, True, sim.step_count)
    tail = history.s > history.s[-1] - 0.25 * criteria.chunk
    plunge = oscillation_amplitudes(history.h[tail])
    fit = matrix_pencil(history.theta[tail], 2.0 / n_elements, n_modes=1)
    frequency = float(fit.omega[np.argmax(fit.amplitude)])
    return LimitCycle(reduced_speed, amplitude, float(plunge[-10:].mean()), frequency, steady, sim.step_count)


def critical_speed_from_lcos(first: LimitCycle, second: LimitCycle) -> float:
    """Eq. (12) from two supercritical limit cycles."""
    return critical_speed_eq12(first.reduced_speed, first.pitch_amplitude, second.reduced_speed, second.pitch_amplitude)


# -- the onset sweep -----------------------------------------------------------------------------


def _rate_job(plate: Plate, height: float | None, v: float, settings: SweepSettings) -> float:
    return growth_rate_at(v, height, plate, settings.n_elements, skip=settings.skip, window=settings.window)


def _lco_job(plate: Plate, height: float | None, v: float, theta0: float, settings: SweepSettings) -> LimitCycle:
    criteria = SettleCriteria(max_length=settings.lco_max_length, rest_amplitude=1e-3 * theta0)
    return limit_cycle(v, height, plate, settings.n_elements, theta0=theta0, criteria=criteria)


def _bracket(speeds: np.ndarray, rates: np.ndarray) -> float | None:
    """Linear interpolation at the first sign change of the growth rate from - to +."""
    for i in range(len(speeds) - 1):
        if rates[i] < 0 <= rates[i + 1]:
            return float(speeds[i] - rates[i] * (speeds[i + 1] - speeds[i]) / (rates[i + 1] - rates[i]))
    return None


def critical_speeds(plate: Plate, heights: list[float | None], settings: SweepSettings, n_jobs: int = -1) -> tuple:
    """Damping crossings at each height.

    Returns the coarse speeds, their growth rates (one row per height), and, keyed by the index
    of each height where the damping changes sign, the fits, the fine speeds and their rates.
    """
    from joblib import delayed

    low, high = _speed_range(plate, settings)
    coarse = np.linspace(low, high, settings.coarse_speeds)
    jobs = [delayed(_rate_job)(plate, h, float(v), settings) for h in heights for v in coarse]
    coarse_rates = np.array(run_all(jobs, n_jobs, "bracketing")).reshape(len(heights), -1)
    guesses = [_bracket(coarse, r) for r in coarse_rates]
    fine = {
        i: np.linspace(g - settings.fine_half_width, g + settings.fine_half_width, settings.fine_speeds)
        for i, g in enumerate(guesses)
        if g is not None
    }
    fine_rates: dict[int, np.ndarray] = {}
    pending = dict(fine)
    # the fine speeds must bracket the crossing: where they do not (the fitted line's zero lies
    # outside them), they are moved to centre on that zero and run again, up to REFINEMENTS times
    for _ in range(REFINEMENTS + 1):
        jobs = [delayed(_rate_job)(plate, heights[i], float(v), settings) for i, sp in pending.items() for v in sp]
        flat = iter(run_all(jobs, n_jobs, "damping fits"))
        moved = {}
        for i, speeds in pending.items():
            rates = np.array([next(flat) for _ in speeds])
            fine[i], fine_rates[i] = speeds, rates
            if not bracketed(rates):
                centre, half = zero_crossing(speeds, rates).V_c, settings.fine_half_width
                moved[i] = np.linspace(centre - half, centre + half, len(speeds))
        pending = moved
        if not pending:
            break
    fits = {i: zero_crossing(fine[i], fine_rates[i]) for i in fine}
    return coarse, coarse_rates, fits, fine, fine_rates


CLEARANCE_RETRIES = 3  # halvings of the LCO offsets for Eq. (12) before it is reported missing
REFINEMENTS = 3  # re-centrings of the fine speeds before a crossing is reported as not bracketed


def bracketed(rates: np.ndarray) -> bool:
    """Whether growth rates change sign across the speeds they were computed at."""
    return bool(np.min(rates) < 0 < np.max(rates))


def extrapolated_critical_speeds(
    plate: Plate, heights: list[float | None], settings: SweepSettings, levels: int = 2, n_jobs: int = -1
) -> list[Extrapolation]:
    """V_c at ``N_el``, ``2 N_el`` (and ``4 N_el`` with ``levels=3``), Richardson-extrapolated.

    With two levels the order is taken as 1 (the lattice's observed order of convergence, see
    docs/validation.md) and the error estimate is the size of the correction, ``|V_2N - V_N|``.
    With three the order ``p = log2((V_N - V_2N) / (V_2N - V_4N))`` is observed, the extrapolation
    uses it, and the error estimate is its distance from the first-order extrapolation of the two
    finest levels. Returns one :class:`Extrapolation` per height (``extrapolated`` ``None`` where a
    level found no bracketed crossing).
    """
    if levels not in (2, 3):
        raise ValueError(f"extrapolated_critical_speeds: levels must be 2 or 3, got {levels!r}")
    counts = [settings.n_elements * 2**k for k in range(levels)]
    found = []
    for n in counts:
        _, _, fits, _, rates = critical_speeds(plate, heights, dataclasses.replace(settings, n_elements=n), n_jobs)
        found.append({i: float(fits[i].V_c) for i in fits if bracketed(rates[i])})
    entries = []
    for i, h in enumerate(heights):
        levels_found = tuple(CriticalSpeedLevel(n, f.get(i)) for n, f in zip(counts, found))
        speeds = [level.critical_speed for level in levels_found]
        entry = Extrapolation(height=h, levels=levels_found)
        if all(v is not None for v in speeds):
            v = [float(x) for x in speeds if x is not None]
            first_order = 2 * v[-1] - v[-2]
            if levels == 2:
                entry = dataclasses.replace(entry, extrapolated=first_order, order=1.0, error_estimate=abs(v[1] - v[0]))
            else:
                ratio = (v[0] - v[1]) / (v[1] - v[2])
                if ratio > 1:  # monotone and converging: an order can be observed
                    order = math.log2(ratio)
                    value = v[2] + (v[2] - v[1]) / (2**order - 1)
                    error = abs(value - first_order)
                    entry = dataclasses.replace(
                        entry, extrapolated=value, order=order, order_observed=True, error_estimate=error
                    )
        entries.append(entry)
    return entries


def _speed_range(plate: Plate, settings: SweepSettings) -> tuple[float, float]:
    if settings.speed_range is not None:
        return settings.speed_range
    v_t = flutter_solution(plate).V_c
    return 0.75 * v_t, 1.15 * v_t


def onset_sweep(plate: Plate, heights: list[float | None], settings: SweepSettings, n_jobs: int = -1) -> OnsetSweep:
    """Critical speeds, LCOs and the bifurcation type at each height."""
    from joblib import delayed

    theodorsen = flutter_solution(plate)
    low, high = _speed_range(plate, settings)
    coarse, coarse_rates, fits, fine, fine_rates = critical_speeds(plate, heights, settings, n_jobs)

    lco_jobs, keys = [], []
    for i, fit in fits.items():
        for offset in settings.lco_offsets:
            lco_jobs.append(delayed(_lco_job)(plate, heights[i], fit.V_c + offset, 0.05, settings))
            keys.append((i, "lco"))
        lco_jobs.append(delayed(_lco_job)(plate, heights[i], fit.V_c - settings.subcritical_offset, 0.25, settings))
        keys.append((i, "below"))
    cycles: dict[int, dict[str, list[LimitCycle]]] = {i: {"lco": [], "below": []} for i in fits}
    for (i, kind), cycle in zip(keys, run_all(lco_jobs, n_jobs, "limit cycles")):
        cycles[i][kind].append(cycle)
    # Eq. (12) needs two cycles clear of the ground: where one strikes, halve both offsets
    offsets = {i: tuple(settings.lco_offsets) for i in fits}
    for _ in range(CLEARANCE_RETRIES):
        struck = [i for i in fits if any(c.ground_strike for c in cycles[i]["lco"])]
        if not struck:
            break
        jobs = []
        for i in struck:
            offsets[i] = tuple(0.5 * d for d in offsets[i])
            jobs += [delayed(_lco_job)(plate, heights[i], fits[i].V_c + d, 0.05, settings) for d in offsets[i]]
        found = iter(run_all(jobs, n_jobs, "limit cycles clear of the ground"))
        for i in struck:
            cycles[i]["lco"] = [next(found) for _ in offsets[i]]

    results = []
    for i, h in enumerate(heights):
        coarse_points = tuple(GrowthRate.of(v, r) for v, r in zip(coarse, coarse_rates[i]))
        if i not in fits:
            results.append(
                HeightOnset(
                    height=h,
                    coarse=coarse_points,
                    critical_speed=None,
                    critical_speed_uncertainty=None,
                    critical_speed_eq12=None,
                    note=f"no flutter between V = {low:.3f} and {high:.3f}",
                )
            )
            continue
        fit = fits[i]
        lcos = cycles[i]["lco"]
        below = cycles[i]["below"][0]
        usable = all(c.steady and not c.ground_strike and c.pitch_amplitude > 0 for c in lcos)
        results.append(
            HeightOnset(
                height=h,
                coarse=coarse_points,
                critical_speed=float(fit.V_c),
                critical_speed_uncertainty=float(fit.uncertainty),
                critical_speed_eq12=critical_speed_from_lcos(lcos[0], lcos[1]) if usable else None,
                growth_rates=tuple(GrowthRate.of(v, r) for v, r in zip(fine[i], fine_rates[i])),
                bracketed=bracketed(fine_rates[i]),
                lco=tuple(lcos),
                lco_offsets=tuple(float(d) for d in offsets[i]),
                below_onset=below,
                bifurcation="subcritical" if below.pitch_amplitude > 0 and below.steady else "supercritical",
            )
        )
    return OnsetSweep(plate=plate, settings=settings, theodorsen=theodorsen, heights=tuple(results))


MAP_PARAMETERS = ("mu", "sigma", "r2", "a", "x0")  # the plate's parameters a boundary map can vary


def boundary_map(
    plate: Plate,
    parameter: str,
    values: list[float],
    heights: list[float | None],
    settings: SweepSettings,
    n_jobs: int = -1,
) -> BoundaryMap:
    """The flutter boundary V_c(H, parameter): the damping crossing at every height for the plate
    with ``parameter`` set to each of ``values``, beside Theodorsen's far-field V_c."""
    if parameter not in MAP_PARAMETERS:
        raise ValueError(f"boundary_map: parameter must be one of {', '.join(MAP_PARAMETERS)}, got {parameter!r}")
    plates = [dataclasses.replace(plate, **{parameter: float(v)}) for v in values]  # validated here, first
    rows: list[tuple[float | None, ...]] = []
    theodorsen: list[float | None] = []
    for p in plates:
        try:
            theodorsen.append(flutter_solution(p).V_c)
        except ValueError:  # no flutter point in the V-g solution
            theodorsen.append(None)
        if theodorsen[-1] is None and settings.speed_range is None:  # nowhere to look: give a speed_range
            rows.append((None,) * len(heights))
            continue
        _, _, fits, _, rates = critical_speeds(p, heights, settings, n_jobs)
        found = {j: float(fits[j].V_c) for j in fits if bracketed(rates[j])}
        rows.append(tuple(found.get(j) for j in range(len(heights))))
    return BoundaryMap(
        plate=plate,
        parameter=parameter,
        values=tuple(float(v) for v in values),
        heights=tuple(heights),
        critical_speeds=tuple(rows),
        theodorsen=tuple(theodorsen),
        settings=settings,
    )


def imposed_motion_comparison(
    plate: Plate, v: float, height: float, n_elements: int = 20, steps: int = 12000
) -> tuple[History, History, slice, list[WorkPerCycle]]:
    """The near-ground LCO at ``v`` and the same motion imposed on the plate far from the ground.

    Returns both histories, the slice of their last common cycle and the work per cycle of each
    (the paper's Section V.C).
    """
    near = Simulation(plate, Flow(reduced_speed=v, height=height, n_elements=n_elements))
    near_history = near.run(steps)
    far = Simulation(
        plate, Flow(reduced_speed=v, height=None, n_elements=n_elements), motion=recorded_motion(near_history)
    )
    far_history = far.run(steps)
    cycle = last_cycle(near_history.theta)
    works = [work_per_cycle(x.h[cycle], x.theta[cycle], x.cn[cycle], x.cm[cycle]) for x in (near_history, far_history)]
    return near_history, far_history, cycle, works


def sinusoidal_gust_lift(
    reduced_frequency: float,
    angle: float = 0.01,
    height: float | None = None,
    n_elements: int = 20,
    periods: float = 8.0,
    settle: float = 4.0,
) -> complex:
    """Lift of a plate held level in a sinusoidal gust, per unit complex gust angle.

    The gust is ``w_g/U = angle sin(k s) = Re(-i angle e^{iks})`` at the mid-chord; ``C_n`` is
    fitted as ``Re(A e^{iks}) + const`` over the last ``periods - settle`` gust periods of a run
    of ``periods``, and ``A / (-i angle)`` returned: Sears' theory gives ``2 pi S(k)`` in free air.
    """
    k = reduced_frequency
    flow = Flow(n_elements=n_elements, height=height, initial=InitialState(theta=0.0), gust=SinusoidalGust(angle, k))
    sim = Simulation(flow=flow, motion=lambda s: (0.0, 0.0, 0.0, 0.0))
    period = 2 * math.pi / k
    history = sim.run(int(periods * period * n_elements / 2))
    window = history.s > settle * period
    s = history.s[window]
    basis = np.column_stack([np.cos(k * s), np.sin(k * s), np.ones_like(s)])
    (a, b, _), *_ = np.linalg.lstsq(basis, history.cn[window], rcond=None)
    return complex(a, -b) / (-1j * angle)
