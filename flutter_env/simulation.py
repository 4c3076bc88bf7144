"""The aeroelastic simulation: plate, air and integrator coupled, stepped one Delta t at a time.

User-facing units: plunge ``h`` in chords (positive down), pitch ``theta`` in radians (nose up),
time as reduced time ``s = U t / b`` (semichords travelled), rates ``d/ds``. One step is one
element length of travel, ``Delta s = 2 / N_el``. Positions (wake, field points) are in chords, in
a frame with the elastic axis at X = 0, the ground at Z = 0 (or the elastic axis' rest height at
Z = 0 without ground), X downstream.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from flutter_env import coupled
from flutter_env.aero.gusts import add_gust
from flutter_env.aero.kernels import dipole_velocity, induced_velocity
from flutter_env.aero.uvlm import plate_points
from flutter_env.params import Flow, Plate, SolverSettings, WakeSettings, clearance
from flutter_env.state import (
    Snapshot,
    State,
    Work,
    copy_state,
    fingerprint,
    grow_wake,
    make_config,
    make_state,
    make_work,
    trajectory_settings,
)

__all__ = [
    "Simulation",
    "SimulationError",
    "resolve_contact_clearance",
    "Snapshot",
    "History",
    "harmonic_motion",
    "recorded_motion",
]

HISTORY_FIELDS = ("s", "h", "h_rate", "theta", "theta_rate", "cn", "cm", "control")
# Initial history capacity in levels (a flutter cycle is about 155 steps at N_el = 20); it
# doubles when full, so long recorded runs cost amortised O(1) per step.
HISTORY_CAPACITY = 1024


def resolve_contact_clearance(value: float | None, n_elements: int) -> float:
    """The gap in chords that counts as touching the ground: ``value``, or half an element."""
    gap = 0.5 / n_elements if value is None else value
    if isinstance(gap, bool) or not isinstance(gap, (int, float)) or not (math.isfinite(gap) and gap >= 0):
        raise ValueError(f"contact_clearance must be a non-negative gap in chords, got {value!r}")
    return float(gap)


class SimulationError(RuntimeError):
    """The simulation cannot continue: corrector divergence, a non-finite state, a wake vortex
    driven through the ground, the plate reaching the ground, an error in the compiled code of a
    batched step while it stepped this plate, or a step asked of a simulation that has already
    failed. ``cause`` names which (``"corrector"``, ``"non_finite"``, ``"wake_ground"``,
    ``"ground"``, ``"interrupted"``, ``"halted"``)."""

    def __init__(self, cause: str, message: str) -> None:
        super().__init__(message)
        self.cause = cause

    def __reduce__(self):  # picklable across worker processes
        return type(self), (self.cause, str(self))


@dataclass(frozen=True)
class History:
    """Recorded histories (one entry per time level, level 0 first), user units."""

    s: np.ndarray
    h: np.ndarray
    h_rate: np.ndarray
    theta: np.ndarray
    theta_rate: np.ndarray
    cn: np.ndarray
    cm: np.ndarray
    control: np.ndarray


class Simulation:
    """A plunge-pitch flat plate in a 2-D incompressible flow, near the ground or far from it.

    Parameters
    ----------
    plate : Plate
        Structural data (Table 1 by default).
    flow : Flow
        Reduced speed, height above the ground, number of elements, initial state.
    wake : WakeSettings
        Free-wake extent, far-wake treatment and vortex core.
    solver : SolverSettings
        Corrector tolerance and iteration cap, nonlinear or linearised structure, air on/off.
    motion : callable, optional
        Prescribed motion ``motion(s) -> (h, h_rate, theta, theta_rate)`` in user units. The plate
        then follows it and :meth:`step` only advances the air (the structural equations are unused).
    record_history : bool
        Keep the histories returned by :attr:`history` (8 floats per step).
    contact_clearance : float, optional
        Gap in chords at which the plate counts as touching the ground: a step that ends with the
        lowest point this close raises ``SimulationError`` with cause ``"ground"``. The default is
        half an element, ``c / (2 N_el)``: the lattice cannot resolve a smaller gap, and its
        solution stops converging soon after.

    Notes
    -----
    After a ``SimulationError`` the simulation refuses further steps (cause ``"halted"``) until
    :meth:`reset` or :meth:`restore`. Snapshots carry a fingerprint of every setting that shapes
    the trajectory; :meth:`restore` refuses one of other settings and names them.

    Examples
    --------
    >>> from flutter_env import Flow, Simulation
    >>> sim = Simulation(flow=Flow(reduced_speed=1.95, height=0.5))
    >>> for _ in range(100):
    ...     sim.step()
    >>> sim.history.theta.shape
    (101,)
    """

    def __init__(
        self,
        plate: Plate | None = None,
        flow: Flow | None = None,
        wake: WakeSettings | None = None,
        solver: SolverSettings | None = None,
        motion: Callable[[float], tuple[float, float, float, float]] | None = None,
        record_history: bool = True,
        contact_clearance: float | None = None,
    ) -> None:
        self.plate = Plate() if plate is None else plate
        self.flow = Flow() if flow is None else flow
        self.wake_settings = WakeSettings() if wake is None else wake
        self.solver = SolverSettings() if solver is None else solver
        for name, value, kind in (
            ("plate", self.plate, Plate),
            ("flow", self.flow, Flow),
            ("wake", self.wake_settings, WakeSettings),
            ("solver", self.solver, SolverSettings),
        ):
            if not isinstance(value, kind):
                raise TypeError(f"Simulation: {name} must be a {kind.__name__}, got {type(value).__name__}")
        if motion is not None and not callable(motion):
            raise TypeError(
                f"Simulation: motion must be a callable s -> (h, h_rate, theta, theta_rate), got {motion!r}"
            )
        if not isinstance(record_history, bool):
            raise TypeError(f"Simulation: record_history must be a bool, got {record_history!r}")
        self.flow.check_against(self.plate)
        self.contact_clearance = resolve_contact_clearance(contact_clearance, self.flow.n_elements)
        if self.flow.initial_clearance(self.plate) <= self.contact_clearance:
            raise ValueError(
                f"Flow.height = {self.flow.height!r}: the plate starts within the contact clearance "
                f"({self.contact_clearance:.4g} c) of the ground; raise the height, reduce the initial disturbance "
                f"or choose a smaller contact_clearance"
            )
        self.motion = motion
        self.record_history = record_history
        self.n_elements = self.flow.n_elements
        self.settings = trajectory_settings(self.plate, self.flow, self.wake_settings, self.solver)
        self.fingerprint = fingerprint(self.settings)
        self.config = make_config(self.plate, self.flow, self.wake_settings, self.solver, motion is not None)

        init = self.flow.initial
        y0 = self._to_internal(init.h, init.h_rate, init.theta, init.theta_rate)
        if motion is not None:
            y0 = self._to_internal(*motion(0.0))
        self._state = make_state(self.config, y0)
        self._work = make_work(self.config)
        self._resolve_kernel()
        self._step_kernel(self.config, self._state, self._work, 0.0, True)  # level 0's loads and rates
        self._hist = np.zeros((len(HISTORY_FIELDS), HISTORY_CAPACITY))
        self._n_hist = 0
        self.last_iterations = 0
        self._failure: SimulationError | None = None
        self._record(0.0)
        self._initial = self.snapshot()

    def _resolve_kernel(self) -> None:
        self._step_kernel = coupled.compiled(coupled.step, self.config, self._state, self._work, 0.0, False)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["_step_kernel"]  # machine code does not pickle; resolved again on arrival
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._resolve_kernel()

    # -- unit conversions -------------------------------------------------------------------
    def _to_internal(self, h: float, h_rate: float, theta: float, theta_rate: float) -> np.ndarray:
        n = self.n_elements
        return np.array([h * n, 2.0 * h_rate, theta, 2.0 * theta_rate / n])

    def _to_user(self, y: np.ndarray) -> tuple[float, float, float, float]:
        n = self.n_elements
        return float(y[0] / n), float(y[1] / 2.0), float(y[2]), float(y[3] * n / 2.0)

    # -- stepping -------------------------------------------------------------------------
    def step(self, control_moment: float = 0.0) -> None:
        """Advance one time step (Delta t = 1, i.e. one element of travel).

        Parameters
        ----------
        control_moment : float
            Control moment coefficient about the elastic axis (on ``rho U^2 c^2 / 2``, nose up),
            held constant over the step.

        Raises
        ------
        TypeError, ValueError
            If ``control_moment`` is not a real number or not finite.
        SimulationError
            If the plate reaches the ground (``cause="ground"``), the corrector does not converge,
            the state turns non-finite or a wake vortex is driven through the ground. The
            simulation is left at the failed level and refuses further steps (``"halted"``) until
            :meth:`reset` or :meth:`restore`.
        """
        control = self.begin_step(control_moment)
        if self.motion is not None:  # the kernel moves the plate to the state in y_new
            s_new = (self.step_count + 1) * 2.0 / self.n_elements
            self._work.y_new[:] = self._to_internal(*self.motion(s_new))
        status, iterations = self._step_kernel(self.config, self._state, self._work, control, False)
        self.end_step(control, status, iterations)

    def begin_step(self, control_moment: float) -> float:
        """Check the control moment and that the simulation may step; return it as a float.

        The step protocol: :meth:`step` is ``begin_step``, the compiled step on
        :attr:`dynamic_state` and :attr:`work_area`, then :meth:`end_step`; a
        :class:`~flutter_env.batch.SimulationBatch` runs the compiled step of many plates itself
        between the two calls, so a plate stepped in a batch is stepped exactly as alone.
        """
        if type(control_moment) is not float:  # a float (the batch's) needs no more than the finite test
            not_real = (str, bytes, complex, np.complexfloating, bool, np.bool_)
            if isinstance(control_moment, not_real) or np.ndim(control_moment) != 0:
                raise TypeError(f"Simulation.step: control_moment must be a real number, got {control_moment!r}")
        control = float(control_moment)
        if not math.isfinite(control):
            raise ValueError(f"Simulation.step: control_moment must be finite, got {control_moment!r}")
        if self._failure is not None:
            raise SimulationError(
                "halted",
                f"Simulation.step: the simulation failed at step {self.step_count} ({self._failure.cause}: "
                f"{self._failure}); call reset() or restore() before stepping again",
            )
        if self.motion is not None and control != 0.0:
            raise ValueError("Simulation.step: a prescribed-motion simulation takes no control moment")
        return control

    def end_step(self, control: float, status: int, iterations: int) -> None:
        """Record the new level, report a failure or ground contact, and keep room in the wake.

        Called after the compiled step advanced the state (here or in a
        :class:`~flutter_env.batch.SimulationBatch`).
        """
        self.last_iterations = iterations
        h, _, theta, _ = self._record(control)
        if status != coupled.OK:
            raise self._failing(self._error(status))
        gap = clearance(self.plate, self.flow.height, h, theta)
        if gap <= self.contact_clearance:
            raise self._failing(
                SimulationError(
                    "ground", f"the plate reached the ground at step {self.step_count} (clearance {gap:.4g} c)"
                )
            )
        wake = self._state.wake
        if wake.count[0] >= wake.x.shape[0] - 1:  # the next step needs one free slot
            self._state, self._work = grow_wake(self.config, self._state, self._work)

    def run(self, n_steps: int, control_moment: float = 0.0, progress: bool = False) -> History:
        """Take ``n_steps`` steps with a constant control moment; return the history."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f"Simulation.run: n_steps must be a non-negative integer, got {n_steps!r}")
        steps: Iterable[int] = range(int(n_steps))
        if progress:
            from flutter_env.progress import track

            steps = track(steps, int(n_steps), "simulation", unit="step")
        for _ in steps:
            self.step(control_moment)
        return self.history

    def reset(self) -> None:
        """Return to the initial state (level 0), clearing any failure."""
        self.restore(self._initial)

    def _failing(self, error: SimulationError) -> SimulationError:
        """Halt for ``error`` and return it, to be raised where no local variable holds it. The
        simulation keeps a copy: the raised one's traceback holds the frames it passed, and so
        this simulation, and one held by either would make a reference cycle, freed only when the
        garbage collector next runs (a training env's plates strike again and again, and their
        simulations would pile up in memory)."""
        self.halt(SimulationError(error.cause, str(error)))
        return error

    def halt(self, error: SimulationError) -> None:
        """Refuse further steps (until reset or restore), for ``error``."""
        self._failure = error

    def _error(self, status: int) -> SimulationError:
        level = self.step_count
        if status == coupled.NOT_CONVERGED:
            return SimulationError(
                "corrector",
                f"the corrector did not converge in {self.solver.max_iterations} iterations at step {level} "
                f"(tolerance {self.solver.tolerance:g}); raise SolverSettings.max_iterations or the tolerance",
            )
        if status == coupled.NON_FINITE:
            return SimulationError("non_finite", f"the state became non-finite at step {level} (numerical blow-up)")
        if status == coupled.WAKE_BELOW_GROUND:
            return SimulationError("wake_ground", f"a wake vortex was driven through the ground at step {level}")
        return SimulationError("unknown", f"step {level} failed with status {status}")

    def _record(self, control: float) -> tuple[float, float, float, float]:
        """Append the present level to the history; return its ``(h, h_rate, theta, theta_rate)``."""
        if not self.record_history:
            self._n_hist = 0  # keep only the present level
        if self._n_hist == self._hist.shape[1]:
            self._hist = np.concatenate([self._hist, np.zeros_like(self._hist)], axis=1)
        h, hr, th, thr = self._to_user(self._state.integrator.y[0])
        loads = self._state.loads
        self._hist[:, self._n_hist] = (self.reduced_time, h, hr, th, thr, loads[0], loads[1], control)
        self._n_hist += 1
        return h, hr, th, thr

    # -- state access ---------------------------------------------------------------------
    @property
    def failed(self) -> bool:
        """Whether a step has raised ``SimulationError`` since the last reset or restore."""
        return self._failure is not None

    @property
    def step_count(self) -> int:
        """Number of steps taken."""
        return int(self._state.integrator.step[0])

    @property
    def reduced_time(self) -> float:
        """Semichords travelled since the start."""
        return self.step_count * 2.0 / self.n_elements

    @property
    def work_area(self) -> Work:
        """The scratch arrays of the compiled step (see :mod:`flutter_env.state`), for a batch."""
        return self._work

    @property
    def dynamic_state(self) -> State:
        """The typed state the compiled step advances (paper units; see :mod:`flutter_env.state`).

        Its arrays are the simulation's own: read them, and use :meth:`snapshot` for a copy.
        """
        return self._state

    @property
    def state(self) -> tuple[float, float, float, float]:
        """``(h, h_rate, theta, theta_rate)`` in user units."""
        return self._to_user(self._state.integrator.y[0])

    @property
    def cn(self) -> float:
        return float(self._state.loads[0])

    @property
    def cm(self) -> float:
        return float(self._state.loads[1])

    @property
    def bound_circulation(self) -> np.ndarray:
        """Bound circulations (clockwise positive, per ``U c``), leading edge first."""
        return self._state.circulation[0, : self.n_elements] / self.n_elements

    @property
    def shed_circulation(self) -> float:
        """Circulation of the vortex shed at the present level (per ``U c``)."""
        return float(self._state.circulation[0, self.n_elements] / self.n_elements)

    @property
    def wake_positions(self) -> np.ndarray:
        """``(n_wake, 2)`` positions of the wake elements in chords, oldest first (shed vortex excluded).

        Free-wake elements are single vortices; far downstream an element may stand for a merged
        group (see :attr:`wake_weights`).
        """
        wake, k = self._state.wake, self.wake_size
        return np.column_stack([wake.x[:k], wake.z[:k]]) / self.n_elements

    @property
    def wake_circulation(self) -> np.ndarray:
        """Circulations of the wake elements (per ``U c``), oldest first."""
        return self._state.wake.gamma[: self.wake_size] / self.n_elements

    @property
    def wake_weights(self) -> np.ndarray:
        """Number of shed vortices each wake element holds (1 for every free vortex)."""
        return self._state.wake.weight[: self.wake_size].astype(int)

    @property
    def wake_ages(self) -> np.ndarray:
        """Steps since its youngest member was shed, for each wake element."""
        return self._state.wake.age[: self.wake_size].astype(int)

    @property
    def residual_vortex(self) -> tuple[float, float, float]:
        """``(x, z, circulation)`` of the merged far wake (zero until vortices merge)."""
        far, n = self._state.far, self.n_elements
        return float(far.residual_x[0] / n), float(far.residual_z[0] / n), float(far.residual_gamma[0] / n)

    @property
    def total_circulation(self) -> float:
        """Bound + shed + wake + residual circulation: zero by Kelvin's theorem."""
        s = self._state
        total = s.circulation[0].sum() + s.wake.gamma[: self.wake_size].sum() + s.far.residual_gamma[0]
        return float(total / self.n_elements)

    @property
    def wake_size(self) -> int:
        """Number of discrete wake vortices (free and frozen)."""
        return int(self._state.wake.count[0])

    def plate_points(self, n_points: int = 2) -> np.ndarray:
        """``(n_points, 2)`` points of the plate from leading to trailing edge, in chords."""
        n = self.n_elements
        s = np.linspace(0.0, n, n_points)
        x, z = np.empty(n_points), np.empty(n_points)
        y = self._state.integrator.y[0]
        plate_points(self.config, self.config.z_reference - y[0], y[2], s, x, z)
        return np.column_stack([x, z]) / n

    @property
    def clearance(self) -> float:
        """Height of the lowest plate point above the ground in chords (``inf`` without ground)."""
        h, _, theta, _ = self.state
        return clearance(self.plate, self.flow.height, h, theta)

    def induced_velocity(
        self, x: np.ndarray, z: np.ndarray, free_stream: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Velocity (per U) induced at field points (chords) by all vortices and their images.

        ``x`` and ``z`` are arrays of one shape; ``u`` and ``w`` come back in that shape.
        ``free_stream=True`` adds the free stream; the default is the disturbance velocity. Merged
        far-wake groups act with their dipole moments.
        """
        xs, zs = self._field_points("induced_velocity", x, z)
        n = self.n_elements
        u, w = np.zeros_like(xs), np.zeros_like(xs)
        s, work, k = self._state, self._work, self.wake_size
        bx, bz = np.empty(n + 1), np.empty(n + 1)
        y = s.integrator.y[0]
        stations = np.append(work.s_points[n:], work.s_shed)
        plate_points(self.config, self.config.z_reference - y[0], y[2], stations, bx, bz)
        far = s.far
        xv = np.concatenate([bx, s.wake.x[:k], far.residual_x])
        zv = np.concatenate([bz, s.wake.z[:k], far.residual_z])
        gv = np.concatenate([s.circulation[0], s.wake.gamma[:k], far.residual_gamma])
        ground = self.config.ground
        induced_velocity(xs, zs, xv, zv, gv, gv.size, self.config.core_radius, ground, u, w)
        wake = s.wake
        dipole_velocity(xs, zs, wake.x[:k], wake.z[:k], wake.dipole_x[:k], wake.dipole_z[:k], ground, u, w)
        u, w = u.reshape(np.shape(x)), w.reshape(np.shape(x))
        if free_stream:
            u = u + 1.0
        return u, w

    def _field_points(self, caller: str, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Field points given in chords as flat arrays in element lengths (the kernels' units)."""
        if np.shape(x) != np.shape(z):
            raise ValueError(f"Simulation.{caller}: x and z differ in shape, {np.shape(x)} and {np.shape(z)}")
        n = self.n_elements
        xs, zs = np.ascontiguousarray(np.ravel(x), dtype=float), np.ascontiguousarray(np.ravel(z), dtype=float)
        if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(zs))):
            raise ValueError(f"Simulation.{caller}: the field points must be finite (x or z holds NaN or inf)")
        return xs * n, zs * n

    def gust_velocity(self, x: np.ndarray, z: np.ndarray, s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Gust velocity ``(u, w)`` per U at field points (chords, the simulation's frame) at
        reduced time ``s`` (default: now).

        The same tabulated field the step reads (zero in still air); near the ground it respects
        the ground, so ``w = 0`` at ``z = 0``.
        """
        time = float(self.step_count) if s is None else float(s) * self.n_elements / 2.0
        if not math.isfinite(time):
            raise ValueError(f"Simulation.gust_velocity: s must be finite, got {s!r}")
        xs, zs = self._field_points("gust_velocity", x, z)
        u, w = np.zeros_like(xs), np.zeros_like(xs)
        if self.config.gust.on:
            add_gust(self.config.gust, xs, zs, time, u, w)
        return u.reshape(np.shape(x)), w.reshape(np.shape(x))

    @property
    def history(self) -> History:
        """Histories from level 0, or from the restored level after :meth:`restore` (only the
        present level with ``record_history=False``)."""
        data = self._hist[:, : self._n_hist].copy()
        return History(**{name: data[i] for i, name in enumerate(HISTORY_FIELDS)})

    # -- snapshot and restore ---------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """A complete copy of the dynamic state; :meth:`restore` continues bit-identically."""
        level = self._hist[:, self._n_hist - 1].copy()
        return Snapshot(copy_state(self._state), level, dict(self.settings), self.fingerprint)

    def restore(self, snapshot: Snapshot) -> None:
        """Return to a state saved by :meth:`snapshot` of a simulation with the same settings.

        The history restarts at the snapshot's level (its ``s``, state and loads), and a failure
        is cleared.

        Raises
        ------
        TypeError
            If ``snapshot`` is not a :class:`Snapshot`.
        ValueError
            If it comes from a simulation with other settings (named in the message).
        """
        if not isinstance(snapshot, Snapshot):
            raise TypeError(f"Simulation.restore: expected a Snapshot, got {type(snapshot).__name__}")
        if snapshot.fingerprint != self.fingerprint:
            keys = sorted(set(snapshot.settings) | set(self.settings))
            differ = [
                f"{key} = {snapshot.settings.get(key)!r} in the snapshot, {self.settings.get(key)!r} here"
                for key in keys
                if snapshot.settings.get(key) != self.settings.get(key)
            ]
            raise ValueError(
                "Simulation.restore: the snapshot comes from a simulation with other settings: "
                + ("; ".join(differ) or "its fingerprint differs")
            )
        state = copy_state(snapshot.state)
        capacity = state.wake.x.shape[0]
        if capacity != self._state.wake.x.shape[0]:
            self._work = make_work(self.config, capacity)
        self._state = state
        self._failure = None
        self._n_hist = 0
        self._hist[:, 0] = snapshot.level
        self._n_hist = 1


def harmonic_motion(
    k: float, pitch: float = 0.0, plunge: float = 0.0, phase: float = 0.0, mean_pitch: float = 0.0
) -> Callable[[float], tuple[float, float, float, float]]:
    """Prescribed harmonic motion ``theta = mean + pitch sin(k s)``, ``h = plunge sin(k s + phase)``.

    ``plunge`` in chords, ``k`` the reduced frequency ``b omega / U`` (so ``k s`` is the phase).
    """

    def motion(s: float) -> tuple[float, float, float, float]:
        return (
            plunge * math.sin(k * s + phase),
            plunge * k * math.cos(k * s + phase),
            mean_pitch + pitch * math.sin(k * s),
            pitch * k * math.cos(k * s),
        )

    return motion


def recorded_motion(history: History, start: float = 0.0) -> Callable[[float], tuple[float, float, float, float]]:
    """Prescribed motion replaying a recorded history from reduced time ``start`` on.

    ``motion(0)`` is the recorded state at ``s = start``; between samples the motion is the cubic
    interpolant of the samples (the recording's own step), so replaying at the same N_el gives
    the recorded states exactly.
    """
    from scipy.interpolate import CubicSpline

    s = history.s - start
    keep = s >= -1e-9
    if keep.sum() < 4:
        raise ValueError("recorded_motion: fewer than 4 samples after start")
    s = s[keep]
    curves = [CubicSpline(s, getattr(history, name)[keep]) for name in ("h", "h_rate", "theta", "theta_rate")]
    end = s[-1]

    def motion(t: float) -> tuple[float, float, float, float]:
        if t > end + 1e-9:
            raise ValueError(f"recorded_motion: s = {t:g} is past the end of the recording ({end:g})")
        return tuple(float(c(t)) for c in curves)  # type: ignore[return-value]

    return motion
