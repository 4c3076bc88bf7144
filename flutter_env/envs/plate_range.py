"""Domain randomisation of the plate: :class:`PlateRange` draws each episode's structural data.

The env draws the plate at each reset after the hardware (:class:`~flutter_env.envs.actuation.HardwareRange`)
and before the start, so that an env with a plate range but no hardware range draws its
hardware's part of the stream as before. An episode of a drawn plate starts from that plate's
own developed motion (its LCO, switch-on state or a disturbance, as ``start`` says), computed on
the first reset that draws it and cached like every start (:mod:`flutter_env.envs.lco_cache`).
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np

from flutter_env.envs.checks import real_pair
from flutter_env.params import Plate

__all__ = ["PlateRange", "TRAINING_PLATES", "RANDOMISED_PARAMETERS"]

# The structural parameters a range may draw: mass ratio, frequency ratio, radius of gyration and
# centre of mass. The elastic axis stays where it is built: it sets the plate's geometry about
# the support (the clearance to the ground, the altimeter's reference), which a controller is told.
RANDOMISED_PARAMETERS = ("mu", "sigma", "r2", "x0")


@dataclass(frozen=True)
class PlateRange:
    """Each reset draws every parameter named here uniformly in its ``(low, high)`` range
    (``(v, v)``: always ``v``); ``None`` leaves it as the env's ``plate`` has it.

    The draws are independent, so every corner of the box must be a valid :class:`Plate` of the
    env's plate (checked at the env's construction: ``r2 > x0**2``). :data:`TRAINING_PLATES` is
    the range the benchmark's training may use.

    Parameters
    ----------
    mu : (float, float) or None
        Mass ratio ``m / (pi rho b^2)``.
    sigma : (float, float) or None
        Frequency ratio ``omega_h / omega_theta``.
    r2 : (float, float) or None
        Squared radius of gyration about the elastic axis, in semichords squared.
    x0 : (float, float) or None
        Centre of mass aft of the elastic axis, in semichords.
    """

    mu: tuple[float, float] | None = None
    sigma: tuple[float, float] | None = None
    r2: tuple[float, float] | None = None
    x0: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in RANDOMISED_PARAMETERS:
            value = getattr(self, name)
            if value is not None:  # None: the plate's own value, not drawn
                object.__setattr__(self, name, real_pair(f"PlateRange.{name}", value))

    @property
    def ranges(self) -> dict[str, tuple[float, float]]:
        """The drawn parameters and their ranges."""
        return {name: getattr(self, name) for name in RANDOMISED_PARAMETERS if getattr(self, name) is not None}

    def check(self, plate: Plate) -> None:
        """Raise ``ValueError`` (naming the corner) unless every corner of the box about
        ``plate`` is a valid plate."""
        ranges = self.ranges
        for corner in itertools.product(*ranges.values()):
            values = dict(zip(ranges, corner, strict=True))
            try:
                dataclasses.replace(plate, **values)
            except ValueError as error:
                raise ValueError(f"plate_range: its corner {values} is not a valid plate: {error}") from None

    def draw(self, rng: np.random.Generator, plate: Plate) -> Plate:
        """One plate of the range about ``plate``, from ``rng`` (one draw per parameter, always,
        so that the stream after it does not depend on which parameters are drawn)."""
        draws = rng.uniform(size=len(RANDOMISED_PARAMETERS))
        values = {}
        for name, u in zip(RANDOMISED_PARAMETERS, draws, strict=True):
            bounds = getattr(self, name)
            if bounds is not None:
                values[name] = float(bounds[0] + u * (bounds[1] - bounds[0]))
        return dataclasses.replace(plate, **values)


# The test split's other plates (agents.splits: mu = 25, x0 = 0.25, sigma = 0.5, r2 = 0.3, each
# apart from Table 1's 20, 0.2, 0.6, 0.25) and the validation split's (mu = 22) lie inside each
# range, none at its end, with Table 1's plate inside too: training sees plates about them all,
# never those plates exactly (a continuous draw).
TRAINING_PLATES = PlateRange(mu=(17.0, 28.0), sigma=(0.45, 0.65), r2=(0.22, 0.34), x0=(0.15, 0.28))
