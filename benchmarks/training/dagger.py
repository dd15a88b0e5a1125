"""DAgger from a planner: ``ballcatch-train --algo dagger --expert intercept|mpc``.

Iteration 0 runs the expert itself (behaviour cloning data); every later iteration runs the
learner (plus Gaussian action noise), and the expert labels every state the learner visits
with exactly that state's steps left. A label whose plan failed (the expert's fallback
input, e.g. where the learner has left the expert's tightened eq. 15 box) is counted
(``expert_fallbacks``) and left out. The labels of all iterations are aggregated and the
network is fitted to all of them (mean squared error of its mean action against the
expert's normalized action) before the next iteration. Starts are drawn from the
training box (the env config's ranges) and, a share ``wide_fraction`` of them (default half),
from a wider box (``WIDE_BOX``), with
``observe_time=True``: the network sees the time left.

The network is a stable-baselines3 PPO ``MlpPolicy`` with a ``VecNormalize`` whose
statistics are those of iteration 0's states (then frozen), so a run directory serves
with ``PPOPolicy.load`` and fine-tunes with ``ballcatch-train --algo ppo --init``. After
every iteration the policy is evaluated as a PPO run is (:func:`.evaluation.evaluate_success`
on ``reset(seed=eval_seed + i)``); the best by catches within eq. 15 is ``best_model.zip``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ballcatch_env import ENV_ID, BallCatchConfig, BallCatchVectorEnv
from ballcatch_env.checks import is_integer, is_real

from .evaluation import evaluate_success
from .experts import ExpertSpec, Labeller

__all__ = ["DAggerConfig", "DAggerRun", "WIDE_BOX", "load_dataset", "rollout", "run_dagger"]

logger = logging.getLogger(__name__)

#: The wider start box (beyond the paper grid's +-8 m and v_bz in [-2, 10] m/s).
WIDE_BOX = {"p_z0_range": (-8.5, 8.5), "p_x0_range": (-8.5, 8.5), "v_bz_range": (-3.0, 10.5),
            "p_y0_range": (-0.5, 0.5)}


@dataclass(frozen=True)
class DAggerConfig:
    """Settings of a DAgger run (``ballcatch-train --algo dagger --set key=value`` sets them).

    Attributes
    ----------
    iterations : int
        Iterations after the expert's own (iteration 0).
    episodes : int
        Episodes per iteration (``wide_fraction`` of them from ``WIDE_BOX``, the rest from the
        training box).
    epochs : int
        Passes over the aggregated data per iteration.
    batch_size, learning_rate : int, float
        Adam on the mean squared action error.
    rollout_noise : float
        Std of the Gaussian noise on the learner's normalized actions in its rollouts.
    margin : float
        Eq. 15 tightening of the expert (:mod:`.experts`).
    selection : {"earliest", "cheapest"}
        The linear InterceptMPC expert's catch-step selection (:mod:`.experts`).
    net_arch : list of int
        Hidden layers of the policy and value networks (ReLU).
    workers : int
        Labelling processes.
    eval_episodes, eval_seed : int
        The evaluation set after each iteration.
    max_wall_s : float or None
        No new iteration starts once the run has taken this long (s); None: no limit.
    wide_fraction : float
        Share of each iteration's episodes started from ``WIDE_BOX`` (the rest from the env
        config's box).
    dataset : str or None
        A previous run's ``dataset.npz`` (same expert, plant and margin): its labels are the
        start of the aggregate and stand in for iteration 0 (the expert's own rollouts are not
        run again; the ``VecNormalize`` statistics are its states'). The run's record names it,
        and its training time belongs to the agent's.
    """

    iterations: int = 6
    episodes: int = 400
    epochs: int = 30
    batch_size: int = 256
    learning_rate: float = 1e-3
    rollout_noise: float = 0.1
    margin: float = 0.05
    selection: str = "earliest"
    net_arch: list[int] = field(default_factory=lambda: [256, 256])
    workers: int = 2
    eval_episodes: int = 200
    eval_seed: int = 1_000_000
    max_wall_s: float | None = None
    wide_fraction: float = 0.5
    dataset: str | None = None

    def __post_init__(self) -> None:
        for name in ("iterations", "episodes", "epochs", "batch_size", "workers", "eval_episodes"):
            v = getattr(self, name)
            low = 0 if name == "iterations" else 1
            if not is_integer(v, numpy_scalars=False) or v < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
        for name in ("learning_rate", "rollout_noise"):
            v = getattr(self, name)
            if not is_real(v, numpy_scalars=False) or v < 0 or not np.isfinite(v):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.max_wall_s is not None and (not is_real(self.max_wall_s, numpy_scalars=False)
                                            or not self.max_wall_s > 0):
            raise ValueError(f"max_wall_s must be a positive number or None, got {self.max_wall_s!r}")
        if isinstance(self.wide_fraction, bool) or not isinstance(self.wide_fraction, (int, float)) \
                or not 0.0 <= self.wide_fraction <= 1.0:
            raise ValueError(f"wide_fraction must be a number in [0, 1], got {self.wide_fraction!r}")
        if self.dataset is not None and not (isinstance(self.dataset, str) and Path(self.dataset).is_file()):
            raise ValueError(f"dataset must be the path of a previous run's dataset.npz, "
                             f"got {self.dataset!r}")
        if not (isinstance(self.net_arch, list) and self.net_arch
                and all(isinstance(n, int) and n > 0 for n in self.net_arch)):
            raise ValueError(f"net_arch must be a list of positive ints, got {self.net_arch!r}")


def rollout(config: BallCatchConfig, act: Any, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Run ``n`` episodes of ``config`` from ``reset(seed=seed + i)``; return their states.

    ``act(obs, steps_left)`` maps the live observations (m, 9) and their steps left (m,) to
    actions (m, 3). Returns every observation a policy acted on (k, 9) and its steps left (k,).
    """
    env = BallCatchVectorEnv(num_envs=n, **config.replace(observe_time=True).to_dict())
    obs, _ = env.reset(seed=seed)
    live = np.ones(n, dtype=bool)
    seen, left = [], []
    for t in range(env.max_episode_steps):
        idx = np.flatnonzero(live)
        steps_left = np.full(len(idx), env.max_episode_steps - t)
        seen.append(obs[idx].astype(np.float64))
        left.append(steps_left)
        actions = np.zeros((n, 3), dtype=np.float32)  # ended sub-envs restart, unrecorded
        actions[idx] = act(obs[idx], steps_left)
        obs, _, term, trunc, _ = env.step(actions)
        live &= ~(term | trunc)
        if not live.any():
            break
    env.close()
    return np.concatenate(seen), np.concatenate(left)


@dataclass
class DAggerRun:
    """The state of a run: the aggregated data, the learner and its history."""

    states: np.ndarray
    steps_left: np.ndarray
    labels: np.ndarray
    model: Any
    history: list[dict[str, float]] = field(default_factory=list)
    losses: list[dict[str, float]] = field(default_factory=list)

    def add(self, states: np.ndarray, steps_left: np.ndarray, labels: np.ndarray) -> None:
        self.states = np.concatenate([self.states, states])
        self.steps_left = np.concatenate([self.steps_left, steps_left])
        self.labels = np.concatenate([self.labels, labels])


def _learner(config: BallCatchConfig, cfg: DAggerConfig, obs: np.ndarray, seed: int) -> Any:
    """An untrained PPO MlpPolicy on the clock env, its VecNormalize fixed to ``obs``' statistics."""
    import torch.nn as nn
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    venv = make_vec_env(ENV_ID, n_envs=1, seed=seed, env_kwargs=config.replace(observe_time=True).to_dict())
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=10.0)
    venv.obs_rms.mean = obs.mean(axis=0)
    venv.obs_rms.var = obs.var(axis=0)
    venv.obs_rms.count = float(len(obs))
    venv.training = False
    kwargs = {"net_arch": list(cfg.net_arch), "activation_fn": nn.ReLU, "log_std_init": -1.0}
    return PPO("MlpPolicy", venv, policy_kwargs=kwargs, seed=seed, device="cpu", verbose=0)


