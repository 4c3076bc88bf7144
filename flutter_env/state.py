"""The typed state of one simulation: configuration, dynamic state, work area, snapshots.

Everything the compiled step reads or writes is in four containers, all NamedTuples of scalars
and arrays (numba takes them as they are, and a measurement showed no cost over the positional
arrays they replace):

* :class:`Config` - what is fixed for a run (discretisation, ground, wake limits, corrector
  settings, and the :class:`~flutter_env.structure.Structure` coefficients);
* :class:`State` - what a step advances: the integrator histories (:class:`Integrator`), the
  loads and circulations, the wake (:class:`Wake`) and the far wake (:class:`FarWake`);
* :class:`Work` - scratch arrays of one step, preallocated so that the time loop allocates nothing;
* :class:`Snapshot` - a deep copy of a ``State`` plus the fingerprint of every setting that shapes
  the trajectory and of :data:`PHYSICS_VERSION`.

All quantities are in the paper's units: length one element ``l = c / N_el``, time ``l / U``.
Mutable counters are arrays of shape ``(1,)`` so that a kernel can advance them in place.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any, NamedTuple

import numpy as np

from flutter_env.aero.gusts import GustField, gust_field
from flutter_env.aero.kernels import far_field_scratch_shape
from flutter_env.params import Flow, Plate, SolverSettings, WakeSettings
from flutter_env.structure import Structure, structural_coefficients

__all__ = [
    "PHYSICS_VERSION",
    "FAR_FIELD_ORDER",
    "SHED_OFFSET",
    "Config",
    "Integrator",
    "Wake",
    "FarWake",
    "State",
    "Work",
    "Snapshot",
    "trajectory_settings",
    "fingerprint",
    "make_config",
    "make_state",
    "make_work",
    "grow_wake",
    "copy_state",
    "state_arrays",
    "state_from_arrays",
]

# Bump whenever a change of the numerics changes a trajectory (tests/test_state.py ties this
# number to a reference trajectory), so that cached limit cycles and snapshots of the old
# numerics are refused instead of silently mixed with the new.
PHYSICS_VERSION = 3

# The far wake acts on the plate through a Taylor series of this many terms about mid-chord:
# every element in it lies at least 3 chords from the mid-chord (uvlm.EXPANSION_SEPARATION half
# chords), so its terms fall off at least as 1/6^k at the plate and 16 are exact to 4e-13.
FAR_FIELD_ORDER = 16
# The shed vortex lies a quarter element behind the trailing edge, continuing the lumped-vortex
# lattice (bound vortex at the quarter point of each element).
SHED_OFFSET = 0.25
# Initial wake capacity in vortices; it doubles whenever it fills (a default 4-chord free wake
# at N_el = 20 holds 80, the coarsened far wake a few hundred).
INITIAL_WAKE_CAPACITY = 256
# Corrector convergence scales: a change is small against |value| + scale, with the scale a
# milliradian of pitch and a thousandth of a semichord of plunge (rates scaled by the pitch
# frequency), so that states passing through zero converge without an absolute tolerance.
PITCH_SCALE = 1e-3
PLUNGE_SCALE_SEMICHORDS = 1e-3
# "no limit" for the free-wake length and the wake age of an uncut free wake
UNBOUNDED = 1 << 62


class Config(NamedTuple):
    """What stays fixed over a run (paper units)."""

    n_elements: int
    s_elastic_axis: float  # elastic axis distance from the leading edge, in elements
    core_radius: float  # Lamb-Oseen core radius, in elements
    ground: bool
    z_reference: float  # rest height of the elastic axis (H N_el; 0 without ground)
    aerodynamics: bool  # False: the plate in vacuo
    coarsening: float  # far-wake merge ratio (0: no merging)
    n_free_max: int  # newest vortices that move freely
    max_moving_age: int  # steps up to which the (coarsened) wake behind the free one keeps moving
    moving_refresh: int  # steps between refreshes of the moving wake's velocities
    max_age: int  # steps after which a vortex joins the residual vortex
    tolerance: float  # corrector tolerance
    acceleration: bool  # quasi-Newton corrector iteration (False: plain)
    max_iterations: int  # corrector iterations allowed per step
    scale: np.ndarray  # (4,) absolute scales of (h, h', theta, theta') in the convergence test
    structure: Structure
    gust: GustField  # the tabulated gust (off in still air)
    prescribed: bool  # the plate follows a prescribed motion (the air alone responds)


class Integrator(NamedTuple):
    """Newest-first histories of the Hamming predictor-corrector, and the step counter."""

    y: np.ndarray  # (4, 4) states (h, h', theta, theta') at levels n, n-1, n-2, n-3
    rate: np.ndarray  # (3, 4) state rates without control at levels n, n-1, n-2
    control_influence: np.ndarray  # (3, 4) d(rate)/d(control) at the same levels
    predictor_error: np.ndarray  # (4,) predictor minus corrector of the last Hamming step
    # (4, 4) the corrector's quasi-Newton estimate of the inverse Jacobian of its scaled residual,
    # carried from step to step (-I: the plain iteration)
    corrector_inverse_jacobian: np.ndarray
    step: np.ndarray  # (1,) int64: steps taken


class Wake(NamedTuple):
    """Wake elements, oldest first: ``count[0]`` of ``capacity`` slots are in use.

    An element is a single shed vortex or, far downstream, a merged group that keeps the
    group's circulation and dipole moment.
    """

    x: np.ndarray  # (capacity,) position downstream of the elastic axis
    z: np.ndarray  # (capacity,) height above the ground (or the rest height without ground)
    gamma: np.ndarray  # (capacity,) circulation, clockwise positive, per U l
    dipole_x: np.ndarray  # (capacity,) dipole moment of a merged group about its position
    dipole_z: np.ndarray  # (capacity,)
    weight: np.ndarray  # (capacity,) number of shed vortices the element holds
    age: np.ndarray  # (capacity,) steps since its youngest member was shed
    # (capacity,) velocity of a moving-wake element, or the moving wake's velocity at a free
    # vortex, extrapolated between refreshes
    u_held: np.ndarray
    w_held: np.ndarray
    u_slope: np.ndarray  # (capacity,) their change per step between refreshes
    w_slope: np.ndarray
    count: np.ndarray  # type: ignore[assignment]  # (1,) int64: elements in use (the kernels' name; shadows tuple.count)


class FarWake(NamedTuple):
    """The frozen far wake as seen by the plate, and the residual vortex beyond the wake length."""

    coefficients: np.ndarray  # (FAR_FIELD_ORDER,) complex Taylor coefficients of u - i w
    centre: np.ndarray  # (2,) expansion centre (the mid-chord)
    residual_x: np.ndarray  # (1,) position of the residual vortex
    residual_z: np.ndarray  # (1,)
    residual_gamma: np.ndarray  # (1,) its circulation (keeps the total zero)
    n_merged: np.ndarray  # (1,) int64: shed vortices absorbed into the residual vortex


class State(NamedTuple):
    """Everything a step advances."""

    integrator: Integrator
    loads: np.ndarray  # (2,) C_n, C_m at the present level
    circulation: np.ndarray  # (2, N + 1) bound + shed circulations, present and previous level
    wake: Wake
    far: FarWake


class Work(NamedTuple):
    """Scratch arrays of one step (no state; contents are meaningless between steps)."""

    s_points: np.ndarray  # (2 N,) stations from the leading edge of the control points, then of the bound vortices
    s_shed: np.ndarray  # (1,) station of the shed vortex
    matrix: np.ndarray  # (N + 1, N + 1) influence matrix with Kelvin's row
    rhs: np.ndarray  # (N + 1,)
    vortex_x: np.ndarray  # (N + 1,) bound vortices then the shed vortex
    vortex_z: np.ndarray  # (N + 1,)
    # the plate's points as one set of targets (one pass over the wake serves both):
    points_x: np.ndarray  # (2 N,) control points, then bound vortices
    points_z: np.ndarray  # (2 N,)
    points_u: np.ndarray  # (2 N,) induced velocity there
    points_w: np.ndarray  # (2 N,)
    source_x: np.ndarray  # (N + 2 + capacity,) vortices that convect the wake
    source_z: np.ndarray
    source_gamma: np.ndarray
    target_u: np.ndarray  # (N + 2 + capacity,) their induced velocity
    target_w: np.ndarray
    close: np.ndarray  # (N + 2 + capacity,) bool: points within a vortex core (induced_velocity's scratch)
    moving_u: np.ndarray  # (capacity,) velocity of the moving-wake elements at a refresh
    moving_w: np.ndarray
    moving_close: np.ndarray  # (capacity,) bool: induced_velocity's scratch for them
    zero: np.ndarray  # (1,) zero (the residual vortex's dipole)
    far_extra: np.ndarray  # (FAR_FIELD_ORDER,) complex: the residual vortex's far-field terms
    moving_coefficients: np.ndarray  # (FAR_FIELD_ORDER,) complex: the far moving wake about the free wake
    shed_feel: np.ndarray  # (4,) the moving wake's velocity at the shed vortex (u, w) and its slope
    far_scratch: np.ndarray  # far_field_scratch_shape(FAR_FIELD_ORDER): the far-field terms of a block
    kinematics: np.ndarray  # (4,) plate kinematics of an iterate
    predicted: np.ndarray  # (4,) corrector iterates and rates of one step
    iterate: np.ndarray
    corrected: np.ndarray
    rate: np.ndarray
    influence: np.ndarray
    y_new: np.ndarray  # (4,) the new level's state: the corrector's final value, or the prescribed one
    residual: np.ndarray  # (4,) the quasi-Newton corrector's scaled residual, its last value and last step
    last_residual: np.ndarray
    last_change: np.ndarray
    forcing: np.ndarray  # (3, 4) rates with the step's control, f_k + b_k u
    gamma_prev: np.ndarray  # (2, N + 1) circulations of the two previous levels


def trajectory_settings(plate: Plate, flow: Flow, wake: WakeSettings, solver: SolverSettings) -> dict:
    """The settings that shape a trajectory from a given state, flattened to ``"group.name"``.

    The initial state is left out (a restored state replaces it), the contact clearance (it
    ends a run, it does not change it) and the gust (an input like the control moment: a
    still-air limit cycle is a valid start for a gusty run).
    """
    settings = {"physics_version": PHYSICS_VERSION}
    groups: dict[str, Any] = {"plate": plate, "flow": flow, "wake": wake, "solver": solver}
    for group, value in groups.items():
        for name, item in dataclasses.asdict(value).items():
            if group == "flow" and name == "initial":
                continue
            if group == "flow" and name == "gust":
                continue  # an input, like the control moment: any state of these settings can meet it
            settings[f"{group}.{name}"] = item
    return settings


def fingerprint(settings: dict) -> str:
    """A short stable hash of :func:`trajectory_settings`."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:24]


