"""``Estimated(policy)``: any controller with ``predict``, fed the Kalman filter's state.

Each row of a batch (one episode) has its own :class:`~controllers.estimator.BallStateEstimator`.
Episodes begin where ``episode_start`` marks them, after :meth:`Estimated.reset`, or, without
``episode_start``, where an observation's position jumps from the row's predicted
observation by more than ``jump_tol`` plus five noise stds (a reset does that) or the row
has run the episode's length. When a batch changes size (the benchmark drops finished
episodes), each observation is matched to the row whose predicted observation it meets,
as :class:`~controllers.intercept.InterceptMPC` matches its plans.
"""

from __future__ import annotations

import inspect
import logging
from typing import Any

import numpy as np

from ballcatch_env.checks import is_real

from .base import as_states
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


class Estimated:
    """A controller that acts on the filtered state instead of the raw observation.

    Parameters
    ----------
    policy : object with ``predict``
        MPCController, LQRController, InterceptMPC, PPOPolicy or any stable-baselines3-style
        policy. If it has ``set_state_uncertainty(std)``, that is called before each
        ``predict`` with the estimate's std (8,): the largest over the batch's rows, per
        component (a conservative bound for every row).
    estimator : BallStateEstimator, optional
        The template of every row's filter; default ``BallStateEstimator(policy.model)``
        (the policy's model must then be ``env.unwrapped.model``; pass an estimator built on
        it for a policy that has none, e.g. a PPO agent).
    jump_tol : float
        Position jump (m) beyond the predicted observation (plus five noise stds) that
        starts a new episode when ``episode_start`` is not given.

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
        self._rows: list[BallStateEstimator] = []
        self._set_std = getattr(policy, "set_state_uncertainty", None)
        try:
            params = inspect.signature(policy.predict).parameters
            self._passes_start = "episode_start" in params or any(
                p.kind is p.VAR_KEYWORD for p in params.values())
        except (TypeError, ValueError):
            self._passes_start = False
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
    def _continues(self, row: BallStateEstimator | None, z: np.ndarray) -> bool:
        if row is None or row.steps >= self.max_steps:
            return False
        pred = row.predicted_observation()
        tol = self.jump_tol + 5.0 * float(row.settings.noise_std[:3].max())
        return pred is not None and float(np.max(np.abs(z[:3] - pred[:3]))) <= tol

    def _assign(self, z: np.ndarray, starts: np.ndarray) -> tuple[list[BallStateEstimator], np.ndarray]:
        old = self._rows
        if len(old) == len(z):
            chosen: list[BallStateEstimator | None] = list(old)
        else:
            pred = np.array([p[:3] if (p := r.predicted_observation()) is not None else np.full(3, np.nan)
                             for r in old]).reshape(len(old), 3)
            chosen = [old[j] if j is not None else None for j in match_rows(pred, z[:, :3])]
        rows, new = [], np.zeros(len(z), dtype=bool)
        for i, (zi, row, start) in enumerate(zip(z, chosen, starts)):
            if start or not self._continues(row, zi):
                row, new[i] = self.estimator.fresh(), True
            rows.append(row)
        self._rows = rows
        return rows, new

    # -------------------------------------------------------------- predict
    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """The wrapped policy's actions for the filtered states; shapes and dtypes as given.

        ``observation`` (8,) or (n, 8); ``episode_start`` a bool or (n,) bools. The policy
        receives the estimates in the observation's shape and float dtype (float64 for a
        non-float input) and ``episode_start`` marking the rows this wrapper starts anew.
        Returns the policy's ``(actions, state)`` unchanged.
        """
        z, batched = as_states(observation)
        starts = episode_starts(episode_start, len(z))
        rows, new = self._assign(z, starts)
        est = np.array([row.update(zi) for row, zi in zip(rows, z)])
        std = np.array([row.std for row in rows])
        self.last_state, self.last_std = est, std
        if callable(self._set_std):
            self._set_std(std.max(axis=0))
        dtype = np.asarray(observation).dtype
        dtype = dtype if dtype.kind == "f" else np.dtype(np.float64)
        given = est.astype(dtype) if batched else est[0].astype(dtype)
        kwargs: dict[str, Any] = {"state": state, "deterministic": deterministic}
        if self._passes_start:
            kwargs["episode_start"] = new if batched else bool(new[0])
        actions, out_state = self.policy.predict(given, **kwargs)
        a = np.asarray(actions, dtype=np.float64).reshape(len(z), 3)
        u = self.model.to_physical(np.clip(a, -1.0, 1.0))
        for row, ui in zip(rows, u):
            row.apply(ui)
        return actions, out_state

    def __repr__(self) -> str:
        return f"Estimated({self.policy!r}, {self.estimator!r})"
