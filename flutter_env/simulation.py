"""The aeroelastic simulation: plate, air and integrator coupled, stepped one Delta t at a time.

User-facing units: plunge ``h`` in chords (positive down), pitch ``theta`` in radians (nose up),
time as reduced time ``s = U t / b`` (semichords travelled), rates ``d/ds``. One step is one
element length of travel, ``Delta s = 2 / N_el``. Positions (wake, field points) are in chords, in
a frame with the elastic axis at X = 0, the ground at Z = 0 (or the elastic axis' rest height at
Z = 0 without ground), X downstream.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flutter_env.aero.kernels import induced_velocity
from flutter_env.aero.uvlm import (
    AGE,
    CAPACITY,
    CFG_GROUND,
    CFG_ZREF,
    DIPOLE_X,
    DIPOLE_Z,
    FAR_FIELD_ORDER,
    GAMMA,
    MAX_AGE,
    N_FREE_MAX,
    N_WAKE,
    STEP,
    WAKE_ROWS,
    WEIGHT,
    X,
    Z,
    PlateWork,
    configuration,
    plate_points,
)
from flutter_env.coupled import NON_FINITE, NOT_CONVERGED, OK, WAKE_BELOW_GROUND
from flutter_env.coupled import coupled_step, initial_solution, prescribed_step
from flutter_env.params import Flow, Plate, SolverSettings, WakeSettings, clearance
from flutter_env.structure import structural_coefficients

__all__ = ["Simulation", "SimulationError", "resolve_contact_clearance", "Snapshot", "History", "harmonic_motion", "recorded_motion"]

HISTORY_FIELDS = ("s", "h", "h_rate", "theta", "theta_rate", "cn", "cm", "control")


def resolve_contact_clearance(value: float | None, n_elements: int) -> float:
    """The gap in chords that counts as touching the ground: ``value``, or half an element."""
    gap = 0.5 / n_elements if value is None else float(value)
    if not (math.isfinite(gap) and gap >= 0):
        raise ValueError(f"contact_clearance must be a non-negative gap in chords, got {value!r}")
    return gap


class SimulationError(RuntimeError):
    """The simulation cannot continue: corrector divergence, a non-finite state, or a wake
    vortex driven through the ground. ``cause`` names which."""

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


@dataclass(frozen=True)
class Snapshot:
    """Complete state of a simulation (structure, integrator histories, circulation, wake)."""

    arrays: dict[str, np.ndarray]
    history_length: int


# arrays that make up the dynamic state (scratch arrays are not part of it)
_STATE = ("y_hist", "f_hist", "b_hist", "pc_prev", "loads", "gamma", "wake", "counts", "residual", "far", "far_centre")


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
        self.plate = plate or Plate()
        self.flow = flow or Flow()
        self.wake_settings = wake or WakeSettings()
        self.solver = solver or SolverSettings()
        for name, value, kind in (
            ("plate", self.plate, Plate),
            ("flow", self.flow, Flow),
            ("wake", self.wake_settings, WakeSettings),
            ("solver", self.solver, SolverSettings),
        ):
            if not isinstance(value, kind):
                raise TypeError(f"Simulation: {name} must be a {kind.__name__}, got {type(value).__name__}")
        self.flow.check_against(self.plate)
        self.contact_clearance = resolve_contact_clearance(contact_clearance, self.flow.n_elements)
        if self.flow.initial_clearance(self.plate) <= self.contact_clearance:
            raise ValueError(
                f"Flow.height = {self.flow.height!r}: the plate starts within the contact clearance "
                f"({self.contact_clearance:.4g} c) of the ground; raise the height or reduce the initial disturbance"
            )
        self.motion = motion
        self.record_history = record_history
        n = self.flow.n_elements
        self.n_elements = n
        ws = self.wake_settings
        self._cfg = configuration(
            n, self.plate.a, ws.core_radius, self.flow.height, self.solver.aerodynamics, ws.coarsening
        )
        self._coeffs = structural_coefficients(
            self.plate, self.flow.reduced_speed, n, self.solver.geometric_nonlinearity
        )
        omega = 2.0 / (n * self.flow.reduced_speed)  # pitch frequency per step
        h_scale = 1e-3 * n / 2.0
        self._scale = np.array([h_scale, h_scale * omega, 1e-3, 1e-3 * omega])

        unbounded = 1 << 62
        if ws.free_length is None:
            n_free_max = max_age = unbounded
        else:
            n_free_max = max(1, int(round(ws.free_length * n)))
            max_age = int(round(ws.length * n))
        capacity = 256
        self._work = PlateWork(n)
        a = {}
        a["y_hist"] = np.zeros((4, 4))
        a["f_hist"] = np.zeros((3, 4))
        a["b_hist"] = np.zeros((3, 4))
        a["pc_prev"] = np.zeros(4)
        a["loads"] = np.zeros(2)
        a["gamma"] = np.zeros((2, n + 1))  # present and previous level
        a["wake"] = np.zeros((WAKE_ROWS, capacity))
        a["counts"] = np.zeros(6, dtype=np.int64)
        a["counts"][N_FREE_MAX] = n_free_max
        a["counts"][CAPACITY] = capacity
        a["counts"][MAX_AGE] = max_age
        a["residual"] = np.zeros(3)
        a["far"] = np.zeros(FAR_FIELD_ORDER, dtype=np.complex128)
        a["far_centre"] = np.zeros(2)
        self._a = a
        self._velocity = np.zeros((5, n + 2 + min(n_free_max, capacity)))
        self._hist = np.zeros((len(HISTORY_FIELDS), 1024))
        self._n_hist = 0
        self.last_iterations = 0

        init = self.flow.initial
        y0 = self._to_internal(init.h, init.h_rate, init.theta, init.theta_rate)
        if motion is not None:
            y0 = self._to_internal(*motion(0.0))
        a["y_hist"][0] = y0
        w = self._work
        initial_solution(
            self._cfg, self._coeffs, a["y_hist"], a["f_hist"], a["b_hist"], a["loads"], a["gamma"],
            a["wake"], a["counts"], a["far"], a["far_centre"],
            w.s_bound, w.s_cp, w.s_shed, w.matrix, w.rhs, w.points,
        )  # fmt: skip
        self._record(0.0)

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
        ValueError
            If ``control_moment`` is not finite.
        SimulationError
            If the plate reaches the ground (``cause="ground"``), the corrector does not converge,
            the state turns non-finite or a wake vortex is driven through the ground. The
            simulation is left at the failed level.
        """
        control = float(control_moment)
        if not math.isfinite(control):
            raise ValueError(f"Simulation.step: control_moment must be finite, got {control_moment!r}")
        a, w = self._a, self._work
        if self.motion is not None:
            if control != 0.0:
                raise ValueError("Simulation.step: a prescribed-motion simulation takes no control moment")
            s_new = (self.step_count + 1) * 2.0 / self.n_elements
            y_new = self._to_internal(*self.motion(s_new))
            status = prescribed_step(
                self._cfg, self._coeffs, y_new, a["y_hist"], a["f_hist"], a["b_hist"], a["loads"], a["gamma"],
                a["wake"], a["counts"], a["residual"], a["far"], a["far_centre"],
                w.s_bound, w.s_cp, w.s_shed, w.matrix, w.rhs, w.points, self._velocity,
            )  # fmt: skip
            iterations = 0
        else:
            status, iterations = coupled_step(
                self._cfg, self._coeffs, self._scale, self.solver.tolerance, self.solver.max_iterations, control,
                a["y_hist"], a["f_hist"], a["b_hist"], a["pc_prev"], a["loads"], a["gamma"],
                a["wake"], a["counts"], a["residual"], a["far"], a["far_centre"],
                w.s_bound, w.s_cp, w.s_shed, w.matrix, w.rhs, w.points, self._velocity,
            )  # fmt: skip
        self.last_iterations = iterations
        self._record(control)
        if status != OK:
            self._raise(status)
        if self.clearance <= self.contact_clearance:
            raise SimulationError(
                "ground", f"the plate reached the ground at step {self.step_count} (clearance {self.clearance:.4g} c)"
            )
        counts = a["counts"]
        if counts[N_WAKE] >= counts[CAPACITY] - 1:  # the next step needs one free column
            self._grow_wake()

    def run(self, n_steps: int, control_moment: float = 0.0, progress: bool = False) -> History:
        """Take ``n_steps`` steps with a constant control moment; return the history."""
        steps = range(int(n_steps))
        if progress:
            from tqdm.auto import tqdm

            steps = tqdm(steps, desc="steps", unit="step", mininterval=0.5)
        for _ in steps:
            self.step(control_moment)
        return self.history

    def _raise(self, status: int) -> None:
        level = self.step_count
        if status == NOT_CONVERGED:
            raise SimulationError(
                "corrector",
                f"the corrector did not converge in {self.solver.max_iterations} iterations at step {level} "
                f"(tolerance {self.solver.tolerance:g}); raise SolverSettings.max_iterations or the tolerance",
            )
        if status == NON_FINITE:
            raise SimulationError("non_finite", f"the state became non-finite at step {level} (numerical blow-up)")
        if status == WAKE_BELOW_GROUND:
            raise SimulationError("wake_ground", f"a wake vortex was driven through the ground at step {level}")
        raise SimulationError("unknown", f"step {level} failed with status {status}")

    def _grow_wake(self) -> None:
        a = self._a
        old = a["wake"]
        a["wake"] = np.concatenate([old, np.zeros_like(old)], axis=1)
        a["counts"][CAPACITY] = a["wake"].shape[1]
        self._velocity = np.zeros((5, self.n_elements + 2 + a["wake"].shape[1]))

    def _record(self, control: float) -> None:
        if not self.record_history:
            self._n_hist = 0  # keep only the present level
        if self._n_hist == self._hist.shape[1]:
            self._hist = np.concatenate([self._hist, np.zeros_like(self._hist)], axis=1)
        h, hr, th, thr = self._to_user(self._a["y_hist"][0])
        col = self._hist[:, self._n_hist]
        col[:] = (self.reduced_time, h, hr, th, thr, self._a["loads"][0], self._a["loads"][1], control)
        self._n_hist += 1

    # -- state access ---------------------------------------------------------------------
    @property
    def step_count(self) -> int:
        """Number of steps taken."""
        return int(self._a["counts"][STEP])

    @property
    def reduced_time(self) -> float:
        """Semichords travelled since the start."""
        return self.step_count * 2.0 / self.n_elements

    @property
    def state(self) -> tuple[float, float, float, float]:
        """``(h, h_rate, theta, theta_rate)`` in user units."""
        return self._to_user(self._a["y_hist"][0])

    @property
    def cn(self) -> float:
        return float(self._a["loads"][0])

    @property
    def cm(self) -> float:
        return float(self._a["loads"][1])

    @property
    def bound_circulation(self) -> np.ndarray:
        """Bound circulations (clockwise positive, per ``U c``), leading edge first."""
        return self._a["gamma"][0, : self.n_elements] / self.n_elements

    @property
    def shed_circulation(self) -> float:
        """Circulation of the vortex shed at the present level (per ``U c``)."""
        return float(self._a["gamma"][0, self.n_elements] / self.n_elements)

    @property
    def wake_positions(self) -> np.ndarray:
        """``(n_wake, 2)`` positions of the wake elements in chords, oldest first (shed vortex excluded).

        Free-wake elements are single vortices; far downstream an element may stand for a merged
        group (see :attr:`wake_weights`).
        """
        k = int(self._a["counts"][N_WAKE])
        return self._a["wake"][[X, Z], :k].T / self.n_elements

    @property
    def wake_circulation(self) -> np.ndarray:
        """Circulations of the wake elements (per ``U c``), oldest first."""
        k = int(self._a["counts"][N_WAKE])
        return self._a["wake"][GAMMA, :k] / self.n_elements

    @property
    def wake_weights(self) -> np.ndarray:
        """Number of shed vortices each wake element holds (1 for every free vortex)."""
        k = int(self._a["counts"][N_WAKE])
        return self._a["wake"][WEIGHT, :k].astype(int)

    @property
    def wake_ages(self) -> np.ndarray:
        """Steps since its youngest member was shed, for each wake element."""
        k = int(self._a["counts"][N_WAKE])
        return self._a["wake"][AGE, :k].astype(int)

    @property
    def residual_vortex(self) -> tuple[float, float, float]:
        """``(x, z, circulation)`` of the merged far wake (zero until vortices merge)."""
        r = self._a["residual"]
        return float(r[0] / self.n_elements), float(r[1] / self.n_elements), float(r[2] / self.n_elements)

    @property
    def total_circulation(self) -> float:
        """Bound + shed + wake + residual circulation: zero by Kelvin's theorem."""
        a = self._a
        k = int(a["counts"][N_WAKE])
        return float((a["gamma"][0].sum() + a["wake"][GAMMA, :k].sum() + a["residual"][2]) / self.n_elements)

    @property
    def wake_size(self) -> int:
        """Number of discrete wake vortices (free and frozen)."""
        return int(self._a["counts"][N_WAKE])

    def plate_points(self, n_points: int = 2) -> np.ndarray:
        """``(n_points, 2)`` points of the plate from leading to trailing edge, in chords."""
        n = self.n_elements
        s = np.linspace(0.0, n, n_points)
        x, z = np.empty(n_points), np.empty(n_points)
        y = self._a["y_hist"][0]
        plate_points(self._cfg, self._cfg[CFG_ZREF] - y[0], y[2], s, x, z)
        return np.column_stack([x, z]) / n

    @property
    def clearance(self) -> float:
        """Height of the lowest plate point above the ground in chords (``inf`` without ground)."""
        h, _, theta, _ = self.state
        return clearance(self.plate, self.flow.height, h, theta)

    def induced_velocity(self, x: np.ndarray, z: np.ndarray, free_stream: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Velocity (per U) induced at field points (chords) by all vortices and their images.

        ``free_stream=True`` adds the free stream; the default is the disturbance velocity. Merged
        far-wake groups act with their dipole moments.
        """
        n = self.n_elements
        xs = np.ascontiguousarray(np.ravel(x), dtype=float) * n
        zs = np.ascontiguousarray(np.ravel(z), dtype=float) * n
        u, w = np.zeros_like(xs), np.zeros_like(xs)
        a = self._a
        k = int(a["counts"][N_WAKE])
        bx, bz = np.empty(n + 1), np.empty(n + 1)
        y = a["y_hist"][0]
        s = np.append(self._work.s_bound, self._work.s_shed)
        plate_points(self._cfg, self._cfg[CFG_ZREF] - y[0], y[2], s, bx, bz)
        wake = a["wake"][:, :k]
        xv = np.concatenate([bx, wake[X], a["residual"][:1]])
        zv = np.concatenate([bz, wake[Z], a["residual"][1:2]])
        gv = np.concatenate([a["gamma"][0], wake[GAMMA], a["residual"][2:3]])
        ground = bool(self._cfg[CFG_GROUND])
        induced_velocity(xs, zs, xv, zv, gv, gv.size, self._cfg[2], ground, u, w)
        merged = wake[WEIGHT] > 1
        if np.any(merged):
            # u - i w = i D / (2 pi (z - z_e)^2), and the mirrored dipole for the image
            zp = (xs + 1j * zs)[:, None]
            ze = (wake[X, merged] + 1j * wake[Z, merged])[None, :]
            d = (wake[DIPOLE_X, merged] + 1j * wake[DIPOLE_Z, merged])[None, :]
            cw = (1j * d / (2 * np.pi * (zp - ze) ** 2)).sum(axis=1)
            if ground:
                cw -= (1j * np.conj(d) / (2 * np.pi * (zp - np.conj(ze)) ** 2)).sum(axis=1)
            u += cw.real
            w -= cw.imag
        u, w = u.reshape(np.shape(x)), w.reshape(np.shape(x))
        if free_stream:
            u = u + 1.0
        return u, w

    @property
    def history(self) -> History:
        """Histories from level 0 (or only the present level with ``record_history=False``)."""
        data = self._hist[:, : self._n_hist].copy()
        return History(**{name: data[i] for i, name in enumerate(HISTORY_FIELDS)})

    # -- snapshot and restore ---------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """A complete copy of the dynamic state; :meth:`restore` continues bit-identically."""
        return Snapshot(arrays={k: self._a[k].copy() for k in _STATE}, history_length=self._n_hist)

    def restore(self, snapshot: Snapshot) -> None:
        """Return to a state saved by :meth:`snapshot` of a simulation with the same settings."""
        arrays = snapshot.arrays
        if arrays["gamma"].shape != self._a["gamma"].shape or arrays["counts"][N_FREE_MAX] != self._a["counts"][N_FREE_MAX]:
            raise ValueError("Simulation.restore: the snapshot comes from a simulation with other settings")
        for key in _STATE:
            self._a[key] = arrays[key].copy()
        cap = self._a["wake"].shape[1]
        if self._velocity.shape[1] < self.n_elements + 2 + min(int(self._a["counts"][N_FREE_MAX]), cap):
            self._velocity = np.zeros((5, self.n_elements + 2 + cap))
        if self.record_history:
            self._n_hist = min(snapshot.history_length, self._n_hist)
        else:
            self._n_hist = 0
            self._record(0.0)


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
