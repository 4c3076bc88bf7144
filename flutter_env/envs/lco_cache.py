"""Developed limit cycles and switch-on states, computed once per parameter set and cached on disk.

A *developed LCO* is the open-loop cycle the plate settles on. Where the growing open-loop motion
reaches the ground before a cycle forms, a *switch-on state* is the developed growing
oscillation instead: the state one flutter period before the pitch first passes
:data:`SWITCH_ON_PITCH` (or before the plate reaches the ground, if that comes first), so that a
controller switched on there meets a large, still-growing oscillation, not a small disturbance.

The cache lives under ``$FLUTTER_ENV_CACHE`` or the user's cache directory
(``platformdirs.user_cache_dir("flutter_env")``), one ``.npz`` file per parameter set, keyed by
a hash of every setting that changes the result, of the package version and of
:data:`~flutter_env.state.PHYSICS_VERSION`. A parameter set without a limit cycle is
remembered too (a small ``.none.json`` entry), so that it is not recomputed at every reset.

Faults never change a result: a damaged, truncated, foreign or outdated file is reported in a
warning naming it, moved aside (``*.bad``) and recomputed; an unwritable cache location is
reported and the computed cycle used; concurrent writers use unique temporary files and an
atomic rename, so a reader never sees half a file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from flutter_env.analysis import period_in_samples
from flutter_env.params import Flow, InitialState, Plate, SolverSettings, WakeSettings
from flutter_env.simulation import Simulation, SimulationError
from flutter_env.stability import SettleCriteria, settle
from flutter_env.state import Snapshot, state_arrays, state_from_arrays

__all__ = [
    "cache_directory",
    "developed_lco",
    "switch_on_state",
    "DevelopedLCO",
    "NoLimitCycle",
    "LCO_CRITERIA",
    "SWITCH_ON_PITCH",
    "SWITCH_ON_START_PITCHES",
    "CACHE_FORMAT",
]

# Layout of the files; bump when it changes (old files are then moved aside and recomputed).
CACHE_FORMAT = 2
# A start must be a settled cycle: amplitude steady to 0.2 % over 10 oscillations, checked every
# 400 semichords (about 16 cycles), for up to 20000 semichords; below 1e-4 rad it has decayed.
LCO_CRITERIA = SettleCriteria(chunk=400.0, max_length=20000.0, tolerance=2e-3, rest_amplitude=1e-4)
# The open-loop run starts from this pitch disturbance (rad); the cycle it settles on does not
# depend on it for the supercritical onsets of the model.
START_PITCH = 0.05
# The growing oscillation is "developed" once its pitch reaches this (rad): about the near-ground
# LCO amplitude at V = 1.95, H = 0.5 (0.23 rad), so switch-on and LCO starts ask for the same
# authority; the controller is switched on one period before it.
SWITCH_ON_PITCH = 0.2
# Where the motion grown from START_PITCH ends (at the ground, say) within two cycles, too few
# oscillations precede the end to measure the period: the growing motion is then grown again from
# a pitch ten, then a hundred times smaller, which gives it the cycles to develop (its growth is
# exponential, so each decade adds ln 10 / growth rate of travel). The first that works is used.
SWITCH_ON_START_PITCHES = (START_PITCH, 0.1 * START_PITCH, 0.01 * START_PITCH)


class NoLimitCycle(ValueError):
    """There is no developed limit cycle to start from at these parameters.

    ``reason`` is ``"decays"`` (below the flutter speed), ``"ground"`` (the growing motion
    reaches the ground first), ``"unsteady"`` (no steady cycle within the run) or
    ``"failed"`` (the model failed on the way, e.g. the corrector did not converge).
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason

    def __reduce__(self):  # picklable across worker processes
        return type(self), (self.reason, str(self))

    def fresh(self) -> NoLimitCycle:
        """The same reason and words in a new exception, to raise where this one is kept: raised
        from a frame that holds it, an exception and its traceback make a reference cycle, which
        keeps that frame's simulations in memory until the garbage collector next runs (a
        training env's resets would pile them up); a kept one raised again would also chain its
        tracebacks."""
        return type(self)(self.reason, str(self))


