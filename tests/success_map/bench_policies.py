"""Plug-in policies for the success-map tests (loaded as ``bench_policies:<attr>``)."""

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


PID_DIR_ENV = "BENCH_PID_DIR"
OS_EXIT_ENV = "BENCH_OS_EXIT"


class _Hanging:
    """A policy whose predict never returns (sleeps an hour)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import time

        time.sleep(3600)


def hanging(model):
    """Builds a hanging policy; leaves a file named after this process's pid in $BENCH_PID_DIR.

    With $BENCH_OS_EXIT set, building it in the main process (not a spawned worker)
    calls ``os._exit(7)`` once a worker has built it too, as a misbehaving plug-in might.
    """
    import multiprocessing
    import pathlib
    import threading

    main = multiprocessing.parent_process() is None
    pid_dir = os.environ.get(PID_DIR_ENV)
    if pid_dir:
        pathlib.Path(pid_dir, f"{'main' if main else 'worker'}-{os.getpid()}").write_text("")
    if main and os.environ.get(OS_EXIT_ENV) and pid_dir:
        def exit_later() -> None:
            import time

            deadline = time.monotonic() + 120
            while not list(pathlib.Path(pid_dir).glob("worker-*")) and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(float(os.environ[OS_EXIT_ENV]))
            os._exit(7)

        threading.Thread(target=exit_later, daemon=True).start()
    return _Hanging()
