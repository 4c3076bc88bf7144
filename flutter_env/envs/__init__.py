"""Gymnasium environments of flutter_env."""

from flutter_env.envs.plate_flutter_ground import PlateFlutterGroundEnv, RewardWeights
from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

__all__ = ["PlateFlutterGroundEnv", "PlateFlutterGroundVectorEnv", "RewardWeights"]