def _mean_actions(model: Any, obs_norm: Any) -> Any:
    policy = model.policy
    features = policy.extract_features(obs_norm)
    latent_pi, _ = policy.mlp_extractor(features)
    return policy.action_net(latent_pi)


def fit(model: Any, obs: np.ndarray, labels: np.ndarray, epochs: int, batch_size: int, lr: float,
        rng: np.random.Generator) -> float:
    """Fit the policy's mean action to ``labels`` (MSE, Adam); return the last epoch's mean loss."""
    import torch

    norm = model.get_vec_normalize_env()
    x = torch.as_tensor(norm.normalize_obs(obs).astype(np.float32))
    y = torch.as_tensor(labels.astype(np.float32))
    params = list(model.policy.mlp_extractor.policy_net.parameters()) + \
        list(model.policy.action_net.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    loss_sum = 0.0
    for _ in range(epochs):
        order = torch.as_tensor(rng.permutation(len(x)))
        loss_sum = 0.0
        for i in range(0, len(x), batch_size):
            b = order[i:i + batch_size]
            loss = torch.mean((_mean_actions(model, x[b]) - y[b]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach()) * len(b)
    return loss_sum / len(x)


def imitation_loss(model: Any, obs: np.ndarray, labels: np.ndarray) -> float:
    """Mean squared error of the policy's clipped mean action against ``labels``."""
    import torch

    norm = model.get_vec_normalize_env()
    with torch.no_grad():
        pred = _mean_actions(model, torch.as_tensor(norm.normalize_obs(obs).astype(np.float32))).numpy()
    return float(np.mean((np.clip(pred, -1.0, 1.0) - labels) ** 2))


def _policy_act(model: Any, noise: float, rng: np.random.Generator) -> Any:
    norm = model.get_vec_normalize_env()

    def act(obs: np.ndarray, steps_left: np.ndarray) -> np.ndarray:
        a, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
        if noise > 0:
            a = a + noise * rng.standard_normal(a.shape)
        return np.clip(a, -1.0, 1.0)

    return act


def _expert_act(label: Labeller, labelled: list[np.ndarray], failed: list[np.ndarray]) -> Any:
    """The expert acting in its own rollout; its labels are kept in ``labelled``, which of them
    are fallbacks in ``failed``."""

    def act(obs: np.ndarray, steps_left: np.ndarray) -> np.ndarray:
        a = label(obs[:, :8], steps_left)
        labelled.append(a)
        failed.append(label.failed)
        return a

    return act


def load_dataset(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observations (n, 9), steps left (n,) and labels (n, 3) of a run's ``dataset.npz``.

    Raises
    ------
    ValueError
        If the file lacks one of them, their lengths differ, or the observations have no clock.
    """
    with np.load(path) as d:
        missing = {"observations", "steps_left", "labels"} - set(d.files)
        if missing:
            raise ValueError(f"{path} is not a DAgger dataset: it lacks {sorted(missing)}")
        obs, left, labels = (np.asarray(d[k]) for k in ("observations", "steps_left", "labels"))
    n = len(obs)
    if not (obs.ndim == 2 and obs.shape[1] == 9 and labels.shape == (n, 3) and left.shape == (n,)):
        raise ValueError(f"{path}: observations must be (n, 9) with the clock, labels (n, 3) and steps_left "
                         f"(n,), got {obs.shape}, {labels.shape}, {left.shape}")
    return obs.astype(np.float64), left.astype(np.int64), labels.astype(np.float64)


def _collect(config: BallCatchConfig, act: Any, episodes: int, seed: int,
             wide_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    wide = int(round(episodes * wide_fraction))
    parts = [rollout(config, act, episodes - wide, seed)] if episodes > wide else []
    if wide:
        parts.append(rollout(config.replace(**WIDE_BOX), act, wide, seed + episodes))
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def run_dagger(config: BallCatchConfig, cfg: DAggerConfig, expert: ExpertSpec, seed: int, out: Path,
               ) -> DAggerRun:
    """Run DAgger; write ``model.zip``, ``best_model.zip`` (+ ``_vecnormalize.pkl``) and the
    aggregated labels ``dataset.npz`` into ``out``.

    Rollout seeds: iteration j resets its episodes with ``seed + 10**6 * (j + 1) + i``, disjoint
    from the evaluation set's ``eval_seed + i`` for the defaults. Returns the run (data,
    learner, per-iteration evaluation ``history`` and ``losses``).
    """
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    eval_kwargs = {k: v for k, v in config.to_dict().items() if k != "dynamics"} | {"observe_time": True}
    best = None
    run: DAggerRun | None = None
    t0 = time.perf_counter()
    with Labeller(expert, cfg.workers) as label:
        for j in range(cfg.iterations + 1):
            if cfg.max_wall_s is not None and time.perf_counter() - t0 > cfg.max_wall_s:
                logger.info("dagger: %.0f s budget spent; stopping before iteration %d", cfg.max_wall_s, j)
                break
            base = seed + 10**6 * (j + 1)
            if run is None and cfg.dataset is not None:
                states, left, labels = load_dataset(cfg.dataset)
                run = DAggerRun(states, left, labels, _learner(config, cfg, states, seed))
                logger.info("dagger: iteration 0 is %s (%d labels)", cfg.dataset, len(states))
            elif run is None:
                labelled: list[np.ndarray] = []
                failed: list[np.ndarray] = []
                states, left = _collect(config, _expert_act(label, labelled, failed), cfg.episodes, base,
                                        cfg.wide_fraction)
                ok = ~np.concatenate(failed)
                run = DAggerRun(states[ok], left[ok], np.concatenate(labelled)[ok],
                                _learner(config, cfg, states[ok], seed))
            else:
                states, left = _collect(config, _policy_act(run.model, cfg.rollout_noise, rng),
                                        cfg.episodes, base, cfg.wide_fraction)
                labels = label(states[:, :8], left)
                ok = ~label.failed
                run.add(states[ok], left[ok], labels[ok])
            before = imitation_loss(run.model, run.states, run.labels)
            train_loss = fit(run.model, run.states, run.labels, cfg.epochs, cfg.batch_size,
                             cfg.learning_rate, rng)
            after = imitation_loss(run.model, run.states, run.labels)
            norm = run.model.get_vec_normalize_env()

            def predict(obs: np.ndarray, model: Any = run.model, norm: Any = norm) -> np.ndarray:
                return np.clip(model.predict(norm.normalize_obs(obs), deterministic=True)[0], -1.0, 1.0)

            res = evaluate_success(predict, config.dynamics, cfg.eval_episodes, cfg.eval_seed,
                                   env_kwargs=eval_kwargs)
            res = {"timesteps": int(len(run.states)), "iteration": j, **res}
            run.history.append(res)
            run.losses.append({"iteration": j, "labels": int(len(run.states)), "loss_before_fit": before,
                               "loss_after_fit": after, "train_loss": train_loss,
                               "expert_fallbacks": label.fallbacks,
                               "wall_s": round(time.perf_counter() - t0, 1)})
            logger.info("dagger iteration %d: %d labels, imitation loss %.4f -> %.4f, success %.3f "
                        "(within eq. 15 %.3f)", j, len(run.states), before, after, res["success_rate"],
                        res["eq15_success_rate"])
            if best is None or (res["eq15_success_rate"], res["mean_return"]) > \
                    (best["eq15_success_rate"], best["mean_return"]):
                best = res
                run.model.save(out / "best_model.zip")
                norm.save(str(out / "best_model_vecnormalize.pkl"))
    run.model.save(out / "model.zip")
    run.model.get_vec_normalize_env().save(str(out / "model_vecnormalize.pkl"))
    np.savez_compressed(out / "dataset.npz", observations=run.states.astype(np.float32),
                        steps_left=run.steps_left, labels=run.labels.astype(np.float32))
    return run
