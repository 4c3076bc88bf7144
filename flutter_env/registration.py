"""The Gymnasium ids of flutter_env, registered when the package is imported.

Kept apart from the environment module so that importing the package (and so registering the ids,
as ``gym.make("flutter_env:...")`` does in every subprocess) loads no physics.
"""

from __future__ import annotations

import gymnasium

__all__ = ["MAX_EPISODE_STEPS", "REWARD_THRESHOLD", "TIER_IDS", "register"]

# Time limit of the registered ids: about 13 flutter cycles near the ground at N_el = 20
# (a cycle is about 155 steps, 15.5 semichords), long enough to see a controller suppress the LCO
# and hold the plate.
MAX_EPISODE_STEPS = 2000
# The return that counts as solved over one default episode (from the developed LCO at V = 1.95,
# H = 0.5): below every controller of the evaluation that suppresses the LCO, above the open loop
# (about 280) and the gaming probes of agents/probes.py (docs/control.md lists their returns). A
# slow test checks both sides (tests/test_agents.py). The harder tiers set none: what counts as
# solved there is what the benchmark is for.
REWARD_THRESHOLD = 1800.0


# The harder tiers (flutter_env.envs.tiers): id -> module attribute of its entry points.
TIER_IDS = {
    "PlateFlutterGroundRealistic-v0": "realistic",
    "PlateFlutterGroundDisturbed-v0": "disturbed",
    "PlateFlutterGroundHard-v0": "hard",
}


def register() -> None:
    """Register ``PlateFlutterGround-v0`` and the tiers (once; a repeated call changes nothing)."""
    if "PlateFlutterGround-v0" not in gymnasium.registry:
        gymnasium.register(
            id="PlateFlutterGround-v0",
            entry_point="flutter_env.envs.plate_flutter_ground:PlateFlutterGroundEnv",
            vector_entry_point="flutter_env.envs.vector:PlateFlutterGroundVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            reward_threshold=REWARD_THRESHOLD,
        )
    for env_id, name in TIER_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point=f"flutter_env.envs.tiers:{name}",
                vector_entry_point=f"flutter_env.envs.tiers:{name}_vector",
                max_episode_steps=MAX_EPISODE_STEPS,
            )
