"""Developed limit cycles, computed once per parameter set and cached on disk.

The cache lives under ``$FLUTTER_ENV_CACHE`` or the user's cache directory
(``platformdirs.user_cache_dir("flutter_env")``), one ``.npz`` file per parameter set, keyed by
a hash of every setting that changes the trajectory and of the package version.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np

from flutter_env.analysis import period_in_samples
from flutter_env.onset import settle
from flutter_env.params import Flow, InitialState, Plate, SolverSettings, WakeSettings
from flutter_env.simulation import Simulation, SimulationError, Snapshot

__all__ = ["cache_directory", "developed_lco"]

CACHE_FORMAT = 1


def cache_directory() -> Path:
    """Where LCO snapshots are stored (``$FLUTTER_ENV_CACHE`` overrides the default)."""
    override = os.environ.get("FLUTTER_ENV_CACHE")
    if override:
        return Path(override)
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("flutter_env"))


def _key(plate: Plate, flow: Flow, wake: WakeSettings, solver: SolverSettings) -> str:
    from flutter_env import __version__

    settings = {
        "format": CACHE_FORMAT,
        "version": __version__,
        "plate": dataclasses.asdict(plate),
        "flow": dataclasses.asdict(flow),
        "wake": dataclasses.asdict(wake),
        "solver": dataclasses.asdict(solver),
    }
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:24]


def developed_lco(
    plate: Plate,
    reduced_speed: float,
    height: float | None,
    n_elements: int,
    wake: WakeSettings,
    solver: SolverSettings,
    chunk: int = 4000,
    max_steps: int = 200_000,
) -> tuple[Snapshot, float, int]:
    """Run open loop from a small pitch disturbance until the LCO is steady; return the snapshot,
    the pitch amplitude and the period in steps. Loads the result from the cache when it is there.

    Raises
    ------
    ValueError
        If the motion decays to rest (no LCO at these parameters), reaches the ground, or no
        steady LCO forms.
    """
    flow = Flow(reduced_speed=reduced_speed, height=height, n_elements=n_elements, initial=InitialState(theta=0.05))
    path = cache_directory() / f"lco-{_key(plate, flow, wake, solver)}.npz"
    if path.exists():
        with np.load(path) as data:
            arrays = {k[len("state_") :]: data[k] for k in data.files if k.startswith("state_")}
            return Snapshot(arrays, 1), float(data["amplitude"]), int(data["period"])
    sim = Simulation(plate, flow, wake=wake, solver=solver)
    try:
        history, amplitude, steady, decayed = settle(sim, chunk, max_steps, tolerance=2e-3, rest_amplitude=1e-4)
    except SimulationError as err:
        raise ValueError(
            f"the open-loop motion at V = {reduced_speed}, H = {height} fails before a limit cycle forms "
            f"({err}); use start='disturbance' there"
        ) from err
    if decayed:
        raise ValueError(
            f"no limit cycle at V = {reduced_speed}, H = {height}: the motion decays; "
            "use start='disturbance' below the flutter speed"
        )
    if not steady:
        raise ValueError(f"no steady limit cycle within {max_steps} steps at V = {reduced_speed}")
    period = int(round(period_in_samples(history.theta[-chunk:])))
    snapshot = sim.snapshot()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, amplitude=amplitude, period=period, **{f"state_{k}": v for k, v in snapshot.arrays.items()})
    os.replace(tmp, path)  # atomic: concurrent workers never read half a file
    return snapshot, amplitude, period
