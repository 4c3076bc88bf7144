"""Frozen, validated parameter sets for the plate, the flow, the wake and the solver.

Units follow Nuhait & Mook (2010): lengths of the plate are in chords ``c`` unless a name says
otherwise, angles in radians, speeds as the reduced speed ``V = U / (b omega_theta)`` with
``b = c/2``. Internally the simulation uses the paper's units (length ``l = c/N_el``, time
``l/U``); conversions live in :mod:`flutter_env.simulation`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field, fields

__all__ = [
    "Plate",
    "InitialState",
    "Flow",
    "WakeSettings",
    "SolverSettings",
    "SharpEdgedGust",
    "OneMinusCosineGust",
    "SinusoidalGust",
    "Turbulence",
    "Gust",
    "SweepSettings",
    "clearance",
]


def _check_finite(obj: object) -> None:
    """Every numeric field a finite real number (bools and None are checked by their owners)."""
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if isinstance(value, bool) or dataclasses.is_dataclass(value) or f.type in ("str", str):
            continue
        if value is None and "None" in str(f.type):  # an optional setting left unset
            continue
        if not isinstance(value, numbers.Real):
            raise TypeError(f"{type(obj).__name__}.{f.name} must be a real number, got {value!r}")
        if type(value) not in (int, float):  # NumPy scalars: plain Python numbers, so settings hash alike
            value = int(value) if isinstance(value, numbers.Integral) else float(value)
            object.__setattr__(obj, f.name, value)
        if not math.isfinite(value):
            raise ValueError(f"{type(obj).__name__}.{f.name} must be finite, got {value!r}")


def _require(condition: bool, owner: object, name: str, message: str) -> None:
    if not condition:
        value = getattr(owner, name)
        raise ValueError(f"{type(owner).__name__}.{name} = {value!r}: {message}")


# The heaviest plate accepted: a million times the air it displaces. Aeroelastic sections run
# from about 5 to 1000; far beyond, the air's loads vanish beside the inertia (no flutter in any
# air) and the flutter eigenproblem's terms overflow.
MAX_MASS_RATIO = 1e6


@dataclass(frozen=True)
class Plate:
    """Structural data of the rigid plate on plunge and pitch springs (Table 1 by default).

    Parameters
    ----------
    mu : float
        Mass ratio ``m / (pi rho b^2)``.
    sigma : float
        Frequency ratio ``omega_h / omega_theta``.
    r2 : float
        Squared radius of gyration about the elastic axis in semichords, ``I_e / (m b^2)``.
    a : float
        Elastic-axis position aft of mid-chord in semichords (``-1`` leading edge, ``1`` trailing edge).
    x0 : float
        Centre of mass aft of the elastic axis in semichords.
    plunge_cubic, pitch_cubic : float
        Cubic spring coefficients: the restoring forces are ``K_h h (1 + plunge_cubic (h/b)^2)``
        and ``K_theta theta (1 + pitch_cubic theta^2)``.
    plunge_damping, pitch_damping : float
        Viscous structural damping ratios of the uncoupled modes (``zeta_h``, ``zeta_theta``).
    """

    mu: float = 20.0
    sigma: float = 0.6
    r2: float = 0.25
    a: float = -0.4
    x0: float = 0.2
    plunge_cubic: float = 0.0
    pitch_cubic: float = 0.0
    plunge_damping: float = 0.0
    pitch_damping: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self)
        _require(0 < self.mu <= MAX_MASS_RATIO, self, "mu", f"the mass ratio must lie in (0, {MAX_MASS_RATIO:g}]")
        _require(self.sigma > 0, self, "sigma", "the frequency ratio must be positive")
        _require(-1.0 < self.a < 1.0, self, "a", "the elastic axis must lie inside the chord (-1 < a < 1)")
        _require(
            self.r2 > self.x0**2,
            self,
            "r2",
            f"need r2 > x0**2 = {self.x0**2:g} (the mass matrix must be positive definite)",
        )
        _require(self.plunge_damping >= 0, self, "plunge_damping", "damping ratios cannot be negative")
        _require(self.pitch_damping >= 0, self, "pitch_damping", "damping ratios cannot be negative")


@dataclass(frozen=True)
class InitialState:
    """Initial plunge (chords, positive down), pitch (rad, nose up) and their rates.

    Rates are per unit reduced time ``s = U t / b`` (semichords travelled), so they do not depend
    on the discretisation.
    """

    h: float = 0.0
    h_rate: float = 0.0
    theta: float = 0.05
    theta_rate: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self)


# Gust angles w_g/U beyond this leave the small-disturbance regime the frozen-gust model assumes
# (and the attached-flow plate with it): 0.2 rad is about 11 degrees.
MAX_GUST_ANGLE = 0.2


def _check_gust(gust: object) -> None:
    _check_finite(gust)
    for name in ("angle", "intensity"):
        if hasattr(gust, name) and not abs(getattr(gust, name)) <= MAX_GUST_ANGLE:
            raise ValueError(
                f"{type(gust).__name__}.{name} = {getattr(gust, name)!r}: the gust angle w_g/U must lie within "
                f"+-{MAX_GUST_ANGLE} rad (small disturbances)"
            )


@dataclass(frozen=True)
class SharpEdgedGust:
    """A vertical gust ``w_g = angle * U`` behind a sharp front (Kussner's problem).

    ``start`` is the reduced time ``s`` (semichords of travel) at which the front reaches the
    plate's leading edge; ``length`` chords of gust are tabulated behind the front (longer
    runs see its last value).
    """

    angle: float
    start: float = 0.0
    length: float = 400.0

    def __post_init__(self) -> None:
        _check_gust(self)
        _require(self.start >= 0, self, "start", "the front reaches the plate at s >= 0")
        _require(self.length > 0, self, "length", "must be positive")


@dataclass(frozen=True)
class OneMinusCosineGust:
    """The certification gust ``w_g = angle U (1 - cos(pi x / H_g)) / 2`` over ``0 <= x <= 2 H_g``
    behind its front (``gradient_length`` ``H_g`` in chords; the gust is ``2 H_g`` long)."""

    angle: float
    gradient_length: float = 2.0
    start: float = 0.0

    def __post_init__(self) -> None:
        _check_gust(self)
        _require(self.gradient_length > 0, self, "gradient_length", "must be positive (chords)")
        _require(self.start >= 0, self, "start", "the front reaches the plate at s >= 0")


@dataclass(frozen=True)
class SinusoidalGust:
    """``w_g = angle U sin(k s + phase)`` at the mid-chord (Sears' problem), convected with the stream.

    ``reduced_frequency`` is ``k = omega b / U``; the gust's wavelength is ``pi / k`` chords.
    """

    angle: float
    reduced_frequency: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        _check_gust(self)
        _require(self.reduced_frequency > 0, self, "reduced_frequency", "must be positive")


@dataclass(frozen=True)
class Turbulence:
    """Continuous vertical turbulence: a frozen random field with the Dryden or von Karman
    spectrum, generated from ``seed`` (same seed, same field, bit for bit).

    Parameters
    ----------
    intensity : float
        RMS vertical velocity over the free stream, ``sigma_w / U`` (an RMS gust angle).
    scale_length : float
        Integral scale ``L_w`` in chords.
    spectrum : str
        ``"dryden"`` or ``"von_karman"``.
    seed : int
        Seed of the random phases.
    length : float
        Chords of turbulence generated; the field repeats with this period.
    """

    intensity: float
    scale_length: float = 10.0
    spectrum: str = "von_karman"
    seed: int = 0
    length: float = 256.0

    def __post_init__(self) -> None:
        if self.spectrum not in ("dryden", "von_karman"):
            raise ValueError(f"Turbulence.spectrum = {self.spectrum!r}: choose 'dryden' or 'von_karman'")
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral) or self.seed < 0:
            raise ValueError(f"Turbulence.seed = {self.seed!r}: must be a non-negative integer")
        object.__setattr__(self, "spectrum", str(self.spectrum))
        _check_gust(self)
        _require(self.intensity >= 0, self, "intensity", "an RMS cannot be negative")
        _require(self.scale_length > 0, self, "scale_length", "must be positive (chords)")
        _require(
            self.length >= 8 * self.scale_length, self, "length", "generate at least 8 scale lengths of turbulence"
        )


Gust = SharpEdgedGust | OneMinusCosineGust | SinusoidalGust | Turbulence
GUST_TYPES = (SharpEdgedGust, OneMinusCosineGust, SinusoidalGust, Turbulence)


# The finest lattice accepted. A step's work grows as N_el^2 (wake sums) to N_el^3 (the dense solve)
# and a chord of travel takes N_el steps, so 1000 elements already take tenths of a second per step
# and minutes per chord, far beyond any study here (the finest, the extrapolation's 4 x 20, is 80).
# A larger number is a typo that would otherwise end in NumPy failing to allocate the
# (N_el + 1)^2 influence matrix.
MAX_ELEMENTS = 1000
# The longest hold of the moving wake's velocities, in steps: holds of 1 and 4 steps agree to
# 0.05 % (docs/validation.md); an 8-step hold blew up in a near-ground trial, before the moving
# wake was kept to free air, and longer holds have not been validated since.
MAX_MOVING_REFRESH = 4


@dataclass(frozen=True)
class Flow:
    """Operating point and discretisation.

    Parameters
    ----------
    reduced_speed : float
        ``V = U / (b omega_theta)``.
    height : float or None
        Height ``H`` of the elastic axis above the ground in chords; ``None`` or ``inf`` for no ground.
    n_elements : int
        Number of equal bound elements ``N_el`` (the time step is one element length of travel).
    initial : InitialState
        Initial structural state.
    gust : SharpEdgedGust, OneMinusCosineGust, SinusoidalGust, Turbulence or None
        A vertical gust convected with the stream (frozen); near the ground it is the field that
        respects the ground's impermeability (see :mod:`flutter_env.aero.gusts`).
    """

    reduced_speed: float = 2.1
    height: float | None = None
    n_elements: int = 20
    initial: InitialState = field(default_factory=InitialState)
    gust: Gust | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.initial, InitialState):
            raise TypeError(f"Flow.initial must be an InitialState, got {type(self.initial).__name__}")
        if self.gust is not None and not isinstance(self.gust, GUST_TYPES):
            raise TypeError(
                f"Flow.gust must be one of {[t.__name__ for t in GUST_TYPES]} or None, got {type(self.gust).__name__}"
            )
        if isinstance(self.height, numbers.Real) and math.isinf(self.height) and self.height > 0:
            object.__setattr__(self, "height", None)
        _check_finite(self)
        _require(self.reduced_speed > 0, self, "reduced_speed", "the reduced speed must be positive")
        if isinstance(self.n_elements, bool) or not isinstance(self.n_elements, numbers.Integral):
            raise TypeError(f"Flow.n_elements = {self.n_elements!r}: must be an integer")
        object.__setattr__(self, "n_elements", int(self.n_elements))
        _require(2 <= self.n_elements <= MAX_ELEMENTS, self, "n_elements", f"must lie in [2, {MAX_ELEMENTS}] elements")
        if self.height is not None:
            _require(self.height > 0, self, "height", "the elastic axis must start above the ground (H > 0)")

    @property
    def ground(self) -> bool:
        return self.height is not None

    def initial_clearance(self, plate: Plate) -> float:
        """Height above the ground, in chords, of the lowest point of the plate at the start."""
        return clearance(plate, self.height, self.initial.h, self.initial.theta)

    def check_against(self, plate: Plate) -> None:
        """Raise ``ValueError`` if the plate starts at or below the ground."""
        clearance = self.initial_clearance(plate)
        if clearance <= 0:
            raise ValueError(
                f"Flow.height = {self.height!r}: with initial h = {self.initial.h!r}, theta = "
                f"{self.initial.theta!r} the plate starts {abs(clearance):.4g} chords "
                "at or below the ground; raise the height or reduce the initial disturbance"
            )


def clearance(plate: Plate, height: float | None, h: float, theta: float) -> float:
    """Height in chords of the plate's lowest point over the ground (``inf`` without ground).

    ``h`` is the plunge in chords (down positive), ``theta`` the pitch (nose up).
    """
    if height is None:
        return math.inf
    drop = math.sin(theta) * (0.5 * (1.0 - plate.a) if theta > 0 else -0.5 * (1.0 + plate.a))
    return height - h - drop


@dataclass(frozen=True)
class WakeSettings:
    """Free-wake model and its far-wake treatment.

    The newest ``free_length`` chords of wake are free: every vortex moves with the velocity
    induced by all bound, free-wake, moving-wake and image vortices plus the free stream. In free
    air (no ground) the wake behind them keeps moving out to ``moving_length`` chords (or the free
    length, if longer) as coarsened elements that move with the velocity of all vortices and
    dipoles, computed every ``moving_refresh`` steps and extrapolated linearly in between; the free
    wake feels them, so the rolling-up sheet does not end in a cut at the free length. Older
    elements are frozen: they drift with the free stream and act on the plate through an expansion
    exact to round-off. Frozen and moving neighbours are merged into groups (circulation and dipole
    moment kept) while a group's length stays below ``coarsening`` times its distance behind the
    trailing edge, so a long wake costs little; what lies beyond ``length`` chords becomes one
    residual vortex that keeps the total circulation zero (Kelvin) and drifts with the free
    stream. ``moving_length=None`` freezes the wake right behind its free part everywhere.
    ``free_length=None`` keeps the whole wake free and uncut (cost grows as its length squared).
    A moving length beyond ``length`` stops there.

    Why 32 chords, and why not near the ground (the far-wake table of docs/validation.md): far
    from the ground the large-amplitude limit cycle depends on how far the sheet rolls up, with an
    error that rises and falls with the wake's wavelength (about 8.6 chords) inside an envelope
    that falls below about 0.3 % at 32 chords. Near the ground the wake and its image act on the
    plate like dipoles, every free length from 4 chords on is within 0.3 % of the uncut wake, and
    coarsened groups held between refreshes were driven into the wall, so the wake there is frozen
    behind its free part.

    ``core_radius`` is the Lamb-Oseen core radius in element lengths, applied to every
    vortex-induced velocity; at the lattice spacing (>= 0.5 element) its effect is below round-off.
    """

    free_length: float | None = 4.0
    moving_length: float | None = 32.0
    moving_refresh: int = 4
    length: float = 2000.0
    coarsening: float = 0.05
    core_radius: float = 0.1

    def __post_init__(self) -> None:
        _check_finite(self)
        if self.free_length is not None:
            _require(self.free_length > 0, self, "free_length", "must be positive (or None for an uncut free wake)")
            _require(self.length >= self.free_length, self, "length", "the wake cannot be shorter than its free part")
        if self.moving_length is not None:
            _require(
                self.moving_length > 0, self, "moving_length",
                "must be positive (or None: the wake is frozen right behind its free part)",
            )  # fmt: skip
        _require(
            type(self.moving_refresh) is int and 1 <= self.moving_refresh <= MAX_MOVING_REFRESH,
            self, "moving_refresh",
            f"must be a whole number of steps from 1 to {MAX_MOVING_REFRESH} (longer holds are not validated)",
        )  # fmt: skip
        _require(0 <= self.coarsening <= 0.2, self, "coarsening", "must lie in [0, 0.2] (0: no merging)")
        _require(0 < self.core_radius <= 0.2, self, "core_radius", "must lie in (0, 0.2] element lengths")


@dataclass(frozen=True)
class SolverSettings:
    """Settings of the iterated Hamming predictor-corrector.

    Parameters
    ----------
    tolerance : float
        The corrector is iterated until the largest change of the state, relative to its scale, is below this.
    max_iterations : int
        Corrector iterations allowed per step; exceeding them raises
        :class:`flutter_env.simulation.SimulationError`.
    geometric_nonlinearity : bool
        Keep the ``cos(theta)``, ``sin(theta)`` terms of Eqs. (1)-(2); ``False`` sets them to 1 and 0
        (the paper's check that the aerodynamics alone produces the LCO).
    aerodynamics : bool
        ``False`` switches the air off (in vacuo plate).
    acceleration : bool
        Find the corrector's fixed point by Broyden's quasi-Newton iteration (about half the
        iterates under a changing control moment); ``False``: the plain iteration of the paper.
        Both stop at the same test, so they agree to the tolerance.
    """

    tolerance: float = 1e-9
    max_iterations: int = 30
    geometric_nonlinearity: bool = True
    aerodynamics: bool = True
    acceleration: bool = True

    def __post_init__(self) -> None:
        for name in ("geometric_nonlinearity", "aerodynamics", "acceleration"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"SolverSettings.{name} must be a bool, got {getattr(self, name)!r}")
        _check_finite(self)
        _require(0 < self.tolerance < 1e-2, self, "tolerance", "must lie in (0, 1e-2)")
        _require(
            isinstance(self.max_iterations, int)
            and not isinstance(self.max_iterations, bool)
            and self.max_iterations >= 1,
            self,
            "max_iterations",
            "must be a positive integer",
        )


@dataclass(frozen=True)
class SweepSettings:
    """What the onset sweep runs, in semichords of travel and reduced speeds.

    The damping crossing is bracketed on ``coarse_speeds`` speeds over ``speed_range`` (default:
    0.75 to 1.15 times Theodorsen's V_c), then fitted on ``fine_speeds`` speeds within
    ``fine_half_width`` of the bracketed crossing (re-centred on the fitted crossing, up to
    ``REFINEMENTS`` times, while they do not bracket it). LCOs run at ``V_c + lco_offsets`` from
    ``theta0 = 0.05`` until steady (``limit_cycle``); where one strikes the ground both offsets are
    halved, up to ``CLEARANCE_RETRIES`` times, and the result records the offsets used; a large
    disturbance (``theta0 = 0.25``) at ``V_c - subcritical_offset`` tells a subcritical bifurcation
    (it keeps an LCO) from a supercritical one (it decays).
    """

    n_elements: int = 20
    speed_range: tuple[float, float] | None = None
    coarse_speeds: int = 7
    fine_speeds: int = 4
    fine_half_width: float = 0.02
    skip: float = 100.0
    window: float = 400.0
    lco_offsets: tuple[float, float] = (0.03, 0.06)
    subcritical_offset: float = 0.02
    lco_max_length: float = 20000.0

    def __post_init__(self) -> None:
        Flow(n_elements=self.n_elements)  # the same rule as every simulation
        if self.speed_range is not None:
            low, high = self.speed_range
            if not (0 < low < high and math.isfinite(high)):
                raise ValueError(f"SweepSettings.speed_range = {self.speed_range!r}: need 0 < V_min < V_max")
        for name in ("coarse_speeds", "fine_speeds"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 2:
                raise ValueError(f"SweepSettings.{name} = {value!r}: need an integer of at least 2")
        for name in ("fine_half_width", "window", "subcritical_offset", "lco_max_length"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SweepSettings.{name} = {value!r}: must be positive")
        if not (math.isfinite(self.skip) and self.skip >= 0):
            raise ValueError(f"SweepSettings.skip = {self.skip!r}: cannot be negative")
        first, second = self.lco_offsets
        if not (0 < first and 0 < second and first != second):
            raise ValueError(f"SweepSettings.lco_offsets = {self.lco_offsets!r}: need two different positive offsets")
