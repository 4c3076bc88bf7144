"""Typed results of the open-loop flutter analyses: the onset sweep over heights, the
Richardson-extrapolated critical speeds and the flutter-boundary map, with their JSON round-trip.

The attributes are named from the field; the JSON keys are the onset CLI's documented schema
(``onset.json``, ``boundary_map.json``: ``H``, ``V_c_damping``, ...). A height of ``None`` is
free air (no ground); a growth rate of ``None`` is a response that grew out of the fit window.
The CLI adds ``conventions`` and ``elapsed_s`` to the files; loading ignores them.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flutter_env.params import Plate, SweepSettings
from flutter_env.theodorsen import FlutterSolution

__all__ = [
    "LimitCycle",
    "GrowthRate",
    "HeightOnset",
    "CriticalSpeedLevel",
    "Extrapolation",
    "OnsetSweep",
    "BoundaryMap",
]

# Keys a driver adds to a saved result beside the result itself (what nulls mean, how long it took).
METADATA = ("conventions", "elapsed_s")


@dataclass(frozen=True)
class LimitCycle:
    """A limit cycle: pitch (rad) and plunge (chords) amplitudes, frequency per semichord, whether
    the amplitude test judged it steady, the steps it ran, and whether the plate came within half
    an element of the ground (then the run stops: the lattice cannot resolve the gap)."""

    reduced_speed: float
    pitch_amplitude: float
    plunge_amplitude: float
    frequency: float
    steady: bool
    steps: int
    ground_strike: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {
            "V": self.reduced_speed,
            "pitch_amplitude": self.pitch_amplitude,
            "plunge_amplitude": self.plunge_amplitude,
            "frequency": self.frequency,
            "steady": self.steady,
            "steps": self.steps,
            "ground_strike": self.ground_strike,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LimitCycle:
        return cls(
            reduced_speed=float(data["V"]),
            pitch_amplitude=float(data["pitch_amplitude"]),
            plunge_amplitude=float(data["plunge_amplitude"]),
            frequency=float(data["frequency"]),
            steady=bool(data["steady"]),
            steps=int(data["steps"]),
            ground_strike=bool(data["ground_strike"]),
        )


@dataclass(frozen=True)
class GrowthRate:
    """The small-amplitude growth rate (per semichord) at one reduced speed; ``rate`` is ``None``
    where the response grew out of the fit window (strongly unstable)."""

    reduced_speed: float
    rate: float | None

    @classmethod
    def of(cls, reduced_speed: float, rate: float) -> GrowthRate:
        """From a fitted rate, ``None`` where it is not finite."""
        return cls(float(reduced_speed), float(rate) if math.isfinite(rate) else None)

    def to_dict(self) -> dict[str, Any]:
        return {"V": self.reduced_speed, "rate": self.rate}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GrowthRate:
        return cls(float(data["V"]), None if data["rate"] is None else float(data["rate"]))


@dataclass(frozen=True)
class HeightOnset:
    """The onset of flutter at one height.

    Attributes
    ----------
    height : float | None
        Height of the elastic axis (chords); ``None`` in free air.
    coarse : tuple[GrowthRate, ...]
        The growth rates that bracket the damping crossing.
    critical_speed, critical_speed_uncertainty : float | None
        The damping crossing V_c fitted on ``growth_rates`` and its standard error; ``None``
        where the damping does not change sign in the speed range (``note`` says where).
    critical_speed_eq12 : float | None
        V_c from the amplitudes of the two ``lco`` (the paper's Eq. 12); ``None`` where a cycle
        is unsteady or strikes the ground.
    growth_rates : tuple[GrowthRate, ...]
        The fine speeds around the crossing and their rates.
    bracketed : bool | None
        Whether the fine rates change sign (the crossing is interpolated, not extrapolated).
    lco : tuple[LimitCycle, ...]
        The limit cycles at ``critical_speed + lco_offsets``.
    lco_offsets : tuple[float, ...]
        The speed offsets used (halved where a cycle struck the ground).
    below_onset : LimitCycle | None
        A large disturbance just below V_c: it keeps a cycle if the bifurcation is subcritical.
    bifurcation : str | None
        ``"supercritical"`` or ``"subcritical"``.
    note : str | None
        Why there is no crossing.
    """

    height: float | None
    coarse: tuple[GrowthRate, ...]
    critical_speed: float | None
    critical_speed_uncertainty: float | None
    critical_speed_eq12: float | None
    growth_rates: tuple[GrowthRate, ...] = ()
    bracketed: bool | None = None
    lco: tuple[LimitCycle, ...] = ()
    lco_offsets: tuple[float, ...] = ()
    below_onset: LimitCycle | None = None
    bifurcation: str | None = None
    note: str | None = None

    @property
    def flutters(self) -> bool:
        """Whether a damping crossing was found in the speed range."""
        return self.critical_speed is not None

    def to_dict(self) -> dict[str, Any]:
        return {
            "H": self.height,
            "coarse": [p.to_dict() for p in self.coarse],
            "V_c_damping": self.critical_speed,
            "V_c_damping_uncertainty": self.critical_speed_uncertainty,
            "V_c_eq12": self.critical_speed_eq12,
            "growth_rates": [p.to_dict() for p in self.growth_rates],
            "bracketed": self.bracketed,
            "lco": [c.to_dict() for c in self.lco],
            "lco_offsets": list(self.lco_offsets),
            "below_onset": None if self.below_onset is None else self.below_onset.to_dict(),
            "bifurcation": self.bifurcation,
            "note": self.note,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HeightOnset:
        below = data.get("below_onset")
        return cls(
            height=_optional_float(data["H"]),
            coarse=tuple(GrowthRate.from_dict(p) for p in data["coarse"]),
            critical_speed=_optional_float(data["V_c_damping"]),
            critical_speed_uncertainty=_optional_float(data["V_c_damping_uncertainty"]),
            critical_speed_eq12=_optional_float(data["V_c_eq12"]),
            growth_rates=tuple(GrowthRate.from_dict(p) for p in data.get("growth_rates", [])),
            bracketed=data.get("bracketed"),
            lco=tuple(LimitCycle.from_dict(c) for c in data["lco"]),
            lco_offsets=tuple(float(d) for d in data.get("lco_offsets", [])),
            below_onset=None if below is None else LimitCycle.from_dict(below),
            bifurcation=data["bifurcation"],
            note=data.get("note"),
        )


@dataclass(frozen=True)
class CriticalSpeedLevel:
    """The damping-crossing V_c found with ``n_elements`` bound elements (``None``: not bracketed)."""

    n_elements: int
    critical_speed: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"n_elements": self.n_elements, "V_c": self.critical_speed}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CriticalSpeedLevel:
        return cls(int(data["n_elements"]), _optional_float(data["V_c"]))


@dataclass(frozen=True)
class Extrapolation:
    """V_c at one height on successively doubled lattices and its Richardson extrapolation.

    ``extrapolated`` is ``None`` where a level found no bracketed crossing or (three levels) the
    speeds do not converge monotonically; ``order`` is the order used, ``order_observed`` whether
    it was measured (three levels) or assumed (1, two levels); ``error_estimate`` bounds the error.
    """

    height: float | None
    levels: tuple[CriticalSpeedLevel, ...]
    extrapolated: float | None = None
    order: float | None = None
    order_observed: bool = False
    error_estimate: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "H": self.height,
            "V_c_levels": [level.to_dict() for level in self.levels],
            "V_c_extrapolated": self.extrapolated,
            "order": self.order,
            "order_observed": self.order_observed,
            "error_estimate": self.error_estimate,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Extrapolation:
        return cls(
            height=_optional_float(data["H"]),
            levels=tuple(CriticalSpeedLevel.from_dict(level) for level in data["V_c_levels"]),
            extrapolated=_optional_float(data["V_c_extrapolated"]),
            order=_optional_float(data["order"]),
            order_observed=bool(data["order_observed"]),
            error_estimate=_optional_float(data["error_estimate"]),
        )


@dataclass(frozen=True)
class OnsetSweep:
    """The onset sweep of one plate: Theodorsen's far-field flutter point, one :class:`HeightOnset`
    per height (in the order asked for), and optionally the extrapolated critical speeds."""

    plate: Plate
    settings: SweepSettings
    theodorsen: FlutterSolution
    heights: tuple[HeightOnset, ...]
    extrapolation: tuple[Extrapolation, ...] | None = None

    def at(self, height: float | None) -> HeightOnset:
        """The result at ``height`` (``None``: free air)."""
        for entry in self.heights:
            if entry.height == height:
                return entry
        raise KeyError(f"the sweep has no height {height!r}; it has {[e.height for e in self.heights]}")

    @property
    def fluttering(self) -> tuple[HeightOnset, ...]:
        """The heights where a damping crossing was found."""
        return tuple(entry for entry in self.heights if entry.flutters)

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "plate": dataclasses.asdict(self.plate),
            "settings": dataclasses.asdict(self.settings),
            "theodorsen": dataclasses.asdict(self.theodorsen),
            "results": [entry.to_dict() for entry in self.heights],
        }
        if self.extrapolation is not None:
            data["extrapolation"] = [entry.to_dict() for entry in self.extrapolation]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> OnsetSweep:
        _check_keys(data, {"plate", "settings", "theodorsen", "results", "extrapolation"}, "an onset sweep")
        extrapolation = data.get("extrapolation")
        return cls(
            plate=Plate(**data["plate"]),
            settings=_settings(data["settings"]),
            theodorsen=FlutterSolution(**data["theodorsen"]),
            heights=tuple(HeightOnset.from_dict(entry) for entry in data["results"]),
            extrapolation=None if extrapolation is None else tuple(Extrapolation.from_dict(e) for e in extrapolation),
        )

    @classmethod
    def load(cls, path: Path) -> OnsetSweep:
        """An ``onset.json`` written by ``python -m flutter_env.onset``."""
        try:
            return cls.from_dict(json.loads(Path(path).read_text()))
        except (KeyError, TypeError) as err:
            raise ValueError(f"{path}: not an onset sweep of this version ({type(err).__name__}: {err})") from err


@dataclass(frozen=True)
class BoundaryMap:
    """The flutter boundary V_c(H, parameter) of a plate: ``critical_speeds[i][j]`` at
    ``values[i]`` of ``parameter`` and ``heights[j]`` (``None`` where no crossing was bracketed),
    beside Theodorsen's far-field V_c at each value (``None`` where the V-g solution has none)."""

    plate: Plate
    parameter: str
    values: tuple[float, ...]
    heights: tuple[float | None, ...]
    critical_speeds: tuple[tuple[float | None, ...], ...]
    theodorsen: tuple[float | None, ...]
    settings: SweepSettings

    def to_dict(self) -> dict[str, Any]:
        return {
            "plate": dataclasses.asdict(self.plate),
            "parameter": self.parameter,
            "values": list(self.values),
            "heights": list(self.heights),
            "V_c": [list(row) for row in self.critical_speeds],
            "theodorsen": list(self.theodorsen),
            "settings": dataclasses.asdict(self.settings),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BoundaryMap:
        known = {"plate", "parameter", "values", "heights", "V_c", "theodorsen", "settings"}
        _check_keys(data, known, "a boundary map")
        return cls(
            plate=Plate(**data["plate"]),
            parameter=data["parameter"],
            values=tuple(float(v) for v in data["values"]),
            heights=tuple(_optional_float(h) for h in data["heights"]),
            critical_speeds=tuple(tuple(_optional_float(v) for v in row) for row in data["V_c"]),
            theodorsen=tuple(_optional_float(v) for v in data["theodorsen"]),
            settings=_settings(data["settings"]),
        )


def _optional_float(value: Any) -> float | None:
    return None if value is None else float(value)


def _settings(data: dict[str, Any]) -> SweepSettings:
    pairs = {name: tuple(data[name]) for name in ("lco_offsets", "speed_range") if data.get(name) is not None}
    return SweepSettings(**{**data, **pairs})


def _check_keys(data: dict[str, Any], known: set[str], what: str) -> None:
    unknown = set(data) - known - set(METADATA)
    if unknown:
        raise ValueError(f"not {what}: unknown keys {sorted(unknown)}")
