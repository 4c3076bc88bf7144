"""Gymnasium environments of flutter_env."""

from flutter_env.envs.plate_flutter_ground import PlateFlutterGroundEnv, RewardWeights

__all__ = ["PlateFlutterGroundEnv", "RewardWeights"]
