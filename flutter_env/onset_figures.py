"""The simulations behind the paper's figures, run once and saved, so that the figures are drawn
from saved results (:func:`flutter_env.plots.onset_figures`) and can be redrawn without
simulating.

:func:`onset_figure_data` takes an onset sweep and runs what its figures add to it: response
histories below and above onset, phase planes, LCO amplitudes against speed and height, loads
over one near-ground cycle against the same motion imposed far from the ground, wake snapshots
and the critical speed against the centre of mass. :class:`OnsetFigureData` holds them and
round-trips through one ``.npz`` file (arrays, and the scalars as JSON: nothing is pickled).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flutter_env.analysis import WorkPerCycle, last_cycle
from flutter_env.clusters import run_all
from flutter_env.onset_results import BoundaryMap, LimitCycle, OnsetSweep
from flutter_env.params import Flow, InitialState, Plate
from flutter_env.simulation import History, Simulation, recorded_motion
from flutter_env.stability import SweepSettings, boundary_map, imposed_motion_comparison, limit_cycle

__all__ = ["Trace", "LoadCycle", "WakeSnapshot", "OnsetFigureData", "onset_figure_data"]

# What the figures simulate, following the paper's figures. Speeds are offsets from each height's
# damping-crossing V_c; lengths are semichords of travel.
HISTORY_OFFSETS = (-0.05, 0.03)  # Figs. 5, 6, 9, 10: a decaying and a growing response
HISTORY_LENGTH = 2500.0  # long enough for the growing response to settle on its LCO
HISTORY_PITCH = 0.05  # rad: the initial pitch of the histories, small enough to start linear
LCO_OFFSET = 0.05  # Figs. 7, 13-17: a developed LCO clear of the onset
# Fig. 7: initial pitches as fractions of the LCO's pitch amplitude, two inside and two outside it
PHASE_PLANE_STARTS = (0.2, 0.7, 1.4, 2.0)
PHASE_PLANE_LENGTH = 1500.0
AMPLITUDE_OFFSETS = (0.01, 0.02, 0.04, 0.06, 0.08)  # Fig. 8: LCO amplitude against speed
HEIGHT_STUDY_SPEED = 2.1  # Fig. 11: the paper's LCO at V = 2.1 against height
WORK_HEIGHT = 0.5  # Figs. 13-17 use the height nearest to the paper's H = 0.5
WAKE_STEPS = 12000  # steps run before the wake snapshots: a developed cycle and wake
WAKE_PHASES = 8  # instants of the cycle recorded: an eighth of a period apart
X0_VALUES = (0.1, 0.15, 0.2, 0.25, 0.3)  # Fig. 12: centre-of-mass positions (semichords)
X0_HEIGHTS = 2  # Fig. 12 draws the first two fluttering heights of the sweep


@dataclass(frozen=True)
class Trace:
    """A recorded response at one operating point: ``(k,)`` arrays of travel ``s`` (semichords),
    pitch ``theta`` (rad), pitch rate ``theta_rate`` (rad per semichord) and plunge ``h``
    (chords)."""

    reduced_speed: float
    height: float | None
    s: np.ndarray
    theta: np.ndarray
    theta_rate: np.ndarray
    h: np.ndarray

    @classmethod
    def of(cls, history: History, reduced_speed: float, height: float | None) -> Trace:
        return cls(float(reduced_speed), height, history.s, history.theta, history.theta_rate, history.h)


@dataclass(frozen=True)
class LoadCycle:
    """Loads over one cycle: ``(k,)`` arrays of ``s`` (semichords from the cycle's start), plunge
    ``h`` (chords), pitch ``theta`` (rad), normal-force and moment coefficients ``cn``, ``cm``,
    and the work the air does on the plate over it."""

    s: np.ndarray
    h: np.ndarray
    theta: np.ndarray
    cn: np.ndarray
    cm: np.ndarray
    work: WorkPerCycle


@dataclass(frozen=True)
class WakeSnapshot:
    """Plate and wake at one instant: ``plate`` ``(p, 2)`` and ``wake`` ``(m, 2)`` positions
    (chords, from the elastic axis at rest), the wake's circulation ``(m,)``, and the
    disturbance velocity ``(u, w)`` (over U) on the grid ``(x, z)`` (chords), all ``(r, c)``."""

    plate: np.ndarray
    wake: np.ndarray
    circulation: np.ndarray
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    w: np.ndarray


@dataclass(frozen=True)
class OnsetFigureData:
    """What the onset figures show beyond the sweep itself.

    Attributes
    ----------
    histories : tuple[tuple[Trace, Trace], ...]
        Per fluttering height of the sweep: the decaying and the growing response.
    phase_cycle : LimitCycle
        The LCO whose phase planes are drawn (first fluttering height, ``V_c + LCO_OFFSET``).
    phase_planes : tuple[Trace, ...]
        Responses from ``PHASE_PLANE_STARTS`` times its amplitude.
    amplitude_heights : tuple[float | None, ...]
        The height of each of ``amplitude_cycles``.
    amplitude_cycles : tuple[LimitCycle, ...]
        LCOs at ``V_c + AMPLITUDE_OFFSETS`` of every fluttering height.
    height_study : tuple[LimitCycle, ...]
        The LCO at ``HEIGHT_STUDY_SPEED`` at each fluttering height near the ground.
    work_height : float | None
        The height of the load and wake study (``None``: the sweep has no height near the ground).
    work_speed : float | None
        Its reduced speed.
    loads : tuple[LoadCycle, LoadCycle] | None
        Near the ground, and the same motion imposed far from it.
    wake : tuple[tuple[WakeSnapshot, WakeSnapshot], ...]
        Per instant of the cycle: near the ground, and far with the same motion.
    x0_map : BoundaryMap
        V_c against the centre of mass at the first ``X0_HEIGHTS`` fluttering heights.
    """

    histories: tuple[tuple[Trace, Trace], ...]
    phase_cycle: LimitCycle
    phase_planes: tuple[Trace, ...]
    amplitude_heights: tuple[float | None, ...]
    amplitude_cycles: tuple[LimitCycle, ...]
    height_study: tuple[LimitCycle, ...]
    work_height: float | None
    work_speed: float | None
    loads: tuple[LoadCycle, LoadCycle] | None
    wake: tuple[tuple[WakeSnapshot, WakeSnapshot], ...]
    x0_map: BoundaryMap

    def save(self, path: Path) -> None:
        """Write to ``path`` (``.npz``): the arrays, and everything else as JSON in ``meta``."""
        arrays: dict[str, np.ndarray] = {}
        meta = _encode(self, arrays)
        payload: dict[str, Any] = {"meta": np.array(json.dumps(meta)), **arrays}
        np.savez_compressed(path, **payload)

    @classmethod
    def load(cls, path: Path) -> OnsetFigureData:
        """Read what :meth:`save` wrote (``allow_pickle=False``: a planted object cannot run)."""
        with np.load(path, allow_pickle=False) as stored:
            arrays = {key: stored[key] for key in stored.files}
        try:
            data = _decode(json.loads(str(arrays.pop("meta"))), arrays)
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{path}: not onset figure data of this version ({type(err).__name__}: {err})") from err
        if not isinstance(data, cls):
            raise ValueError(f"{path}: holds a {type(data).__name__}, not onset figure data")
        return data


# The types a saved file may name: a file cannot make anything else.
_TYPES = {t.__name__: t for t in (Trace, LoadCycle, WakeSnapshot, OnsetFigureData, LimitCycle, WorkPerCycle)}


def _encode(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(value, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = value
        return {"array": key}
    if isinstance(value, BoundaryMap):
        return {"boundary_map": value.to_dict()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: _encode(getattr(value, f.name), arrays) for f in dataclasses.fields(value)}
        return {"type": type(value).__name__, "fields": fields}
    if isinstance(value, tuple):
        return {"tuple": [_encode(item, arrays) for item in value]}
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def _decode(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    if not isinstance(value, dict):
        return value
    if "array" in value:
        return arrays[value["array"]]
    if "boundary_map" in value:
        return BoundaryMap.from_dict(value["boundary_map"])
    if "tuple" in value:
        return tuple(_decode(item, arrays) for item in value["tuple"])
    kind = _TYPES[value["type"]]
    return kind(**{name: _decode(item, arrays) for name, item in value["fields"].items()})


def _response(plate: Plate, v: float, h: float | None, theta0: float, steps: int, n: int) -> Trace:
    sim = Simulation(plate, Flow(reduced_speed=v, height=h, n_elements=n, initial=InitialState(theta=theta0)))
    return Trace.of(sim.run(steps), v, h)


def _velocity_grid(sim: Simulation, ground: bool) -> tuple[np.ndarray, ...]:
    x, z = np.meshgrid(np.linspace(-0.6, 2.5, 14), np.linspace(0.1, 1.1, 7))  # clear of the ground line
    if not ground:  # the same box around the plate
        z = z - 0.56 + sim.plate_points(2)[:, 1].mean()
    u, w = sim.induced_velocity(x, z)
    return x, z, u, w


def _wake_snapshots(plate: Plate, v: float, height: float, n: int) -> tuple[tuple[WakeSnapshot, WakeSnapshot], ...]:
    """Plate, wake and disturbance velocity at ``WAKE_PHASES`` instants of one cycle, near the
    ground and with the same motion imposed far from it."""
    near = Simulation(plate, Flow(reduced_speed=v, height=height, n_elements=n))
    history = near.run(WAKE_STEPS)
    cycle = last_cycle(history.theta)
    period = cycle.stop - cycle.start - 1
    replay = [
        Simulation(plate, Flow(reduced_speed=v, height=height, n_elements=n)),
        Simulation(plate, Flow(reduced_speed=v, height=None, n_elements=n), motion=recorded_motion(history)),
    ]
    for sim in replay:
        sim.run(cycle.start)
    shots = []
    for _ in range(WAKE_PHASES):
        pair = []
        for i, sim in enumerate(replay):
            x, z, u, w = _velocity_grid(sim, i == 0)
            pair.append(WakeSnapshot(sim.plate_points(2), sim.wake_positions, sim.wake_circulation, x, z, u, w))
        shots.append((pair[0], pair[1]))
        for sim in replay:
            sim.run(period // WAKE_PHASES)
    return tuple(shots)


def _load_cycle(history: History, cycle: slice, work: WorkPerCycle) -> LoadCycle:
    s = history.s[cycle]
    return LoadCycle(s - s[0], history.h[cycle], history.theta[cycle], history.cn[cycle], history.cm[cycle], work)


def onset_figure_data(sweep: OnsetSweep, n_jobs: int = -1) -> OnsetFigureData:
    """Run the figures' simulations for ``sweep`` (on the sweep's plate and lattice); the
    simulations of a kind run in parallel on ``n_jobs`` workers (``-1``: all cores)."""
    from joblib import delayed

    plate, n = sweep.plate, sweep.settings.n_elements
    found = [(r.height, r.critical_speed) for r in sweep.heights if r.critical_speed is not None]
    if not found:
        raise ValueError("onset_figure_data: the sweep found no flutter at any height; there is nothing to draw")
    steps = int(HISTORY_LENGTH * n / 2)
    cases = [(h, v_c + d) for h, v_c in found for d in HISTORY_OFFSETS]
    runs = run_all([delayed(_response)(plate, v, h, HISTORY_PITCH, steps, n) for h, v in cases], n_jobs, "histories")
    histories = tuple((runs[2 * i], runs[2 * i + 1]) for i in range(len(found)))

    first_height, first_speed = found[0]
    v7 = first_speed + LCO_OFFSET
    phase_cycle = limit_cycle(v7, first_height, plate, n)
    starts = [round(f * phase_cycle.pitch_amplitude, 3) for f in PHASE_PLANE_STARTS]
    steps = int(PHASE_PLANE_LENGTH * n / 2)
    jobs = [delayed(_response)(plate, v7, first_height, t0, steps, n) for t0 in starts]
    phase_planes = tuple(run_all(jobs, n_jobs, "phase planes"))

    grid = [(h, v_c + d) for h, v_c in found for d in AMPLITUDE_OFFSETS]
    amplitude_cycles = tuple(run_all([delayed(limit_cycle)(v, h, plate, n) for h, v in grid], n_jobs, "LCO amplitudes"))

    grounded = [(h, v_c) for h, v_c in found if h is not None]
    jobs = [delayed(limit_cycle)(HEIGHT_STUDY_SPEED, h, plate, n) for h, _ in grounded]
    height_study = tuple(run_all(jobs, n_jobs, "LCOs against height"))

    work_height = work_speed = None
    loads = None
    wake: tuple[tuple[WakeSnapshot, WakeSnapshot], ...] = ()
    if grounded:
        work_height, v_c = min(grounded, key=lambda item: abs(item[0] - WORK_HEIGHT))
        work_speed = v_c + LCO_OFFSET
        near, far, cycle, works = imposed_motion_comparison(plate, work_speed, work_height, n)
        loads = (_load_cycle(near, cycle, works[0]), _load_cycle(far, cycle, works[1]))
        wake = _wake_snapshots(plate, work_speed, work_height, n)

    heights = [h for h, _ in found][:X0_HEIGHTS]
    x0_map = boundary_map(plate, "x0", list(X0_VALUES), heights, SweepSettings(n_elements=n), n_jobs=n_jobs)
    return OnsetFigureData(
        histories=histories,
        phase_cycle=phase_cycle,
        phase_planes=phase_planes,
        amplitude_heights=tuple(h for h, _ in grid),
        amplitude_cycles=amplitude_cycles,
        height_study=height_study,
        work_height=work_height,
        work_speed=work_speed,
        loads=loads,
        wake=wake,
        x0_map=x0_map,
    )