class Snapshot(NamedTuple):
    """A complete copy of a simulation's state, with what it takes to continue it.

    ``level`` holds the present history record ``(s, h, h_rate, theta, theta_rate, cn, cm,
    control)`` in user units, so that a restored history continues from the snapshot's ``s``.
    """

    state: State
    level: np.ndarray  # (8,)
    settings: dict
    fingerprint: str


def make_config(
    plate: Plate, flow: Flow, wake: WakeSettings, solver: SolverSettings, prescribed: bool = False
) -> Config:
    """The configuration of a run (paper units); ``prescribed`` for a plate in prescribed motion."""
    n = flow.n_elements
    v = flow.reduced_speed
    if wake.free_length is None:
        n_free_max = max_age = max_moving_age = UNBOUNDED
    else:
        n_free_max = max(1, int(round(wake.free_length * n)))
        max_age = int(round(wake.length * n))
        # the moving wake is a free-air treatment: near the ground its coarsened groups, held over
        # refreshes, were driven into the wall (and the free wake needs none there, see WakeSettings)
        moving = wake.free_length if wake.moving_length is None or flow.ground else min(wake.moving_length, wake.length)
        max_moving_age = max(n_free_max, int(round(moving * n)))
    omega = 2.0 / (n * v)  # pitch frequency per step
    h_scale = PLUNGE_SCALE_SEMICHORDS * n / 2.0
    return Config(
        n_elements=n,
        s_elastic_axis=(1.0 + plate.a) * n / 2.0,
        core_radius=float(wake.core_radius),
        ground=flow.ground,
        z_reference=flow.height * n if flow.height is not None else 0.0,
        aerodynamics=bool(solver.aerodynamics),
        coarsening=float(wake.coarsening),
        n_free_max=n_free_max,
        max_moving_age=max_moving_age,
        moving_refresh=int(wake.moving_refresh),
        max_age=max_age,
        tolerance=float(solver.tolerance),
        acceleration=bool(solver.acceleration),
        max_iterations=int(solver.max_iterations),
        scale=np.array([h_scale, h_scale * omega, PITCH_SCALE, PITCH_SCALE * omega]),
        structure=structural_coefficients(plate, v, n, solver.geometric_nonlinearity),
        gust=gust_field(flow.gust, n, (1.0 + plate.a) * n / 2.0, flow.height),
        prescribed=bool(prescribed),
    )


