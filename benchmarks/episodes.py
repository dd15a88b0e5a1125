"""The one episode runner every job uses: the success map, the training evaluation, figures, speed scripts.

The speed scripts that time controllers along closed loops (``intercept_speed``,
``intercept_eval``, ``render_speed``) run their episodes here too; ``env_speed`` times the
bare ``env.step`` with random actions (no policy, no episode bookkeeping), and the DAgger
rollout (:func:`benchmarks.training.dagger.rollout`) gathers training states with the time
left, which is not an evaluation.

:func:`run_episodes` runs one episode per sub-env of a vector env in lockstep: sub-env i
is reset with ``seed + i`` and the given options (scalars or one value per sub-env), the
policy sees the observations of the still-running episodes as one batch
(:class:`PolicyCaller`), and each sub-env's first episode is tracked to its end. With
:class:`ballcatch_env.BallCatchVectorEnv` (or gymnasium's ``SyncVectorEnv`` over single
envs, which is how the figures render) the episodes equal those of single
:class:`ballcatch_env.BallCatchEnv` instances reset with the same seed and options.
"""

from __future__ import annotations

import inspect
import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["EpisodeBatch", "PolicyCaller", "SingleEnvBatch", "run_episodes"]

logger = logging.getLogger(__name__)


class PolicyCaller:
    """Calls a policy's ``predict`` on a batch of observations and times it.

    The first call tries the whole batch; if ``predict`` raises or returns the wrong
    shape, this and every later call go one observation at a time. ``episode_start`` marks
    each episode's first step when ``predict`` accepts it. ``state`` is None on an episode's
    first step; afterwards, when ``predict`` returned a per-row state (an array whose first
    axis is the batch, as :class:`controllers.InterceptMPC`'s row handles), each row still
    running gets its own row of it back (``rows`` says which rows of the previous call are
    still running); any other returned state is dropped (the policy is treated as memoryless).

    Parameters
    ----------
    policy : object
        Anything with ``predict``.
    """

    def __init__(self, policy: Any) -> None:
        if not callable(getattr(policy, "predict", None)):
            raise TypeError(f"policy {type(policy).__name__} has no predict method")
        self.policy = policy
        self.batched: bool | None = None
        try:
            params = inspect.signature(policy.predict).parameters
        except (TypeError, ValueError):
            params = {}
        var_kw = any(p.kind is p.VAR_KEYWORD for p in params.values())
        self._kw = {k for k in ("state", "episode_start", "deterministic") if var_kw or k in params}
        self._state: np.ndarray | None = None  # per-row state of the last call, or None
        self._rows: np.ndarray | None = None  # the rows (ids given by the caller) of the last call

    def _carried(self, rows: np.ndarray | None, start: bool) -> np.ndarray | None:
        """The last call's per-row state for ``rows``, or None (a new episode, or none kept)."""
        if start or rows is None or self._state is None or self._rows is None:
            return None
        pos = np.minimum(np.searchsorted(self._rows, rows), len(self._rows) - 1)
        if not np.array_equal(self._rows[pos], rows):
            return None  # rows the last call did not have: nothing to carry
        return self._state[pos]

    def _keep_state(self, state: Any, rows: np.ndarray | None, m: int) -> None:
        per_row = isinstance(state, np.ndarray) and state.ndim >= 1 and len(state) == m
        self._state = state if per_row and rows is not None else None
        self._rows = rows if self._state is not None else None

    def _predict(self, obs: np.ndarray, start: np.ndarray, state: Any = None) -> tuple[np.ndarray, list, Any]:
        kwargs: dict[str, Any] = {}
        if "state" in self._kw:
            kwargs["state"] = state
        if "episode_start" in self._kw:
            kwargs["episode_start"] = start
        if "deterministic" in self._kw:
            kwargs["deterministic"] = True
        out = self.policy.predict(obs, **kwargs)
        actions = out[0] if isinstance(out, tuple) else out
        new_state = out[1] if isinstance(out, tuple) and len(out) > 1 else None
        info = getattr(self.policy, "last_info", None)
        return np.asarray(actions, dtype=np.float64), (list(info) if info is not None else []), new_state

    def __call__(self, obs: np.ndarray, episode_start: bool,
                 rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Actions (m, 3), compute ms per observation (m,) and fallback flags (m,) for obs (m, 8).

        ``rows`` (m,) increasing ints names each observation's episode (the benchmark passes
        the indices of the sub-envs still running), so that a per-row state follows its row.
        """
        m = len(obs)
        start = np.full(m, episode_start)
        rows = None if rows is None else np.asarray(rows, dtype=np.int64)
        state = self._carried(rows, episode_start)
        if self.batched is not False:
            t0 = time.perf_counter()
            try:
                actions, info, new_state = self._predict(obs, start, state)
                ok = actions.shape == (m, 3)
            except Exception as exc:  # noqa: BLE001 - any failure means: not batch-friendly
                if self.batched:
                    raise
                logger.info("%s.predict rejects batches (%s); calling it per observation",
                            type(self.policy).__name__, exc)
                ok = False
            elapsed = time.perf_counter() - t0
            if ok:
                if m > 1:  # a batch of one proves nothing
                    self.batched = True
                self._keep_state(new_state, rows, m)
                return actions, np.full(m, 1e3 * elapsed / m), _fallbacks(info, m)
            if self.batched:
                raise ValueError(f"predict returned actions of shape {actions.shape} for {m} observations")
            self.batched = False
        self._keep_state(None, None, m)  # one by one: the policy sees single observations
        return self._one_by_one(obs, start)

    def _one_by_one(self, obs: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = len(obs)
        actions = np.empty((m, 3))
        ms = np.empty(m)
        fb = np.zeros(m, dtype=bool)
        for i in range(m):
            t0 = time.perf_counter()
            a, info, _ = self._predict(obs[i], start[i:i + 1])
            ms[i] = 1e3 * (time.perf_counter() - t0)
            a = a.reshape(-1)
            if a.shape != (3,):
                raise ValueError(f"predict returned an action of shape {a.shape} for one observation")
            actions[i] = a
            fb[i] = _fallbacks(info, 1)[0]
        return actions, ms, fb


class _FunctionPolicy:
    """``predict`` around a plain function of a batch of observations (the training evaluation's)."""

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray]) -> None:
        self.fn = fn

    def predict(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self.fn(obs), dtype=np.float32).reshape(len(obs), 3)


