"""flutter_env: aeroelastic flutter of a flat plate flying near the ground.

The physics (2-D unsteady vortex-lattice method with ground images and a free wake, coupled to
a plunge-pitch plate by an iterated Hamming predictor-corrector) follows Nuhait & Mook,
J. Aircraft 47(2), 2010.

Importing the package registers the Gymnasium ids and points numba's cache at a folder keyed by
the package's sources (:mod:`flutter_env.numba_cache`), and nothing else; the names below are
loaded on first use, so that ``python -m flutter_env.theodorsen`` (or any module run as a script)
does not find itself imported before it runs.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from flutter_env.numba_cache import use_source_keyed_cache
from flutter_env.registration import register

use_source_keyed_cache(Path(__file__).parent)  # before any compiled module is imported

__all__ = [
    "Plate",
    "Flow",
    "InitialState",
    "WakeSettings",
    "SolverSettings",
    "Simulation",
    "SimulationError",
    "Snapshot",
    "History",
    "harmonic_motion",
    "flutter_solution",
]
__version__ = "0.1.0"

_HOMES = {
    "Plate": "flutter_env.params",
    "Flow": "flutter_env.params",
    "InitialState": "flutter_env.params",
    "WakeSettings": "flutter_env.params",
    "SolverSettings": "flutter_env.params",
    "Simulation": "flutter_env.simulation",
    "SimulationError": "flutter_env.simulation",
    "Snapshot": "flutter_env.simulation",
    "History": "flutter_env.simulation",
    "harmonic_motion": "flutter_env.simulation",
    "flutter_solution": "flutter_env.theodorsen",
}


def __getattr__(name: str):
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module 'flutter_env' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


register()