def _counter() -> np.ndarray:
    return np.zeros(1, dtype=np.int64)


def _wake(capacity: int) -> Wake:
    return Wake._make([*(np.zeros(capacity) for _ in Wake._fields[:-1]), _counter()])


def make_state(config: Config, y0: np.ndarray, capacity: int = INITIAL_WAKE_CAPACITY) -> State:
    """A state at level 0 with the structural state ``y0`` (paper units) and no wake."""
    integrator = Integrator(
        y=np.zeros((4, 4)),
        rate=np.zeros((3, 4)),
        control_influence=np.zeros((3, 4)),
        predictor_error=np.zeros(4),
        corrector_inverse_jacobian=-np.eye(4),
        step=_counter(),
    )
    integrator.y[0] = y0
    far = FarWake(
        coefficients=np.zeros(FAR_FIELD_ORDER, dtype=np.complex128),
        centre=np.zeros(2),
        residual_x=np.zeros(1),
        residual_z=np.zeros(1),
        residual_gamma=np.zeros(1),
        n_merged=_counter(),
    )
    n = config.n_elements
    return State(integrator, np.zeros(2), np.zeros((2, n + 1)), _wake(capacity), far)


def _capacity_arrays(config: Config, capacity: int) -> dict[str, np.ndarray]:
    """The scratch arrays whose length follows the wake's capacity (made anew when it grows)."""
    m = config.n_elements + 2 + min(config.n_free_max, capacity)
    arrays = {name: np.zeros(m) for name in ("source_x", "source_z", "source_gamma", "target_u", "target_w")}
    moving = {name: np.zeros(capacity) for name in ("moving_u", "moving_w")}
    flags = {"close": np.zeros(m, dtype=np.bool_), "moving_close": np.zeros(capacity, dtype=np.bool_)}
    return {**arrays, **moving, **flags}