class SingleEnvBatch:
    """One gymnasium env behind the vector interface :func:`run_episodes` uses (num_envs = 1).

    Unlike gymnasium's ``SyncVectorEnv`` it neither owns nor closes the env, so a
    caller's env (one that renders, say) can run several batches.
    """

    num_envs = 1

    def __init__(self, env: Any) -> None:
        self.env = env
        self.max_episode_steps = int(env.unwrapped.config.max_episode_steps)

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None) -> tuple:
        obs, info = self.env.reset(seed=seed, options=options)
        return np.asarray(obs)[None], {k: np.array([v]) for k, v in info.items()}

    def step(self, actions: np.ndarray) -> tuple:
        obs, reward, term, trunc, info = self.env.step(actions[0])
        return (np.asarray(obs)[None], np.array([reward]), np.array([term]), np.array([trunc]),
                {k: np.array([v]) for k, v in info.items()})


def _fallbacks(info: list, m: int) -> np.ndarray:
    if len(info) != m:
        return np.zeros(m, dtype=bool)
    return np.array([bool(getattr(r, "fallback", False)) for r in info])


@dataclass
class EpisodeBatch:
    """Per-episode results of :func:`run_episodes` (arrays of length n, one per sub-env).

    Attributes
    ----------
    success, outcome, steps, returns
        Caught or not; ``"caught"``, ``"out_of_bounds"`` or ``"truncated"``; steps taken;
        undiscounted return.
    catch_time, catch_speed, catch_distance
        From the catching step's info (NaN without a catch): ``catch_time``, ``catch_speed``
        and ``distance``, the closest approach within the catch step (the env's contact).
    min_distance, constraint_violations
        Closest approach over the episode; the env's count of eq. 15 violations at its end.
    p_y0
        The drawn (or pinned) lateral offset of each start.
    compute_ms_mean, compute_ms_max, fallbacks
        Time per ``predict`` call per observation; steps where the controller reported a fallback.
    max_cost
        The largest ``info["cost"]`` of the episode: its largest normalized eq. 15 excess
        (0 for an episode that kept eq. 15).
    states, actions
        With ``record=True``: observations (n, T + 1, 8) and the actions applied (n, T, 3),
        NaN after an episode's end; None otherwise.
    """

    success: np.ndarray
    outcome: np.ndarray
    steps: np.ndarray
    returns: np.ndarray
    catch_time: np.ndarray
    catch_speed: np.ndarray
    catch_distance: np.ndarray
    min_distance: np.ndarray
    constraint_violations: np.ndarray
    p_y0: np.ndarray
    compute_ms_mean: np.ndarray
    compute_ms_max: np.ndarray
    fallbacks: np.ndarray
    max_cost: np.ndarray
    states: np.ndarray | None = None
    actions: np.ndarray | None = None


