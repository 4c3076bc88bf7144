"""Task tiers of the benchmark: the registered ids beyond ``PlateFlutterGround-v0``.

| Tier        | Id                               | Actuator and sensors                              |
|-------------|----------------------------------|---------------------------------------------------|
| `ideal`     | `PlateFlutterGround-v0`          | ideal; h, h', theta, theta' exact                 |
| `realistic` | `PlateFlutterGroundRealistic-v0` | lag 1, rate 0.05, delay 3; h, theta, theta' noisy, delay 2 |
| `disturbed` | `PlateFlutterGroundDisturbed-v0` | as realistic                                      |
| `hard`      | `PlateFlutterGroundHard-v0`      | as realistic, rate 0.03                           |

| Tier        | Envelope                                                  | Air                    |
|-------------|-----------------------------------------------------------|------------------------|
| `ideal`     | V = 1.95, H = 0.5 (or the ranges given)                   | still                  |
| `realistic` | V in [1.9, 2.4], H in [0.25, 1] or free air (1 in 5)      | still                  |
| `disturbed` | as realistic                                              | von Karman turbulence  |
| `hard`      | V in [2.1, 2.6], H in [0.25, 0.5] or free air (1 in 5)    | severe turbulence      |

Every tier's sensor suite also measures the operating point (:data:`OPERATING_POINT`: airspeed
and the altimeter's height), with noise outside the ideal tier; a controller observes those
channels when it asks for them (``observations=...``), and the benchmark gives them to every
controller alike. The ideal tier trains on the realistic tier's envelope (:attr:`Tier.envelope`),
while ``PlateFlutterGround-v0`` itself starts at V = 1.95, H = 0.5.

Each tier is a set of :class:`~flutter_env.envs.plate_flutter_ground.PlateFlutterGroundEnv`
arguments; a keyword given to ``gymnasium.make`` overrides the tier's value. Why each value is
physically reasonable (the flutter frequency near the ground is about 0.42 rad per semichord, a
period of 15 semichords):

* actuator lag ``time_constant = 1`` semichord: a bandwidth of 2.4 times the flutter frequency
  (23 degrees of phase lag there), the low end of what aeroelastic wind-tunnel actuators have;
* ``rate_limit = 0.05`` per semichord: a full-authority (0.1) sinusoid at the flutter frequency
  needs 0.042, so full authority is just available at flutter, and a bang-bang swing takes 4
  semichords (a quarter period);
* ``delay = 3`` actuator steps and 2 sensor steps (0.3 and 0.2 semichords; 12 degrees together at
  the flutter frequency): computation, transport and filter latency;
* sensors: plunge and pitch (position transducers) and pitch rate (a rate gyro), with noise of
  0.002 chords, 0.002 rad (0.11 degrees) and 0.001 rad per semichord, about 1 % of the LCO's
  amplitudes; the plunge rate is not measured;
* envelope: from the near-ground onset (V_c = 1.73 at H = 0.25) past the free-air one (2.09) to
  2.4, 15 % above it, where the plate goes from no flutter (V = 1.9, H = 1) to a motion that
  strikes the ground within two cycles; free air in a fifth of the episodes; V and H drawn on
  a grid of 0.05 (187 starts to compute and cache, against 867 on the ideal tier's 0.01 x 0.05);
* turbulence (``disturbed``): von Karman, ``sigma_w / U = 0.01`` (0.6 degrees RMS gust angle,
  moderate turbulence) with an integral scale of 4 chords, of the order of the flight height as
  near the ground, and a new realisation at every reset. Starts are ``"auto"``: the developed
  LCO, or the switch-on state where the open loop reaches the ground first, or a disturbance
  where it decays;
* operating point: airspeed with 0.02 of noise in V (1 %, a pitot-static probe) and height
  with 0.01 chords (a radar altimeter over a smooth ground), the same noise on every step.

The hard tier (``hard``) is where a linear design falls short (docs/control.md shows the
gain-scheduled LQG's strikes and saturation there):

* ``rate_limit = 0.03`` per semichord: 70 % of the 0.042 that a full-authority sinusoid at the
  flutter frequency needs, a smaller actuator whose full moment is not available at flutter;
* envelope V in [2.1, 2.6] (from the free-air onset to 24 % above it) and H in [0.25, 0.5]
  chords or free air (1 in 5): close to the ground, where the open loop reaches the ground within
  two cycles over most of it and a controller is switched on in a large, fast-growing motion;
* turbulence: von Karman with ``sigma_w / U = 0.03`` (1.7 degrees RMS, severe turbulence), the
  same integral scale, a new realisation at every reset.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from flutter_env.envs.actuation import Actuator, Sensors
from flutter_env.envs.plate_flutter_ground import PlateFlutterGroundEnv
from flutter_env.envs.starts import on_grid
from flutter_env.params import Turbulence

__all__ = [
    "TIERS",
    "Tier",
    "make_tier",
    "envelope_cells",
    "warm_starts",
    "realistic",
    "disturbed",
    "hard",
    "realistic_vector",
    "disturbed_vector",
    "hard_vector",
    "ENVELOPE",
]

# See the module docstring for why each value is reasonable.
ENVELOPE = {  # what training draws on the ideal and realistic tiers
    "speed_range": (1.9, 2.4),
    "height_range": (0.25, 1.0),
    "free_air_probability": 0.2,
    "draw_grid": (0.05, 0.05),
    "start": "auto",
}
_NOISE = {"h": 0.002, "theta": 0.002, "theta_rate": 0.001, "reduced_speed": 0.02, "height": 0.01}
_REALISTIC = {
    "actuator": Actuator(time_constant=1.0, rate_limit=0.05, delay=3),
    "sensors": Sensors(noise=_NOISE, delay=2),
    "observations": ("h", "theta", "theta_rate"),
    **ENVELOPE,
}
_DISTURBED = {
    **_REALISTIC,
    "gust": Turbulence(intensity=0.01, scale_length=4.0, spectrum="von_karman"),
    "random_gust": True,
}
_HARD = {
    **_REALISTIC,
    "actuator": Actuator(time_constant=1.0, rate_limit=0.03, delay=3),
    "speed_range": (2.1, 2.6),
    "height_range": (0.25, 0.5),
    "gust": Turbulence(intensity=0.03, scale_length=4.0, spectrum="von_karman"),
    "random_gust": True,
}


@dataclass(frozen=True)
class Tier:
    """One task tier: its Gymnasium id, the environment arguments that define it, and the
    envelope its training draws from beyond them (the ideal tier's id starts at one point)."""

    name: str
    id: str
    settings: dict[str, Any]
    envelope: dict[str, Any] = field(default_factory=dict)

    def arguments(self, **overrides: Any) -> dict[str, Any]:
        """The tier's environment arguments with ``overrides`` applied."""
        return {**self.settings, **overrides}

    def training_arguments(self, **overrides: Any) -> dict[str, Any]:
        """The arguments of the env that training on the tier draws from (its envelope)."""
        return {**self.settings, **self.envelope, **overrides}


TIERS = {
    "ideal": Tier("ideal", "PlateFlutterGround-v0", {}, ENVELOPE),
    "realistic": Tier("realistic", "PlateFlutterGroundRealistic-v0", _REALISTIC),
    "disturbed": Tier("disturbed", "PlateFlutterGroundDisturbed-v0", _DISTURBED),
    "hard": Tier("hard", "PlateFlutterGroundHard-v0", _HARD),
}


def make_tier(name: str, **overrides: Any) -> PlateFlutterGroundEnv:
    """The tier's environment (without the time limit ``gymnasium.make`` adds)."""
    if name not in TIERS:
        raise ValueError(f"unknown tier {name!r}; choose from {list(TIERS)}")
    return PlateFlutterGroundEnv(**TIERS[name].arguments(**overrides))


def realistic(**kwargs: Any) -> PlateFlutterGroundEnv:
    """Entry point of ``PlateFlutterGroundRealistic-v0``."""
    return make_tier("realistic", **kwargs)


def disturbed(**kwargs: Any) -> PlateFlutterGroundEnv:
    """Entry point of ``PlateFlutterGroundDisturbed-v0``."""
    return make_tier("disturbed", **kwargs)


def hard(**kwargs: Any) -> PlateFlutterGroundEnv:
    """Entry point of ``PlateFlutterGroundHard-v0``."""
    return make_tier("hard", **kwargs)


def _vector(name: str, num_envs: int, **kwargs: Any):
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    return PlateFlutterGroundVectorEnv(num_envs, **TIERS[name].arguments(**kwargs))


def realistic_vector(num_envs: int = 1, **kwargs: Any):
    """Vector entry point of ``PlateFlutterGroundRealistic-v0`` (the batched vector env)."""
    return _vector("realistic", num_envs, **kwargs)


def disturbed_vector(num_envs: int = 1, **kwargs: Any):
    """Vector entry point of ``PlateFlutterGroundDisturbed-v0`` (the batched vector env)."""
    return _vector("disturbed", num_envs, **kwargs)


def hard_vector(num_envs: int = 1, **kwargs: Any):
    """Vector entry point of ``PlateFlutterGroundHard-v0`` (the batched vector env)."""
    return _vector("hard", num_envs, **kwargs)


def envelope_cells(arguments: dict[str, Any]) -> list[tuple[float, float | None]]:
    """Every (V, H) the resets of an env made with ``arguments`` can draw (H ``None``: free air)."""
    config = PlateFlutterGroundEnv(**arguments).config
    speeds: list[float] = [config.reduced_speed]
    heights: list[float | None] = [config.height]
    if config.speed_range is not None:
        (v0, v1), dv = config.speed_range, config.draw_grid[0]
        speeds = sorted({on_grid(v0 + k * dv, dv, (v0, v1)) for k in range(round((v1 - v0) / dv) + 1)})
    if config.height_range is not None:
        (h0, h1), dh = config.height_range, config.draw_grid[1]
        heights = [h for h in sorted({on_grid(h0 + k * dh, dh, (h0, h1)) for k in range(round((h1 - h0) / dh) + 1)})]
    heights += [None] if config.free_air_probability > 0 and None not in heights else []
    return [(v, h) for v in speeds for h in heights]


def warm_starts(arguments: dict[str, Any], n_jobs: int = -1, log_file=None) -> int:
    """Compute and cache the start of every cell an env made with ``arguments`` can draw
    (:func:`envelope_cells`), in parallel, so that training does not wait for them one reset at
    a time; returns the number of cells. These are the starts of the env's ``plate``: the plates
    of a ``plate_range`` are drawn from a continuum, and their starts computed at their resets."""
    from joblib import delayed

    from flutter_env.clusters import run_all

    cells = envelope_cells(arguments)
    jobs = [delayed(_start)(arguments, v, h) for v, h in cells]
    run_all(jobs, n_jobs, "starts of the envelope", unit="start", log_file=log_file)
    return len(cells)


def _start(arguments: dict[str, Any], reduced_speed: float, height: float | None) -> str:
    from flutter_env.envs.lco_cache import NoLimitCycle

    env = PlateFlutterGroundEnv(**{**arguments, "gust": None, "random_gust": False, "plate_range": None})
    try:
        return env.reset(seed=0, options={"reduced_speed": reduced_speed, "height": height})[1]["start"]
    except NoLimitCycle as missing:  # an LCO start where there is none: the reset will say so
        return missing.reason
