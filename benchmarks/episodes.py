"""Running the episodes of one chunk of grid cells for one controller and plant.

All episodes of a chunk go through one :class:`ballcatch_env.BallCatchVectorEnv`, each
sub-env pinned to its cell's initial condition and seeded with its episode's seed; only
each sub-env's first episode is tracked. The controller sees the observations of the
still-running episodes as one batch (``predict`` on (m, 8)); a controller whose
``predict`` rejects batches is called once per observation instead. Either way the
episodes equal those of single :class:`ballcatch_env.BallCatchEnv` instances reset with
the same seed and options.
"""

from __future__ import annotations

import inspect
import json
import logging
import math
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ballcatch_env import BallCatchVectorEnv

from .policies import build_controller, controller_label, single_thread_torch

__all__ = ["COLUMNS", "Chunk", "run_chunk", "PolicyCaller", "warm_up"]

logger = logging.getLogger(__name__)

# Column name -> type, in CSV order. ``cell_key`` identifies the cell's configuration in
# the resume store (it is dropped from episodes.csv).
COLUMNS: dict[str, type] = {
    "controller": str, "dynamics": str, "cell": int, "episode": int,
    "p_z0": float, "p_x0": float, "v_bz": float, "p_y0": float, "seed": int,
    "success": int, "outcome": str, "steps": int, "catch_time": float, "catch_speed": float,
    "min_distance": float, "constraint_violations": int,
    "compute_ms_mean": float, "compute_ms_max": float, "fallbacks": int, "cell_key": str,
}
TIMING_COLUMNS = ("compute_ms_mean", "compute_ms_max")


@dataclass(frozen=True)
class Chunk:
    """A unit of work: some cells, all their episodes, one controller, one plant.

    Attributes
    ----------
    controller : str
        Controller spec (see :mod:`benchmarks.policies`).
    dynamics : str
        ``"linear"`` or ``"nonlinear"``.
    env_kwargs : str
        JSON of the other :class:`ballcatch_env.BallCatchConfig` fields (sorted keys).
    cells : tuple
        ``(cell_index, p_z0, p_x0, v_bz)`` per cell.
    seeds : tuple
        Per cell, the tuple of its episodes' seeds.
    keys : tuple
        Per cell, its key in the resume store.
    """

    controller: str
    dynamics: str
    env_kwargs: str
    cells: tuple[tuple[int, float, float, float], ...]
    seeds: tuple[tuple[int, ...], ...]
    keys: tuple[str, ...]

    @property
    def n_episodes(self) -> int:
        return sum(len(s) for s in self.seeds)


_CONTROLLERS: dict[tuple[str, str, str], Any] = {}
# Terminal sets other processes computed (controllers._set_cache.cached_admissible_sets()),
# handed over before the next controller is built here.
_SHARED_SETS: dict[str, Any] = {}
_SHARED_LOCK = threading.Lock()


def share_sets(sets: dict[str, Any] | None) -> None:
    """Remember terminal sets another process computed, for the controllers built here next."""
    if sets:
        with _SHARED_LOCK:
            _SHARED_SETS.update(sets)


def _adopt_shared_sets() -> None:
    with _SHARED_LOCK:
        sets = dict(_SHARED_SETS)
        _SHARED_SETS.clear()
    if sets:
        from controllers._set_cache import add_admissible_sets

        add_admissible_sets(sets)


def _controller(chunk: Chunk, model: Any) -> Any:
    """The chunk's controller, built once per process and configuration."""
    key = (chunk.controller, chunk.dynamics, chunk.env_kwargs)
    if key not in _CONTROLLERS:
        _adopt_shared_sets()
        _CONTROLLERS[key] = build_controller(chunk.controller, model, chunk.dynamics)
    policy = _CONTROLLERS[key]
    single_thread_torch()  # per thread: chunks may run in a fresh thread with a cached policy
    from controllers import Controller

    if isinstance(policy, Controller):
        policy.reset()
    return policy


