"""flutter_env: aeroelastic flutter of a flat plate flying near the ground.

The physics (2-D unsteady vortex-lattice method with ground images and a free wake, coupled to
a plunge-pitch plate by an iterated Hamming predictor-corrector) follows Nuhait & Mook,
J. Aircraft 47(2), 2010.
"""

import gymnasium

from flutter_env.envs.plate_flutter_ground import MAX_EPISODE_STEPS
from flutter_env.params import Flow, InitialState, Plate, SolverSettings, WakeSettings
from flutter_env.simulation import History, Simulation, SimulationError, Snapshot, harmonic_motion
from flutter_env.theodorsen import flutter_solution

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

gymnasium.register(
    id="PlateFlutterGround-v0",
    entry_point="flutter_env.envs.plate_flutter_ground:PlateFlutterGroundEnv",
    vector_entry_point="flutter_env.envs.vector:PlateFlutterGroundVectorEnv",
    max_episode_steps=MAX_EPISODE_STEPS,
)