# the (4,) scratch vectors of a step: kinematics, the corrector's values and its quasi-Newton iterates
VECTORS_OF_A_STEP = (
    *("kinematics", "predicted", "iterate", "corrected", "rate", "influence", "y_new"),
    *("residual", "last_residual", "last_change"),
)


def make_work(config: Config, capacity: int = INITIAL_WAKE_CAPACITY) -> Work:
    """Scratch arrays for a wake of ``capacity`` elements."""
    n = config.n_elements
    return Work(
        s_points=np.concatenate([np.arange(n) + 0.75, np.arange(n) + 0.25]),
        s_shed=np.array([n + SHED_OFFSET]),
        matrix=np.zeros((n + 1, n + 1)),
        rhs=np.zeros(n + 1),
        vortex_x=np.zeros(n + 1),
        vortex_z=np.zeros(n + 1),
        **{name: np.zeros(2 * n) for name in ("points_x", "points_z", "points_u", "points_w")},
        **_capacity_arrays(config, capacity),
        zero=np.zeros(1),
        far_extra=np.zeros(FAR_FIELD_ORDER, dtype=np.complex128),
        moving_coefficients=np.zeros(FAR_FIELD_ORDER, dtype=np.complex128),
        shed_feel=np.zeros(4),
        far_scratch=np.zeros(far_field_scratch_shape(FAR_FIELD_ORDER)),
        **{name: np.zeros(4) for name in VECTORS_OF_A_STEP},
        forcing=np.zeros((3, 4)),
        gamma_prev=np.zeros((2, n + 1)),
    )