class _Tally:
    """Running per-episode totals while the batch steps."""

    def __init__(self, n: int, horizon: int, obs: np.ndarray, record: bool) -> None:
        self.active = np.ones(n, dtype=bool)
        self.steps = np.zeros(n, dtype=np.int64)
        self.returns = np.zeros(n)
        self.min_dist = np.full(n, np.inf)
        self.ms_sum, self.ms_max = np.zeros(n), np.zeros(n)
        self.fallbacks = np.zeros(n, dtype=np.int64)
        self.success = np.zeros(n, dtype=bool)
        self.catch_time, self.catch_speed = np.full(n, np.nan), np.full(n, np.nan)
        self.catch_distance = np.full(n, np.nan)
        self.violations = np.zeros(n, dtype=np.int64)
        self.max_cost = np.zeros(n)
        self.outcome = np.full(n, "truncated", dtype=object)
        self.states = self.actions = None
        if record:
            self.states = np.full((n, horizon + 1, 8), np.nan)
            self.actions = np.full((n, horizon, 3), np.nan)
            self.states[:, 0] = obs

    def policy_step(self, idx: np.ndarray, t: int, actions: np.ndarray, ms: np.ndarray,
                    fb: np.ndarray) -> None:
        self.ms_sum[idx] += ms
        self.ms_max[idx] = np.maximum(self.ms_max[idx], ms)
        self.fallbacks[idx] += fb
        if self.actions is not None:
            self.actions[idx, t] = actions

    def env_step(self, idx: np.ndarray, t: int, obs: np.ndarray, reward: np.ndarray, term: np.ndarray,
                 trunc: np.ndarray, info: Mapping[str, Any]) -> None:
        n = len(self.active)
        self.steps[idx] += 1
        self.returns[idx] += np.asarray(reward, dtype=np.float64)[idx]
        self.min_dist[idx] = np.minimum(self.min_dist[idx], np.asarray(info["distance"])[idx])
        if "cost" in info:
            cost = np.asarray(info["cost"], dtype=np.float64)[idx]
            self.max_cost[idx] = np.maximum(self.max_cost[idx], cost)
        if self.states is not None:
            self.states[idx, t + 1] = obs[idx]
        ended = idx[(term | trunc)[idx]]
        caught = np.asarray(info["is_success"], dtype=bool)
        hit = ended[caught[ended]]
        self.success[hit] = True
        self.catch_time[hit] = np.asarray(info.get("catch_time", np.full(n, np.nan)))[hit]
        self.catch_speed[hit] = np.asarray(info.get("catch_speed", np.full(n, np.nan)))[hit]
        self.catch_distance[hit] = np.asarray(info["distance"], dtype=np.float64)[hit]
        self.violations[ended] = np.asarray(info["constraint_violations"])[ended]
        self.outcome[ended] = np.where(caught[ended], "caught",
                                       np.where(term[ended], "out_of_bounds", "truncated"))
        self.active[ended] = False

    def result(self, p_y0: np.ndarray) -> EpisodeBatch:
        return EpisodeBatch(
            success=self.success, outcome=self.outcome, steps=self.steps, returns=self.returns,
            catch_time=self.catch_time, catch_speed=self.catch_speed,
            catch_distance=self.catch_distance, min_distance=self.min_dist,
            constraint_violations=self.violations, p_y0=p_y0,
            compute_ms_mean=self.ms_sum / np.maximum(self.steps, 1), compute_ms_max=self.ms_max,
            fallbacks=self.fallbacks, max_cost=self.max_cost, states=self.states, actions=self.actions)


def run_episodes(env: Any, policy: Any, seed: int | None = None, options: Mapping[str, Any] | None = None,
                 record: bool = False, horizon: int | None = None,
                 on_step: Callable[[], None] | None = None) -> EpisodeBatch:
    """Run the first episode of every sub-env of ``env`` to its end.

    Parameters
    ----------
    env : gymnasium.vector.VectorEnv
        E.g. :class:`ballcatch_env.BallCatchVectorEnv`; sub-env i is reset with ``seed + i``.
    policy : object with ``predict``, PolicyCaller, or callable
        A callable maps a batch of observations (m, 8) to actions (m, 3).
    seed : int, optional
        Seed of sub-env 0.
    options : mapping, optional
        Reset options (``p_z0``, ``p_x0``, ``v_bz``, ``p_y0``: scalars or arrays (num_envs,)).
    record : bool
        Keep every observation and action (:attr:`EpisodeBatch.states`, ``actions``).
    horizon : int, optional
        Step limit of the loop; default ``env.max_episode_steps`` (the env truncates anyway).
    on_step : callable, optional
        Called after the reset and after every step (the figures render frames there).

    Returns
    -------
    EpisodeBatch
    """
    if isinstance(policy, PolicyCaller):
        caller = policy
    elif callable(getattr(policy, "predict", None)):
        caller = PolicyCaller(policy)
    elif callable(policy):
        caller = PolicyCaller(_FunctionPolicy(policy))
    else:
        raise TypeError(f"policy {type(policy).__name__} has no predict method and is not callable")
    n = env.num_envs
    horizon = int(horizon if horizon is not None else getattr(env, "max_episode_steps", 10_000))
    obs, info = env.reset(seed=seed, options=dict(options) if options else None)
    p_y0 = np.asarray(info["p_y0"], dtype=np.float64).copy() if "p_y0" in info else np.full(n, np.nan)
    tally = _Tally(n, horizon, obs, record)
    if on_step is not None:
        on_step()
    for t in range(horizon):
        idx = np.flatnonzero(tally.active)
        acts, ms, fb = caller(obs[idx], episode_start=t == 0, rows=idx)
        actions = np.zeros((n, 3), dtype=np.float32)
        actions[idx] = acts
        tally.policy_step(idx, t, actions[idx], ms, fb)
        obs, reward, term, trunc, info = env.step(actions)
        tally.env_step(idx, t, obs, reward, term, trunc, info)
        if on_step is not None:
            on_step()
        if not tally.active.any():
            break
    return tally.result(p_y0)
