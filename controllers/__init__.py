"""Controllers for BallCatch-v0 with the stable-baselines3 ``predict`` interface."""
