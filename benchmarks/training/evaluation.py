"""The success evaluation of training runs and shipped agents, on the shared episode runner.

Episode i of an evaluation set is ``env.reset(seed=seed + i)`` of the env config,
deterministic policy, success = ``info["is_success"]`` at the episode's end.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ballcatch_env import BallCatchVectorEnv

from ..episodes import run_episodes
from .hyperparams import check_dynamics, check_int

__all__ = ["evaluate_success"]


def evaluate_success(predict: Callable[[np.ndarray], np.ndarray], dynamics: str = "linear",
                     episodes: int = 200, seed: int = 10_000, env_kwargs: Mapping[str, Any] | None = None,
                     ) -> dict[str, float]:
    """Run ``episodes`` episodes in one batch, episode i from ``reset(seed=seed + i)``; count catches.

    Parameters
    ----------
    predict : callable
        Maps a batch of raw observations (k, 8) to actions (k, 3), e.g.
        ``lambda obs: controller.predict(obs)[0]``.
    dynamics : {"linear", "nonlinear"}
        The plant.
    episodes : int
        Number of episodes (initial conditions).
    seed : int
        Episode i is reset with ``seed + i``.
    env_kwargs : mapping, optional
        Other :class:`ballcatch_env.BallCatchConfig` fields (the default config otherwise).

    Returns
    -------
    dict
        ``success_rate`` (fraction of ``info["is_success"]`` at episode end),
        ``eq15_success_rate`` (catches in episodes that never broke eq. 15),
        ``eq15_episode_rate`` (episodes that never broke eq. 15), ``mean_return`` and
        ``mean_length`` (steps).
    """
    check_dynamics(dynamics)
    episodes = check_int("episodes", episodes, 1)
    seed = check_int("seed", seed, 0)
    env = BallCatchVectorEnv(num_envs=episodes, dynamics=dynamics, **dict(env_kwargs or {}))
    res = run_episodes(env, predict, seed=seed)
    env.close()
    clean = res.constraint_violations == 0
    return {"success_rate": float(res.success.mean()),
            "eq15_success_rate": float((res.success & clean).mean()),
            "eq15_episode_rate": float(clean.mean()), "mean_return": float(res.returns.mean()),
            "mean_length": float(res.steps.mean())}
