"""Benchmarks: the success-rate map, the paper's figures, speed measurements, PPO training."""