def warm_up(configs: list[tuple[str, str, str]]) -> dict[str, Any]:
    """Build (and cache) the controllers of ``(spec, dynamics, env_kwargs JSON)`` ahead of the chunks.

    Errors are left for the chunks to report. Returns the terminal sets computed in
    this process (for :func:`share_sets` in another), empty if none.
    """
    for spec, dynamics, env_kwargs in configs:
        key = (spec, dynamics, env_kwargs)
        if key in _CONTROLLERS:
            continue
        try:
            model = BallCatchVectorEnv(num_envs=1, dynamics=dynamics,
                                       **json.loads(env_kwargs)).model
            _CONTROLLERS[key] = build_controller(spec, model, dynamics)
        except Exception as exc:  # noqa: BLE001 - the chunk that needs it raises again
            logger.debug("warm-up of %s (%s) failed: %s", spec, dynamics, exc)
    sets = sys.modules.get("controllers._set_cache")
    return sets.cached_admissible_sets() if sets is not None else {}


class PolicyCaller:
    """Calls a policy's ``predict`` on a batch of observations and times it.

    The first call tries the whole batch; if ``predict`` raises or returns the wrong
    shape, this and every later call go one observation at a time. ``state`` is always
    None (policies are treated as memoryless); ``episode_start`` marks each episode's
    first step when ``predict`` accepts it.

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

    def _predict(self, obs: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, list]:
        kwargs: dict[str, Any] = {}
        if "state" in self._kw:
            kwargs["state"] = None
        if "episode_start" in self._kw:
            kwargs["episode_start"] = start
        if "deterministic" in self._kw:
            kwargs["deterministic"] = True
        out = self.policy.predict(obs, **kwargs)
        actions = out[0] if isinstance(out, tuple) else out
        info = getattr(self.policy, "last_info", None)
        return np.asarray(actions, dtype=np.float64), (list(info) if info is not None else [])

    def __call__(self, obs: np.ndarray, episode_start: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Actions (m, 3), compute ms per observation (m,) and fallback flags (m,) for obs (m, 8)."""
        m = len(obs)
        start = np.full(m, episode_start)
        if self.batched is not False:
            t0 = time.perf_counter()
            try:
                actions, info = self._predict(obs, start)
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
                return actions, np.full(m, 1e3 * elapsed / m), _fallbacks(info, m)
            if self.batched:
                raise ValueError(f"predict returned actions of shape {actions.shape} for {m} observations")
            self.batched = False
        actions = np.empty((m, 3))
        ms = np.empty(m)
        fb = np.zeros(m, dtype=bool)
        for i in range(m):
            t0 = time.perf_counter()
            a, info = self._predict(obs[i], start[i:i + 1])
            ms[i] = 1e3 * (time.perf_counter() - t0)
            a = a.reshape(-1)
            if a.shape != (3,):
                raise ValueError(f"predict returned an action of shape {a.shape} for one observation")
            actions[i] = a
            fb[i] = _fallbacks(info, 1)[0]
        return actions, ms, fb


def _fallbacks(info: list, m: int) -> np.ndarray:
    if len(info) != m:
        return np.zeros(m, dtype=bool)
    return np.array([bool(getattr(r, "fallback", False)) for r in info])


def _contiguous_runs(seeds: list[int]) -> list[tuple[int, int]]:
    """(begin, end) index ranges over which the seeds increase by one."""
    runs, begin = [], 0
    for i in range(1, len(seeds) + 1):
        if i == len(seeds) or seeds[i] != seeds[i - 1] + 1:
            runs.append((begin, i))
            begin = i
    return runs


def run_chunk(chunk: Chunk) -> list[dict[str, Any]]:
    """Run every episode of ``chunk``.

    Parameters
    ----------
    chunk : Chunk

    Returns
    -------
    list of dict
        One row per episode with the keys of :data:`COLUMNS`, in cell then episode order.
    """
    env_kwargs = json.loads(chunk.env_kwargs)
    episodes = [(c, k, e, s) for c, k, seeds in zip(chunk.cells, chunk.keys, chunk.seeds)
                for e, s in enumerate(seeds)]
    rows: list[dict[str, Any]] = []
    seeds = [ep[3] for ep in episodes]
    for begin, end in _contiguous_runs(seeds):
        rows.extend(_run_batch(chunk, env_kwargs, episodes[begin:end]))
    return rows


