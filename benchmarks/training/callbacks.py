"""The callbacks of a training run: a tqdm bar and the success evaluation that keeps the best agent.

Importing this module imports stable-baselines3 (and torch).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from .evaluation import evaluate_success
from .hyperparams import env_kwargs

__all__ = ["SuccessEvalCallback", "TqdmCallback", "make_callbacks"]

logger = logging.getLogger(__name__)


class TqdmCallback(BaseCallback):
    """A tqdm bar over environment steps."""

    def __init__(self, timesteps: int, dynamics: str) -> None:
        super().__init__()
        self.timesteps = timesteps
        self.dynamics = dynamics

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=self.timesteps, unit="step", desc=f"PPO {self.dynamics}", dynamic_ncols=True)

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


class SuccessEvalCallback(BaseCallback):
    """Evaluate the deterministic policy every ``eval_freq`` steps; keep the best agent in ``out``.

    The best agent has the highest success rate, counting only catches within eq. 15 where
    the env's ``constraint_mode`` is not ``"count"``; ties go to the higher mean return.

    Parameters
    ----------
    hp : dict
        Resolved hyperparameters (``eval_freq``, ``eval_episodes``, ``eval_seed``, ``env_kwargs``).
    dynamics : {"linear", "nonlinear"}
    out : Path
        Run directory: ``best_model.zip`` (+ ``best_model_vecnormalize.pkl``) go there.
    """

    def __init__(self, hp: dict[str, Any], dynamics: str, out: Path) -> None:
        super().__init__()
        self.freq = hp.get("eval_freq", 50_000)
        self.episodes = hp.get("eval_episodes", 200)
        self.seed = hp.get("eval_seed", 1_000_000)
        self.dynamics = dynamics
        self.env_kwargs = env_kwargs(hp, dynamics)
        self.out = out
        # Under eq. 15's rules (terminate, penalize) the best agent is the one that catches
        # most while keeping them; under "count", the one that catches most.
        ruled = self.env_kwargs.get("constraint_mode", "count") != "count"
        self.select = "eq15_success_rate" if ruled else "success_rate"
        self.history: list[dict[str, float]] = []
        self.best: dict[str, float] | None = None
        self.next_eval = 0

    def evaluate(self) -> None:
        vecnorm = self.model.get_vec_normalize_env()

        def predict(obs: np.ndarray) -> np.ndarray:
            if vecnorm is not None:
                obs = vecnorm.normalize_obs(obs)
            return np.clip(self.model.predict(obs, deterministic=True)[0], -1.0, 1.0)

        res = evaluate_success(predict, self.dynamics, self.episodes, self.seed, env_kwargs=self.env_kwargs)
        res = {"timesteps": int(self.num_timesteps), **res}
        self.history.append(res)
        self.logger.record("eval/success_rate", res["success_rate"])
        self.logger.record("eval/mean_return", res["mean_return"])
        logger.info("step %d: success %.3f (within eq. 15 %.3f), return %.3f", res["timesteps"],
                    res["success_rate"], res["eq15_success_rate"], res["mean_return"])
        key = (res[self.select], res["mean_return"])
        if self.best is None or key > (self.best[self.select], self.best["mean_return"]):
            self.best = res
            self.model.save(self.out / "best_model.zip")
            if vecnorm is not None:
                vecnorm.save(str(self.out / "best_model_vecnormalize.pkl"))

    def _on_training_start(self) -> None:
        self.evaluate()
        self.next_eval = self.num_timesteps + self.freq

    def _on_rollout_start(self) -> None:
        # Called after each policy update: the evaluated policy is the current one.
        if self.num_timesteps >= self.next_eval:
            self.evaluate()
            while self.next_eval <= self.num_timesteps:
                self.next_eval += self.freq

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.evaluate()  # the final agent, after its last update


def make_callbacks(timesteps: int, hp: dict[str, Any], dynamics: str, out: Path,
                   progress_bar: bool) -> list[BaseCallback]:
    """The evaluation callback first (the caller reads its history), then the bar if asked for."""
    cbs: list[BaseCallback] = [SuccessEvalCallback(hp, dynamics, out)]
    if progress_bar:
        cbs.append(TqdmCallback(timesteps, dynamics))
    return cbs
