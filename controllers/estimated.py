"""``Estimated(policy)``: any controller with ``predict``, fed the Kalman filter's state.

Each row of a batch (one episode) has its own :class:`~controllers.estimator.BallStateEstimator`
and, for a policy that keeps per-row state (:class:`~controllers.intercept.InterceptMPC`'s row
handles), that row's policy state: filter and plan stay paired. Row identity is explicit:
``predict`` returns one integer handle per row, and ``state=`` (those handles, for the rows
still running, in any order) names each observation's row; the benchmark's episode runner
passes them back. A named row starts a new episode only where ``episode_start`` marks it or
it has run the episode's length. Without handles, episodes begin where ``episode_start``
marks them, after :meth:`Estimated.reset`, or where an observation's position jumps from the
row's predicted observation by more than ``jump_tol`` plus five noise stds (a reset does
that) or the row has run the episode's length; when such a batch changes size, each
observation is matched to the row whose predicted observation it meets (under noise two
nearby episodes can then trade rows: pass the handles).
"""

from __future__ import annotations

import inspect
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from ballcatch_env.checks import is_real

from .base import as_states, row_handles
from .estimator import BallStateEstimator

__all__ = ["Estimated", "episode_starts", "match_rows"]

logger = logging.getLogger(__name__)


def episode_starts(episode_start: Any, n: int) -> np.ndarray:
    """``episode_start`` (None, a bool or n bools) as an (n,) bool array."""
    if episode_start is None:
        return np.zeros(n, dtype=bool)
    try:
        flat = (np.asarray(episode_start, dtype=bool).reshape(-1) if np.ndim(episode_start)
                else bool(episode_start))
        return np.broadcast_to(flat, (n,)).copy()
    except ValueError:
        raise ValueError(f"episode_start must be a bool or {n} bools, "
                         f"got shape {np.shape(episode_start)}") from None


def match_rows(predicted: np.ndarray, observed: np.ndarray) -> list[int | None]:
    """For each observed position (n, 3), the index of the nearest unused predicted one (m, 3).

    Observations are matched in order, each to the closest free prediction (max-norm);
    None once the predictions run out. NaN rows of ``predicted`` are never closest.
    """
    chosen: list[int | None] = []
    free = set(range(len(predicted)))
    for x in observed:
        if not free:
            chosen.append(None)
            continue
        dist = np.max(np.abs(predicted - x), axis=1) if len(predicted) else np.zeros(0)
        dist = np.where(np.isnan(dist), np.inf, dist)
        j = next(int(i) for i in np.argsort(dist, kind="stable") if int(i) in free)
        chosen.append(j)
        free.discard(j)
    return chosen


@dataclass
class _Row:
    """One episode's filter, its handle, and the policy's state for it (None if it keeps none)."""

    estimator: BallStateEstimator
    handle: int
    inner: Any = None


