"""The stable-baselines3 ``predict`` interface shared by every model-based controller."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from ballcatch_env import BallCatchConfig, LinearModel, observation_limit

__all__ = ["ConcurrentUseError", "Controller", "as_observations", "as_states", "model_observation_limit",
           "row_handles"]


def model_observation_limit(model: LinearModel) -> float:
    """Largest |x_i| a controller of ``model`` accepts: what an env of the model's config can
    observe (``ballcatch_env.observation_limit``). Far beyond, K x and the QP data overflow
    (1e308 gave NaN actions), so larger observations are refused instead of answered."""
    return observation_limit(model.config if model.config is not None else BallCatchConfig())


def as_observations(observation: Any, widths: tuple[int, ...] = (8,),
                    limit: float | None = None) -> tuple[np.ndarray, bool]:
    """Validate observations: (w,) or (n, w) for a width w in ``widths``, finite, and
    |x_i| <= ``limit`` when given.

    Returns (n, w) float64 and whether the input was batched.
    """
    shapes = " or ".join(f"({w},) or (n, {w})" for w in widths)
    try:
        x = np.asarray(observation, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"observation must be a numeric array of shape {shapes}: {exc}") from None
    batched = x.ndim == 2
    if x.ndim not in (1, 2) or x.shape[-1] not in widths:
        raise ValueError(f"observation must have shape {shapes}, got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("observation contains NaN or inf")
    if limit is not None and not (np.abs(x) <= limit).all():
        raise ValueError(f"observation has |x_i| = {np.abs(x).max():.3g} beyond the observation limit "
                         f"{limit:.6g} (m, m/s, rad) of the model's env: outside any state it produces")
    return np.atleast_2d(x), batched


def as_states(observation: Any, limit: float | None = None, clock: bool = False) -> tuple[np.ndarray, bool]:
    """Validate observations: (8,) or (n, 8), finite, |x_i| <= ``limit`` when given.

    With ``clock=True`` also (9,) or (n, 9), an ``observe_time`` observation, whose 9th
    entry (the time left) is dropped. Returns the states (n, 8) float64 and whether the
    input was batched.
    """
    x, batched = as_observations(observation, (8, 9) if clock else (8,), limit)
    return x[:, :8], batched


def row_handles(state: Any, n: int) -> np.ndarray:
    """``state`` as (n,) distinct integer row handles, or ValueError saying what is wrong."""
    handles = np.asarray(state).reshape(-1)
    if handles.shape != (n,) or handles.dtype.kind not in "iu":
        raise ValueError(f"state must be the row handles a previous predict returned, {n} "
                         f"integers, got {np.shape(state)} of {handles.dtype}")
    if len(np.unique(handles)) != n:
        raise ValueError("state names one row twice: each observation needs its own row handle")
    return handles


class ConcurrentUseError(RuntimeError):
    """A controller was called while another thread was inside a call of the same controller."""


_LOCK_CREATION = threading.Lock()


class Controller:
    """Base of the model-based controllers: subclasses implement ``control_batch``.

    ``control(x)`` returns the physical input for one state; ``predict`` maps
    observations to normalized float32 actions through the model's published action
    map, with stable-baselines3's signature, so ``evaluate_policy`` accepts it.
    """

    model: LinearModel

    def control_batch(self, x: np.ndarray) -> np.ndarray:
        """Physical inputs (n, 3) for validated states (n, 8)."""
        raise NotImplementedError

    def control(self, x: Any) -> np.ndarray:
        """Physical input u = [f, w_theta, w_phi] (3,) for one observation x (8,) or (9,)."""
        states, batched = as_states(x, model_observation_limit(self.model), clock=True)
        if batched:
            raise ValueError(f"control takes one state of shape (8,) or (9,), got {np.shape(x)}")
        return self.control_batch(states)[0]

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Normalized actions for observations (8,) -> (3,) or (n, 8) -> (n, 3).

        ``observe_time`` observations, (9,) or (n, 9), are accepted too: the controller
        plans on the 8 states and drops the time left. ``state``, ``episode_start`` and
        ``deterministic`` are accepted for
        stable-baselines3 compatibility; the controllers are memoryless and
        deterministic. Returns ``(actions, state)``.

        Raises
        ------
        ValueError
            On a wrong shape, NaN or inf, or |x_i| beyond :func:`model_observation_limit`.
        """
        states, batched = as_states(observation, model_observation_limit(self.model), clock=True)
        u = self.control_batch(states)
        actions = np.clip(self.model.to_normalized(u), -1.0, 1.0).astype(np.float32)
        if not np.isfinite(actions).all():  # never hand a NaN to the env
            raise ValueError(f"{type(self).__name__} computed a non-finite action for a valid observation")
        return (actions if batched else actions[0]), state

    def reset(self) -> None:
        """Forget any per-episode state (none by default)."""

    @contextmanager
    def _exclusive(self) -> Iterator[None]:
        """Hold this controller for one call; raise ConcurrentUseError if another thread holds it.

        A controller with solver state (its QP solvers, its per-row plans) serves one thread
        at a time: a second thread's call would interleave with the first's solver updates.
        Rather than wait (and serve two threads' episodes from one set of per-row plans) the
        second call is refused; give each thread its own controller (``copy.deepcopy``).
        """
        lock = self.__dict__.get("_call_lock")
        if lock is None:
            with _LOCK_CREATION:
                lock = self.__dict__.setdefault("_call_lock", threading.Lock())
        if not lock.acquire(blocking=False):
            raise ConcurrentUseError(
                f"{type(self).__name__} is already serving a call in another thread; a controller keeps "
                "solver state and serves one thread at a time: give each thread its own controller "
                "(copy.deepcopy(controller))")
        try:
            yield
        finally:
            lock.release()

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_call_lock", None)  # a lock does not pickle; a copy gets its own
        return state
