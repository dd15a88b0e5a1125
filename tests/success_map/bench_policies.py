"""Plug-in policies for tests/test_benchmark.py (loaded as ``bench_policies:<attr>``)."""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np

from controllers import LQRController

CRASH_ENV = "BENCH_CRASH_P_X0"


def make_lqr(model):
    """A callable taking the env's model: the LQR controller."""
    return LQRController(model)


class SingleObservationLQR:
    """LQR that accepts one observation of shape (8,) at a time only (not batch-friendly)."""

    def __init__(self, model) -> None:
        self.lqr = LQRController(model)
        self.calls = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        if obs.shape != (8,):
            raise ValueError(f"one observation at a time, got {obs.shape}")
        self.calls += 1
        return self.lqr.predict(obs)


class _Coast:
    """Thrust off, no rotation, whatever the observation; reports a fallback per state."""

    def predict(self, obs):
        batch = np.atleast_2d(obs)
        self.last_info = [SimpleNamespace(fallback=True) for _ in range(len(batch))]
        actions = np.tile(np.array([-1.0, 0.0, 0.0], dtype=np.float32), (len(batch), 1))
        return actions if np.ndim(obs) == 2 else actions[0]


def coast():
    """A zero-argument callable returning a policy."""
    return _Coast()


coast_instance = _Coast()


class _Crashing:
    """LQR that raises on the first step of an episode started at p_x0 = $BENCH_CRASH_P_X0."""

    def __init__(self, model) -> None:
        self.lqr = LQRController(model)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        crash = os.environ.get(CRASH_ENV)
        if crash is not None and episode_start is not None and np.all(episode_start):
            if np.any(np.isclose(np.atleast_2d(obs)[:, 0], float(crash))):
                raise RuntimeError(f"simulated crash at p_x0 = {crash}")
        return self.lqr.predict(obs)


def crashing(model):
    return _Crashing(model)


TORCH_THREADS: list[int] = []


class TorchThreads:
    """LQR that records torch's intra-op thread count at each predict (in TORCH_THREADS)."""

    def __init__(self, model) -> None:
        import torch

        self.torch = torch
        self.lqr = LQRController(model)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        TORCH_THREADS.append(self.torch.get_num_threads())
        return self.lqr.predict(obs)


not_a_policy = 42


def returns_none(model):
    """A factory whose product has no predict."""
    return None