def grow_wake(config: Config, state: State, work: Work) -> tuple[State, Work]:
    """Double the wake capacity (the elements in use are kept)."""
    wake = state.wake
    grown = Wake._make([*(np.concatenate([a, np.zeros_like(a)]) for a in wake[:-1]), wake.count])
    return state._replace(wake=grown), work._replace(**_capacity_arrays(config, grown.x.shape[0]))


def _copy(value):
    if isinstance(value, np.ndarray):
        return value.copy()
    return type(value)(*(_copy(item) for item in value))


def copy_state(state: State) -> State:
    """A deep copy (every array copied)."""
    return _copy(state)


def state_arrays(state: State) -> dict[str, np.ndarray]:
    """The state's arrays keyed by their path, e.g. ``"wake.x"`` (for saving)."""
    out: dict[str, np.ndarray] = {}
    for name, value in zip(State._fields, state):
        if isinstance(value, np.ndarray):
            out[name] = value
        else:
            group: Any = value  # one of the state's NamedTuples of arrays
            for field, array in zip(group._fields, group):
                out[f"{name}.{field}"] = array
    return out


def state_from_arrays(arrays: dict[str, np.ndarray], config: Config) -> State:
    """Rebuild a state saved by :func:`state_arrays`; ``ValueError`` names what is missing or wrong.

    Shapes and dtypes are checked against the configuration, so a file of another
    discretisation or a damaged one is refused rather than restored.
    """
    template = make_state(config, np.zeros(4), capacity=1)
    parts: dict[str, Any] = {}
    for name, value in zip(State._fields, template):
        if isinstance(value, np.ndarray):
            parts[name] = _checked(arrays, name, value, config)
        else:
            group: Any = value  # one of the state's NamedTuples of arrays
            fields = {f: _checked(arrays, f"{name}.{f}", v, config) for f, v in zip(group._fields, group)}
            parts[name] = type(group)(**fields)
    wake = parts["wake"]
    capacity = wake.x.shape[0]
    if any(a.shape != (capacity,) for a in wake[:-1]) or not 0 <= wake.count[0] < capacity:
        raise ValueError("the wake arrays disagree in length or with the element count")
    return State(**parts)


def _checked(arrays: dict, key: str, template: np.ndarray, config: Config) -> np.ndarray:
    if key not in arrays:
        raise ValueError(f"the saved state has no array {key!r}")
    value = np.asarray(arrays[key])
    resizable = key.startswith("wake.") and key != "wake.count"
    if (
        value.dtype != template.dtype
        or value.ndim != template.ndim
        or (not resizable and value.shape != template.shape)
    ):
        raise ValueError(
            f"the saved array {key!r} has dtype {value.dtype} and shape {value.shape}, "
            f"expected {template.dtype} and {'(capacity,)' if resizable else template.shape}"
        )
    if not np.all(np.isfinite(value)):
        raise ValueError(f"the saved array {key!r} holds non-finite values")
    return np.array(value)  # an owned, writable copy