class DevelopedLCO(NamedTuple):
    """A developed limit cycle (or switch-on state): the state at its end, its pitch amplitude
    (rad; for a switch-on state the largest |theta| of the period before it) and period (steps)."""

    snapshot: Snapshot
    pitch_amplitude: float
    period: int


def cache_directory() -> Path:
    """Where LCO snapshots are stored (``$FLUTTER_ENV_CACHE`` overrides the default)."""
    override = os.environ.get("FLUTTER_ENV_CACHE")
    if override:
        return Path(override)
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("flutter_env"))


def _key(sim: Simulation, kind: str) -> str:
    from flutter_env import __version__

    settings = {
        "format": CACHE_FORMAT,
        "version": __version__,
        "trajectory": sim.fingerprint,
        "initial": dataclasses.asdict(sim.flow.initial),
        "contact_clearance": sim.contact_clearance,
        "criteria": dataclasses.asdict(LCO_CRITERIA),
    }
    if kind != "lco":  # LCO keys stay as they were before switch-on states existed
        settings.update(kind=kind, switch_on_pitch=SWITCH_ON_PITCH, start_pitches=SWITCH_ON_START_PITCHES)
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:24]


def developed_lco(
    plate: Plate,
    reduced_speed: float,
    height: float | None,
    n_elements: int,
    wake: WakeSettings,
    solver: SolverSettings,
    contact_clearance: float | None = None,
) -> DevelopedLCO:
    """Run open loop from a small pitch disturbance until the LCO is steady (:data:`LCO_CRITERIA`)
    and return it; load it from the cache when it is there.

    ``contact_clearance`` is the env's (default half an element): a motion that comes that close
    to the ground before it settles has no usable cycle.

    Raises
    ------
    NoLimitCycle
        If the motion decays to rest, reaches the ground, fails or forms no steady cycle.
    """
    return _cached("lco", plate, reduced_speed, height, n_elements, wake, solver, contact_clearance)


def switch_on_state(
    plate: Plate,
    reduced_speed: float,
    height: float | None,
    n_elements: int,
    wake: WakeSettings,
    solver: SolverSettings,
    contact_clearance: float | None = None,
) -> DevelopedLCO:
    """Run open loop from a small pitch disturbance until ``|theta|`` first passes
    :data:`SWITCH_ON_PITCH` or the plate reaches the ground, and return the state one flutter
    period earlier (cached like :func:`developed_lco`).

    Raises
    ------
    NoLimitCycle
        ``"decays"`` if the motion decays to rest, ``"unsteady"`` if it neither passes the pitch nor
        reaches the ground within the maximum length (it settles on a smaller cycle: use
        :func:`developed_lco`), ``"failed"`` if the model fails or too few oscillations precede the end
        even of the motion grown from the smallest of :data:`SWITCH_ON_START_PITCHES`.
    """
    return _cached("switch-on", plate, reduced_speed, height, n_elements, wake, solver, contact_clearance)


def _cached(
    kind: str,
    plate: Plate,
    reduced_speed: float,
    height: float | None,
    n_elements: int,
    wake: WakeSettings,
    solver: SolverSettings,
    contact_clearance: float | None,
) -> DevelopedLCO:
    def start(pitch: float = START_PITCH) -> Simulation:
        flow = Flow(
            reduced_speed=reduced_speed, height=height, n_elements=n_elements, initial=InitialState(theta=pitch)
        )
        return Simulation(plate, flow, wake=wake, solver=solver, contact_clearance=contact_clearance)

    sim = start()
    directory = cache_directory()
    key = _key(sim, kind)
    path = directory / f"{kind}-{key}.npz"
    none_path = directory / f"{kind}-{key}.none.json"
    unwritten = _UNWRITTEN.get((str(directory), key, kind))
    if isinstance(unwritten, NoLimitCycle):
        raise unwritten.fresh()
    if unwritten is not None:
        return unwritten
    known = _load_none(none_path)
    if known is not None:
        raise known.fresh()
    if path.exists():
        cached = _load(path, sim)
        if cached is not None:
            return cached
    try:
        result = _compute(sim, reduced_speed, height) if kind == "lco" else _switch_on(start, reduced_speed, height)
    except NoLimitCycle as missing:
        entry = {"format": CACHE_FORMAT, "reason": missing.reason, "message": str(missing)}
        if not _write(none_path, lambda handle: handle.write(json.dumps(entry).encode())):
            _UNWRITTEN[str(directory), key, kind] = missing.fresh()  # without its traceback's frames
        raise
    if not _write(path, lambda handle: _save(handle, result)):
        _UNWRITTEN[str(directory), key, kind] = result
    return result


