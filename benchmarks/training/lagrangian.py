"""PPO-Lagrangian: ``ballcatch-train --algo ppo-lagrangian --cost-limit C``.

The constrained problem is max_pi J_r(pi) subject to J_c(pi) <= C, with J_c the expected
episode cost (the sum of the env's ``info["cost"]``, eq. 15's largest normalized excess per
step). PPO maximizes the Lagrangian's reward r - lambda * cost (:class:`LagrangianReward`,
between the envs and ``VecNormalize``), and after every rollout the multiplier takes one
projected dual-ascent step on the episodes that ended in it (:func:`dual_ascent`)::

    lambda <- max(0, lambda + lr * (mean episode cost - C))

``lagrangian/lambda`` and ``lagrangian/episode_cost`` go to the run's ``progress.csv``.
Importing this module imports stable-baselines3.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from ballcatch_env.checks import is_real

__all__ = ["DualAscentCallback", "LagrangianReward", "dual_ascent"]

logger = logging.getLogger(__name__)


def _check(name: str, value: Any, minimum: float = 0.0) -> float:
    if not is_real(value, numpy_scalars=False) or not math.isfinite(value) \
            or value < minimum:
        raise ValueError(f"{name} must be a finite number >= {minimum:g}, got {value!r}")
    return float(value)


def dual_ascent(lam: float, mean_cost: float, limit: float, lr: float) -> float:
    """One projected dual-ascent step: ``max(0, lam + lr * (mean_cost - limit))``."""
    return max(0.0, float(lam) + float(lr) * (float(mean_cost) - float(limit)))


class LagrangianReward(VecEnvWrapper):
    """Rewards r - lambda * ``info["cost"]``; keeps each ended episode's total cost.

    Parameters
    ----------
    venv : VecEnv
        The training envs (their infos carry ``cost``).
    lam : float
        Initial multiplier (>= 0).

    Attributes
    ----------
    lam : float
        The multiplier applied to the next steps (set by :class:`DualAscentCallback`).
    ended_costs : list of float
        Total cost of each episode ended since :meth:`pop_costs`.
    """

    def __init__(self, venv: VecEnv, lam: float = 0.0) -> None:
        super().__init__(venv)
        self.lam = _check("lambda_init", lam)
        self._running = np.zeros(venv.num_envs)
        self.ended_costs: list[float] = []

    def reset(self) -> Any:
        self._running[:] = 0.0
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        costs = np.array([float(info.get("cost", 0.0)) for info in infos])
        self._running += costs
        for i in np.flatnonzero(dones).tolist():
            self.ended_costs.append(float(self._running[i]))
            self._running[i] = 0.0
        return obs, rewards - self.lam * costs, dones, infos

    def pop_costs(self) -> list[float]:
        """The ended episodes' costs, emptied."""
        out, self.ended_costs = self.ended_costs, []
        return out


class DualAscentCallback(BaseCallback):
    """After each rollout: one :func:`dual_ascent` step of the wrapper's lambda; log both.

    A rollout in which no episode ended leaves lambda as it is.
    """

    def __init__(self, wrapper: LagrangianReward, cost_limit: float, lr: float) -> None:
        super().__init__()
        self.wrapper = wrapper
        self.cost_limit = _check("cost_limit", cost_limit)
        self.lr = _check("lambda_lr", lr)
        self.history: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        costs = self.wrapper.pop_costs()
        if not costs:
            return
        mean = float(np.mean(costs))
        self.wrapper.lam = dual_ascent(self.wrapper.lam, mean, self.cost_limit, self.lr)
        self.history.append({"timesteps": int(self.num_timesteps), "episode_cost": mean,
                             "lambda": self.wrapper.lam, "episodes": len(costs)})
        self.logger.record("lagrangian/lambda", self.wrapper.lam)
        self.logger.record("lagrangian/episode_cost", mean)