class Estimated:
    """A controller that acts on the filtered state instead of the raw observation.

    Parameters
    ----------
    policy : object with ``predict``
        MPCController, LQRController, InterceptMPC, PPOPolicy or any stable-baselines3-style
        policy. If it has ``set_state_uncertainty(std)``, that is called before each
        ``predict`` with the estimates' std: per row, (n, 8), when the policy says it takes
        that (``row_uncertainty = True``: MPCController, InterceptMPC), so that each row is
        tightened by its own filter's std whatever else is in the batch; otherwise (8,), the
        largest over the batch's rows per component (a bound for every row).
    estimator : BallStateEstimator, optional
        The template of every row's filter; default ``BallStateEstimator(policy.model)``
        (the policy's model must then be ``env.unwrapped.model``; pass an estimator built on
        it for a policy that has none, e.g. a PPO agent).
    jump_tol : float
        Position jump (m) beyond the predicted observation (plus five noise stds) that
        starts a new episode when neither ``episode_start`` nor row handles are given.

    Attributes
    ----------
    last_std : ndarray or None
        (n, 8) std of each row's estimate in the last call.
    last_state : ndarray or None
        (n, 8) the estimates the policy was given in the last call.
    """

    def __init__(self, policy: Any, estimator: BallStateEstimator | None = None,
                 jump_tol: float = 0.25) -> None:
        if not callable(getattr(policy, "predict", None)):
            raise TypeError(f"policy {type(policy).__name__} has no predict method")
        if estimator is None:
            model = getattr(policy, "model", None)
            try:
                estimator = BallStateEstimator(model)
            except TypeError:
                raise TypeError(f"{type(policy).__name__} has no env model (.model, a LinearModel with its "
                                "config): pass estimator=BallStateEstimator(env.unwrapped.model)") from None
            logger.warning("Estimated without an estimator: the filter takes the sensor spec of the "
                           "policy's model, the ideal world's (exact, immediate observations), and passes "
                           "them through; for a noisy or late world pass "
                           "estimator=BallStateEstimator(env.unwrapped.model, env.unwrapped.config)")
        if not isinstance(estimator, BallStateEstimator):
            raise TypeError(f"estimator must be a BallStateEstimator, got {type(estimator).__name__}")
        if not is_real(jump_tol, numpy_scalars=False) or not jump_tol > 0:
            raise ValueError(f"jump_tol must be a positive number, got {jump_tol!r}")
        self.policy = policy
        self.estimator = estimator
        self.model = estimator.model
        self.jump_tol = float(jump_tol)
        self.max_steps = estimator.model.config.max_episode_steps
        self._rows: list[_Row] = []
        self._handles = 0  # the last row handle given out
        self._set_std = getattr(policy, "set_state_uncertainty", None)
        self._row_std = bool(getattr(policy, "row_uncertainty", False))
        try:
            params = inspect.signature(policy.predict).parameters
            var_kw = any(p.kind is p.VAR_KEYWORD for p in params.values())
            self._passes_start = "episode_start" in params or var_kw
            self._passes_state = "state" in params or var_kw
        except (TypeError, ValueError):
            self._passes_start = self._passes_state = False
        self.last_std: np.ndarray | None = None
        self.last_state: np.ndarray | None = None

    @property
    def last_info(self) -> Any:
        """The wrapped policy's ``last_info`` (None if it keeps none)."""
        return getattr(self.policy, "last_info", None)

    @property
    def fallbacks(self) -> int:
        """The wrapped policy's fallback count (0 if it keeps none)."""
        return int(getattr(self.policy, "fallbacks", 0))

    def reset(self) -> None:
        """Forget every row's filter, and reset the wrapped policy."""
        self._rows = []
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()

    # -------------------------------------------------------------- rows
    def _fresh(self) -> _Row:
        self._handles += 1
        return _Row(self.estimator.fresh(), self._handles)

    def _continues(self, row: _Row | None, z: np.ndarray) -> bool:
        if row is None or row.estimator.steps >= self.max_steps:
            return False
        pred = row.estimator.predicted_observation()
        tol = self.jump_tol + 5.0 * float(row.estimator.settings.noise_std[:3].max())
        return pred is not None and float(np.max(np.abs(z[:3] - pred[:3]))) <= tol

    def _assign(self, z: np.ndarray, starts: np.ndarray, handles: np.ndarray | None,
                ) -> tuple[list[_Row], np.ndarray]:
        """Each observation's row (named by handle, or matched by prediction) and which are new."""
        old = self._rows
        if handles is not None:
            by_handle = {r.handle: r for r in old}
            chosen: list[_Row | None] = [by_handle.get(int(h)) for h in handles]
            # the handle names the row: only episode_start or the episode's end starts a new one
            kept = [row if row is not None and not start and row.estimator.steps < self.max_steps else None
                    for row, start in zip(chosen, starts)]
        else:
            if len(old) == len(z):
                chosen = list(old)
            else:
                pred = np.array([p[:3] if (p := r.estimator.predicted_observation()) is not None
                                 else np.full(3, np.nan) for r in old]).reshape(len(old), 3)
                chosen = [old[j] if j is not None else None for j in match_rows(pred, z[:, :3])]
            kept = [row if not start and self._continues(row, zi) else None
                    for zi, row, start in zip(z, chosen, starts)]
        rows = [row if row is not None else self._fresh() for row in kept]
        self._rows = rows
        return rows, np.array([row is None for row in kept], dtype=bool)

    def _inner_state(self, rows: list[_Row], new: np.ndarray) -> Any:
        """The policy's state for ``rows``: each row's own, stacked (a new row's a fresh one)."""
        if not self._passes_state or all(r.inner is None for r in rows):
            return None
        kept = [r.inner for r, n in zip(rows, new) if not n]
        sample = np.asarray(kept[0] if kept else next(r.inner for r in rows if r.inner is not None))
        if sample.dtype.kind in "iu":
            # a new row gets a handle the policy never gave out (InterceptMPC's are >= 1): a new row
            taken = {int(r.inner) for r, n in zip(rows, new) if not n and r.inner is not None}
            spare = (h for h in range(-1, -len(rows) - len(taken) - 2, -1) if h not in taken)
            return np.array([int(r.inner) if not n and r.inner is not None else next(spare)
                             for r, n in zip(rows, new)], dtype=sample.dtype)
        if any(n or r.inner is None for r, n in zip(rows, new)):
            return None  # no per-row state to carry for a new row: the policy starts it
        return np.stack([np.asarray(r.inner) for r in rows])

    # -------------------------------------------------------------- predict
    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """The wrapped policy's actions for the filtered states; shapes and dtypes as given.

        ``observation`` (8,) or (n, 8); ``episode_start`` a bool or (n,) bools; ``state`` None
        or the row handles a previous call returned, one per observation (module docstring).
        The policy receives the estimates in the observation's shape and float dtype
        (float64 for a non-float input), ``episode_start`` marking the rows this wrapper
        starts anew, and its own per-row state for each row. Returns ``(actions, handles)``:
        the policy's actions unchanged and the row handles (n,) int64 to pass back as ``state``.

        Raises
        ------
        ValueError
            On a bad observation, ``episode_start`` or ``state`` (not one distinct integer
            handle per observation).
        """
        z, batched = as_states(observation)
        starts = episode_starts(episode_start, len(z))
        handles = None if state is None else row_handles(state, len(z))
        rows, new = self._assign(z, starts, handles)
        est = np.array([row.estimator.update(zi) for row, zi in zip(rows, z)])
        std = np.array([row.estimator.std for row in rows])
        self.last_state, self.last_std = est, std
        if callable(self._set_std):
            self._set_std(std if self._row_std else std.max(axis=0))
        dtype = np.asarray(observation).dtype
        dtype = dtype if dtype.kind == "f" else np.dtype(np.float64)
        given = est.astype(dtype) if batched else est[0].astype(dtype)
        kwargs: dict[str, Any] = {"deterministic": deterministic}
        if self._passes_state:
            kwargs["state"] = self._inner_state(rows, new)
        if self._passes_start:
            kwargs["episode_start"] = new if batched else bool(new[0])
        actions, inner = self.policy.predict(given, **kwargs)
        per_row = isinstance(inner, np.ndarray) and inner.ndim >= 1 and len(inner) == len(rows)
        for i, row in enumerate(rows):
            row.inner = inner[i] if per_row else None
        a = np.asarray(actions, dtype=np.float64).reshape(len(z), 3)
        u = self.model.to_physical(np.clip(a, -1.0, 1.0))
        for row, ui in zip(rows, u):
            row.estimator.apply(ui)
        out = np.array([row.handle for row in rows], dtype=np.int64)
        return actions, (out if batched else out[:1])

    def __repr__(self) -> str:
        return f"Estimated({self.policy!r}, {self.estimator!r})"
