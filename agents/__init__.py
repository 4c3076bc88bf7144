"""Controllers for PlateFlutterGround-v0: baselines, the PPO configuration and the evaluation."""