# The module's one piece of process state: results that could not be written to the cache (a
# read-only location), kept so that each is computed once per process, not at every reset.
# Keyed by the cache folder too, so that another folder (FLUTTER_ENV_CACHE) starts empty.
_UNWRITTEN: dict[tuple[str, str, str], DevelopedLCO | NoLimitCycle] = {}


def _switch_on(start, reduced_speed: float, height: float | None) -> DevelopedLCO:
    """The switch-on state grown from the first of :data:`SWITCH_ON_START_PITCHES` that leaves
    enough oscillations before the end to measure its period (:func:`_switch_on_from`)."""
    for pitch in SWITCH_ON_START_PITCHES[:-1]:
        try:
            return _switch_on_from(start, pitch, reduced_speed, height)
        except _TooFewCycles:
            continue
    try:
        return _switch_on_from(start, SWITCH_ON_START_PITCHES[-1], reduced_speed, height)
    except _TooFewCycles as err:
        raise NoLimitCycle("failed", str(err)) from None


class _TooFewCycles(Exception):
    """The growing motion ends too soon after its start to measure a period."""


def _switch_on_from(start, pitch: float, reduced_speed: float, height: float | None) -> DevelopedLCO:
    """The switch-on state of the motion grown from ``pitch``: a first run finds where the growing
    motion ends (the pitch passes :data:`SWITCH_ON_PITCH`, or the plate reaches the ground), a
    second identical run stops one period before that and takes the snapshot."""
    where = f"V = {reduced_speed}, H = {height}"
    sim = start(pitch)
    per_semichord = sim.n_elements / 2.0
    chunk = int(round(LCO_CRITERIA.chunk * per_semichord))
    max_steps = math.ceil(LCO_CRITERIA.max_length * per_semichord)
    end = None
    try:
        while end is None:
            theta = sim.run(chunk).theta
            passed = np.nonzero(np.abs(theta) >= SWITCH_ON_PITCH)[0]
            if passed.size:
                end = int(passed[0])
            elif np.max(np.abs(theta[-chunk:])) < LCO_CRITERIA.rest_amplitude:
                raise NoLimitCycle("decays", f"no switch-on state at {where}: the motion decays")
            elif sim.step_count >= max_steps:
                raise NoLimitCycle(
                    "unsteady",
                    f"no switch-on state at {where}: |theta| stays below {SWITCH_ON_PITCH} rad within "
                    f"{LCO_CRITERIA.max_length:g} semichords without reaching the ground (start from the LCO)",
                )
    except SimulationError as err:
        if err.cause != "ground":
            raise NoLimitCycle("failed", f"the open-loop motion at {where} fails ({err})") from err
        theta = sim.history.theta
        passed = np.nonzero(np.abs(theta) >= SWITCH_ON_PITCH)[0]
        end = int(passed[0]) if passed.size else len(theta) - 1
    try:
        period = int(round(period_in_samples(theta[max(0, end - chunk) : end])))
    except ValueError as err:
        raise _TooFewCycles(
            f"no switch-on state at {where}: too few oscillations before the end of the motion grown from "
            f"{pitch:g} rad ({err})"
        ) from None
    if end - period < 1:
        raise _TooFewCycles(f"no switch-on state at {where}: the motion grown from {pitch:g} rad ends within a period")
    sim = start(pitch)
    history = sim.run(end - period)
    amplitude = float(np.max(np.abs(history.theta[-period:])))
    return DevelopedLCO(sim.snapshot(), amplitude, period)