def _run_batch(chunk: Chunk, env_kwargs: dict[str, Any], episodes: list) -> list[dict[str, Any]]:
    n = len(episodes)
    # numpy, not the numba kernels: at <= ~64 envs x 30 steps per chunk they would save
    # ~1.5 ms per chunk but cost ~0.4 s per process to import and load (same results).
    env = BallCatchVectorEnv(num_envs=n, dynamics=chunk.dynamics, **env_kwargs)
    caller = PolicyCaller(_controller(chunk, env.model))
    cells = np.array([ep[0][1:] for ep in episodes])  # (n, 3): p_z0, p_x0, v_bz
    obs, info = env.reset(seed=episodes[0][3],
                          options={"p_z0": cells[:, 0], "p_x0": cells[:, 1], "v_bz": cells[:, 2]})
    p_y0 = info["p_y0"].copy()
    active = np.ones(n, dtype=bool)
    steps = np.zeros(n, dtype=np.int64)
    min_dist = np.full(n, np.inf)
    ms_sum, ms_max = np.zeros(n), np.zeros(n)
    fallbacks = np.zeros(n, dtype=np.int64)
    success = np.zeros(n, dtype=bool)
    catch_time, catch_speed = np.full(n, np.nan), np.full(n, np.nan)
    violations = np.zeros(n, dtype=np.int64)
    outcome = np.full(n, "truncated", dtype=object)
    for t in range(env.max_episode_steps):
        idx = np.flatnonzero(active)
        acts, ms, fb = caller(obs[idx], episode_start=t == 0)
        actions = np.zeros((n, 3), dtype=np.float32)
        actions[idx] = acts
        ms_sum[idx] += ms
        ms_max[idx] = np.maximum(ms_max[idx], ms)
        fallbacks[idx] += fb
        obs, _, term, trunc, info = env.step(actions)
        steps[idx] += 1
        min_dist[idx] = np.minimum(min_dist[idx], info["distance"][idx])
        ended = idx[(term | trunc)[idx]]
        hit = ended[info["is_success"][ended]]
        success[hit] = True
        catch_time[hit] = info["catch_time"][hit]
        catch_speed[hit] = info["catch_speed"][hit]
        violations[ended] = info["constraint_violations"][ended]
        outcome[ended] = np.where(info["is_success"][ended], "caught",
                                  np.where(term[ended], "out_of_bounds", "truncated"))
        active[ended] = False
        if not active.any():
            break
    env.close()
    label = controller_label(chunk.controller)
    rows = []
    for i, ((cell, z, x, v), key, e, seed) in enumerate(episodes):
        rows.append({
            "controller": label, "dynamics": chunk.dynamics, "cell": int(cell), "episode": int(e),
            "p_z0": float(z), "p_x0": float(x), "v_bz": float(v), "p_y0": float(p_y0[i]),
            "seed": int(seed), "success": int(success[i]), "outcome": str(outcome[i]),
            "steps": int(steps[i]), "catch_time": float(catch_time[i]),
            "catch_speed": float(catch_speed[i]), "min_distance": float(min_dist[i]),
            "constraint_violations": int(violations[i]),
            "compute_ms_mean": float(ms_sum[i] / max(steps[i], 1)), "compute_ms_max": float(ms_max[i]),
            "fallbacks": int(fallbacks[i]), "cell_key": key,
        })
    return rows


def parse_row(raw: dict[str, str]) -> dict[str, Any]:
    """Typed row from a CSV row of strings (``COLUMNS`` order and types)."""
    row: dict[str, Any] = {}
    for name, typ in COLUMNS.items():
        if name not in raw:
            raise ValueError(f"row lacks column {name!r}")
        value = raw[name]
        row[name] = float(value) if typ is float else (int(value) if typ is int else value)
    return row


def format_value(value: Any) -> str:
    """CSV text of a value; floats round-trip exactly (``repr``)."""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return str(value)
