"""The Gymnasium ids of flutter_env, registered when the package is imported.

Kept apart from the environment module so that importing the package (and so registering the ids,
as ``gym.make("flutter_env:...")`` does in every subprocess) loads no physics.
"""

from __future__ import annotations

import gymnasium

__all__ = ["MAX_EPISODE_STEPS", "REWARD_THRESHOLD", "register"]

# Time limit of the registered ids: about 13 flutter cycles near the ground at N_el = 20
# (150 steps a cycle), long enough to see a controller suppress the LCO and hold the plate.
MAX_EPISODE_STEPS = 2000
# The return that counts as solved over one default episode (from the developed LCO at V = 1.95,
# H = 0.5): below every controller of the evaluation that suppresses the LCO (seeds 0-4: velocity
# feedback 1,808-1,825, LQG 1,886-1,898, the committed PPO 1,880-1,891) and 6 times the open loop's
# 277-286. A slow test checks both sides (tests/test_agents.py).
REWARD_THRESHOLD = 1800.0


def register() -> None:
    """Register ``PlateFlutterGround-v0`` (once; a repeated call changes nothing)."""
    if "PlateFlutterGround-v0" in gymnasium.registry:
        return
    gymnasium.register(
        id="PlateFlutterGround-v0",
        entry_point="flutter_env.envs.plate_flutter_ground:PlateFlutterGroundEnv",
        vector_entry_point="flutter_env.envs.vector:PlateFlutterGroundVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        reward_threshold=REWARD_THRESHOLD,
    )