def _compute(sim: Simulation, reduced_speed: float, height: float | None) -> DevelopedLCO:
    where = f"V = {reduced_speed}, H = {height}"
    try:
        history, amplitude, steady, decayed = settle(sim, LCO_CRITERIA)
    except SimulationError as err:
        reason = "ground" if err.cause == "ground" else "failed"
        raise NoLimitCycle(
            reason,
            f"the open-loop motion at {where} fails before a limit cycle forms ({err}); use start='disturbance' there",
        ) from err
    if decayed:
        raise NoLimitCycle(
            "decays", f"no limit cycle at {where}: the motion decays; use start='disturbance' below the flutter speed"
        )
    if not steady:
        raise NoLimitCycle(
            "unsteady", f"no steady limit cycle within {LCO_CRITERIA.max_length:g} semichords at {where}"
        )
    chunk = int(round(LCO_CRITERIA.chunk * sim.n_elements / 2.0))
    period = int(round(period_in_samples(history.theta[-chunk:])))
    return DevelopedLCO(sim.snapshot(), float(amplitude), period)


def _save(handle, result: DevelopedLCO) -> None:
    snap = result.snapshot
    arrays = {f"state.{k}": v for k, v in state_arrays(snap.state).items()}
    entries: dict[str, Any] = {
        "format": CACHE_FORMAT,
        "fingerprint": snap.fingerprint,
        "settings": json.dumps(snap.settings),
        "level": snap.level,
        "amplitude": result.pitch_amplitude,
        "period": result.period,
        **arrays,
    }
    np.savez(handle, **entries)


def _load(path: Path, sim: Simulation) -> DevelopedLCO | None:
    """The cached cycle, or ``None`` (after a warning, with the file moved aside) if it is unusable."""
    try:
        if not path.is_file():  # a FIFO or a device would block np.load forever
            raise ValueError("it is not a regular file")
        with np.load(path, allow_pickle=False) as data:
            if int(data["format"]) != CACHE_FORMAT:
                raise ValueError(f"format {int(data['format'])}, expected {CACHE_FORMAT}")
            if str(data["fingerprint"]) != sim.fingerprint:
                raise ValueError("it belongs to other settings")
            arrays = {k[len("state.") :]: data[k] for k in data.files if k.startswith("state.")}
            state = state_from_arrays(arrays, sim.config)
            level = np.array(data["level"], dtype=float)
            amplitude, period = float(data["amplitude"]), int(data["period"])
            settings = json.loads(str(data["settings"]))
        if level.shape != (8,) or not (np.all(np.isfinite(level)) and amplitude > 0 and period > 0):
            raise ValueError("its level, amplitude or period is invalid")
    except (OSError, EOFError, KeyError, ValueError, TypeError, zipfile.BadZipFile) as err:
        _move_aside(path, err)
        return None
    return DevelopedLCO(Snapshot(state, level, settings, sim.fingerprint), amplitude, period)


def _load_none(path: Path) -> NoLimitCycle | None:
    if not path.exists():
        return None
    try:
        if not path.is_file():  # a FIFO or a device would block the read forever
            raise ValueError("it is not a regular file")
        entry = json.loads(path.read_text())
        if entry["format"] != CACHE_FORMAT or entry["reason"] not in ("decays", "ground", "unsteady", "failed"):
            raise ValueError("unknown format or reason")
        return NoLimitCycle(entry["reason"], str(entry["message"]))  # the same words as when computed
    except (OSError, KeyError, TypeError, ValueError) as err:
        _move_aside(path, err)
        return None


def _move_aside(path: Path, err: Exception) -> None:
    bad = path.with_name(path.name + ".bad")
    try:
        os.replace(path, bad)
        where = f"moved to {bad.name}"
    except OSError:
        where = "could not be moved"
    warnings.warn(
        f"LCO cache file {path} is unusable ({type(err).__name__}: {err}); {where}, recomputing",
        RuntimeWarning,
        stacklevel=4,
    )


def _write(path: Path, write) -> bool:
    """Write atomically through a unique temporary file; warn and go on if the location is
    unwritable. Returns whether the file was written."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as handle:
            write(handle)
        os.replace(tmp, path)
        return True
    except OSError as err:
        warnings.warn(
            f"could not write the LCO cache file {path} ({err}); continuing with the computed result "
            "(set FLUTTER_ENV_CACHE to a writable folder to keep it)",
            RuntimeWarning,
            stacklevel=3,
        )
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.remove(tmp)
        return False
