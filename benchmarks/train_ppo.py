"""Train a stable-baselines3 PPO agent on ``BallCatch-v0``.

::

    ballcatch-train --dynamics linear --timesteps 2000000 --seed 0
    python -m benchmarks.train_ppo --dynamics nonlinear --set learning_rate=1e-4 --out runs/x

Hyperparameters come from ``benchmarks/ppo.yml`` (or ``--hyperparams FILE``): its
``default:`` section, updated by the section named after the plant, then by the
``--set key=value`` overrides (values parsed with ``yaml.safe_load``; dotted keys reach
into mappings). The agent sees ``gym.make("BallCatch-v0", dynamics=...)`` with the
env's own randomized initial conditions, through ``VecNormalize``.

The run directory (``runs/ppo_<dynamics>_seed<S>`` by default) holds

- ``model.zip`` + ``model_vecnormalize.pkl``: the final agent and its normalization,
- ``best_model.zip`` + ``best_model_vecnormalize.pkl``: the agent at the evaluation
  with the highest success rate (ties: higher return),
- ``config.yaml``: the resolved configuration (hyperparameters, env config, command),
- ``run.json``: seed, step count, wall time, package versions, final and best evaluation,
- ``evaluations.csv`` and ``learning_curve.png``: success rate and return against steps,
- ``progress.csv``: stable-baselines3's training log.

Evaluations run the deterministic policy on a fixed seeded set of episodes,
``env.reset(seed=eval_seed + i)`` for ``i < eval_episodes``, and count
``info["is_success"]``.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import logging
import math
import platform
import re
import shlex
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import ballcatch_env
from ballcatch_env import DYNAMICS, ENV_ID, BallCatchConfig

__all__ = [
    "DEFAULT_HYPERPARAMS",
    "HYPERPARAM_KEYS",
    "default_out",
    "evaluate_success",
    "load_hyperparams",
    "main",
    "parse_overrides",
    "plot_learning_curve",
    "resolve_hyperparams",
    "train",
]

logger = logging.getLogger(__name__)

DEFAULT_HYPERPARAMS = Path(__file__).with_name("ppo.yml")

#: Every key a hyperparameter section may hold.
HYPERPARAM_KEYS = frozenset({
    "n_envs", "vec_env", "policy", "policy_kwargs", "learning_rate", "n_steps", "batch_size",
    "n_epochs", "gamma", "gae_lambda", "ent_coef", "vf_coef", "clip_range", "max_grad_norm",
    "target_kl", "normalize", "torch_threads", "eval_freq", "eval_episodes", "eval_seed",
    "env_kwargs",
})
_INT_KEYS = ("n_envs", "n_steps", "batch_size", "n_epochs", "torch_threads", "eval_freq",
             "eval_episodes", "eval_seed")
_FLOAT_KEYS = ("gamma", "gae_lambda", "ent_coef", "vf_coef", "clip_range", "max_grad_norm")
_NORMALIZE_KEYS = frozenset({"norm_obs", "norm_reward", "clip_obs", "clip_reward"})
_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")
_FLOAT_RE = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


# ------------------------------------------------------------------ configuration
def default_out(dynamics: str, seed: int) -> Path:
    """Default run directory ``runs/ppo_<dynamics>_seed<seed>``."""
    return Path("runs") / f"ppo_{dynamics}_seed{seed}"


def _check_dynamics(dynamics: Any) -> str:
    if not isinstance(dynamics, str) or dynamics not in DYNAMICS:
        raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
    return dynamics


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def load_hyperparams(path: str | Path | None, dynamics: str) -> dict[str, Any]:
    """Hyperparameters for one plant: ``default:`` updated by the ``<dynamics>:`` section.

    Parameters
    ----------
    path : str or Path or None
        YAML file; None for the committed ``benchmarks/ppo.yml``.
    dynamics : {"linear", "nonlinear"}
        Which variant section to apply on top of ``default``.

    Returns
    -------
    dict
        A fresh (deep-copied) mapping, not yet validated.
    """
    _check_dynamics(dynamics)
    path = DEFAULT_HYPERPARAMS if path is None else Path(path)
    if not path.is_file():
        raise ValueError(f"hyperparameter file {str(path)!r} does not exist")
    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of env variants (default:, nonlinear:, ...)")
    unknown = set(data) - {"default", *DYNAMICS}
    if unknown:
        raise ValueError(f"{path}: unknown section(s) {sorted(unknown)}; allowed: default, {DYNAMICS}")
    hp: dict[str, Any] = {}
    for section in ("default", dynamics):
        values = data.get(section) or {}
        if not isinstance(values, dict):
            raise ValueError(f"{path}: section {section!r} must be a mapping")
        hp = _merge(hp, values)
    return copy.deepcopy(hp)


def _merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def parse_overrides(items: Iterable[str] | None) -> dict[str, Any]:
    """Turn ``["key=value", "a.b=value"]`` into a nested dict; values via ``yaml.safe_load``.

    Raises
    ------
    ValueError
        On an item without ``=``, an empty key or a value YAML cannot parse.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        if not isinstance(item, str) or "=" not in item:
            raise ValueError(f"override must look like key=value, got {item!r}")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ValueError(f"override {item!r} has an empty key")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ValueError(f"override {item!r}: cannot parse value: {exc}") from None
        if isinstance(value, str) and _FLOAT_RE.fullmatch(value.strip()):
            value = float(value)  # YAML 1.1 reads "6e-4" (no dot) as a string
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"override {item!r} conflicts with an earlier one")
        node[parts[-1]] = value
    return out


def resolve_hyperparams(dynamics: str, hyperparams: str | Path | None = None,
                        overrides: dict[str, Any] | Iterable[str] | None = None) -> dict[str, Any]:
    """Load, override and validate the hyperparameters; returns the resolved mapping."""
    hp = load_hyperparams(hyperparams, dynamics)
    if overrides is not None and not isinstance(overrides, dict):
        if isinstance(overrides, str):
            raise TypeError("overrides must be a dict or a list of 'key=value' strings, not a str")
        overrides = parse_overrides(overrides)
    hp = _merge(hp, overrides or {})
    _validate(hp)
    return hp


def env_kwargs(hp: dict[str, Any], dynamics: str = "linear") -> dict[str, Any]:
    """The env config fields of ``hp["env_kwargs"]`` (validated; lists become tuples).

    They reach ``gym.make("BallCatch-v0", dynamics=..., **env_kwargs)`` for training and
    for the evaluation that picks the best checkpoint, e.g. wider initial-condition
    ranges than the env's defaults.
    """
    raw = hp.get("env_kwargs") or {}
    if not isinstance(raw, dict):
        raise ValueError(f"env_kwargs must be a mapping of BallCatchConfig fields, got {raw!r}")
    if "dynamics" in raw:
        raise ValueError("env_kwargs must not set dynamics (use --dynamics)")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}
    BallCatchConfig(dynamics=dynamics, **kw)  # raises on unknown fields and bad values
    return kw


def _validate(hp: dict[str, Any]) -> None:
    unknown = set(hp) - HYPERPARAM_KEYS
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {sorted(unknown)}; allowed: {sorted(HYPERPARAM_KEYS)}")
    missing = {"n_envs", "n_steps", "batch_size", "learning_rate"} - set(hp)
    if missing:
        raise ValueError(f"missing hyperparameter(s) {sorted(missing)}")
    for key in _INT_KEYS:
        if key in hp:
            _check_int(key, hp[key], 0 if key == "eval_seed" else 1)
    for key in _FLOAT_KEYS:
        if key in hp:
            v = hp[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{key} must be a finite number >= 0, got {v!r}")
    for key in ("gamma", "gae_lambda"):
        if key in hp and not 0 < hp[key] <= 1:
            raise ValueError(f"{key} must lie in (0, 1], got {hp[key]!r}")
    if hp.get("target_kl") is not None:
        v = hp["target_kl"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise ValueError(f"target_kl must be null or > 0, got {v!r}")
    _learning_rate(hp["learning_rate"])
    env_kwargs(hp)
    if hp.get("vec_env", "dummy") not in ("dummy", "subproc"):
        raise ValueError(f"vec_env must be 'dummy' or 'subproc', got {hp['vec_env']!r}")
    if hp.get("policy", "MlpPolicy") != "MlpPolicy":
        raise ValueError(f"policy must be 'MlpPolicy', got {hp['policy']!r}")
    if hp["batch_size"] > hp["n_envs"] * hp["n_steps"]:
        raise ValueError(f"batch_size ({hp['batch_size']}) exceeds n_envs * n_steps "
                         f"({hp['n_envs'] * hp['n_steps']})")
    _normalize_kwargs(hp.get("normalize", True))
    _policy_kwargs(hp.get("policy_kwargs") or {})


def _learning_rate(value: Any) -> float | Callable[[float], float]:
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            start = float(value[4:])
        except ValueError:
            raise ValueError(f"learning_rate {value!r}: expected lin_<float>") from None
        if not (math.isfinite(start) and start > 0):
            raise ValueError(f"learning_rate {value!r} must be > 0")
        return lambda progress_remaining: progress_remaining * start
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"learning_rate must be a number > 0 or 'lin_<float>', got {value!r}")
    return float(value)


def _normalize_kwargs(value: Any) -> dict[str, Any] | None:
    if value is False or value is None:
        return None
    if value is True:
        return {"norm_obs": True, "norm_reward": True}
    if not isinstance(value, dict):
        raise ValueError(f"normalize must be true, false or a mapping, got {value!r}")
    unknown = set(value) - _NORMALIZE_KEYS
    if unknown:
        raise ValueError(f"unknown normalize key(s) {sorted(unknown)}; allowed: {sorted(_NORMALIZE_KEYS)}")
    return dict(value)


def _policy_kwargs(value: Any) -> dict[str, Any]:
    import torch.nn as nn

    if not isinstance(value, dict):
        raise ValueError(f"policy_kwargs must be a mapping, got {value!r}")
    kw = dict(value)
    if "activation_fn" in kw:
        name = kw["activation_fn"]
        classes = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}
        if name not in classes:
            raise ValueError(f"activation_fn must be one of {_ACTIVATIONS}, got {name!r}")
        kw["activation_fn"] = classes[name]
    arch = kw.get("net_arch")
    if arch is not None:
        ok_list = isinstance(arch, list) and all(
            isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in arch)
        ok_dict = isinstance(arch, dict) and set(arch) <= {"pi", "vf"} and all(
            isinstance(v, list) and all(isinstance(n, int) and n > 0 for n in v) for v in arch.values())
        if not (ok_list or ok_dict):
            raise ValueError(f"net_arch must be a list of positive ints or {{pi: [...], vf: [...]}}, "
                             f"got {arch!r}")
    return kw


# --------------------------------------------------------------------- evaluation
def evaluate_success(predict: Callable[[np.ndarray], np.ndarray], dynamics: str = "linear",
                     episodes: int = 200, seed: int = 10_000, envs: list | None = None
                     ) -> dict[str, float]:
    """Run ``episodes`` episodes in lockstep, ``env.reset(seed=seed + i)``, and count catches.

    Parameters
    ----------
    predict : callable
        Maps a batch of raw observations (k, 8) to actions (k, 3), e.g.
        ``lambda obs: controller.predict(obs)[0]``.
    dynamics : {"linear", "nonlinear"}
        Plant of ``gym.make("BallCatch-v0", dynamics=...)``; the rest of the config is the default.
    episodes : int
        Number of episodes (initial conditions).
    seed : int
        Episode i is reset with ``seed + i``.
    envs : list of gymnasium.Env, optional
        At least ``episodes`` envs to reuse (they are reset here).

    Returns
    -------
    dict
        ``success_rate`` (fraction of ``info["is_success"]`` at episode end),
        ``mean_return`` and ``mean_length`` (steps).
    """
    import gymnasium as gym

    _check_dynamics(dynamics)
    episodes = _check_int("episodes", episodes, 1)
    seed = _check_int("seed", seed, 0)
    if envs is None:
        envs = [gym.make(ENV_ID, dynamics=dynamics) for _ in range(episodes)]
    elif len(envs) < episodes:
        raise ValueError(f"need {episodes} envs, got {len(envs)}")
    obs = np.stack([envs[i].reset(seed=seed + i)[0] for i in range(episodes)])
    alive = np.ones(episodes, dtype=bool)
    returns = np.zeros(episodes)
    lengths = np.zeros(episodes, dtype=int)
    success = np.zeros(episodes, dtype=bool)
    while alive.any():
        idx = np.flatnonzero(alive)
        actions = np.asarray(predict(obs[idx]), dtype=np.float32).reshape(len(idx), 3)
        for j, i in enumerate(idx):
            o, r, term, trunc, info = envs[i].step(actions[j])
            obs[i] = o
            returns[i] += r
            lengths[i] += 1
            if term or trunc:
                alive[i] = False
                success[i] = bool(info["is_success"])
    return {"success_rate": float(success.mean()), "mean_return": float(returns.mean()),
            "mean_length": float(lengths.mean())}


# ---------------------------------------------------------------------- callbacks
def _callbacks(timesteps: int, hp: dict[str, Any], dynamics: str, out: Path, progress_bar: bool):
    from stable_baselines3.common.callbacks import BaseCallback

    class TqdmCallback(BaseCallback):
        """A tqdm bar over environment steps."""

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=timesteps, unit="step", desc=f"PPO {dynamics}", dynamic_ncols=True)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class SuccessEvalCallback(BaseCallback):
        """Evaluate the deterministic policy every ``eval_freq`` steps; keep the best agent."""

        def __init__(self) -> None:
            super().__init__()
            import gymnasium as gym

            self.freq = hp.get("eval_freq", 50_000)
            self.episodes = hp.get("eval_episodes", 200)
            self.seed = hp.get("eval_seed", 1_000_000)
            kw = env_kwargs(hp, dynamics)
            self.envs = [gym.make(ENV_ID, dynamics=dynamics, **kw) for _ in range(self.episodes)]
            self.history: list[dict[str, float]] = []
            self.best: dict[str, float] | None = None
            self.next_eval = 0

        def evaluate(self) -> None:
            vecnorm = self.model.get_vec_normalize_env()

            def predict(obs: np.ndarray) -> np.ndarray:
                if vecnorm is not None:
                    obs = vecnorm.normalize_obs(obs)
                return np.clip(self.model.predict(obs, deterministic=True)[0], -1.0, 1.0)

            res = evaluate_success(predict, dynamics, self.episodes, self.seed, self.envs)
            res = {"timesteps": int(self.num_timesteps), **res}
            self.history.append(res)
            self.logger.record("eval/success_rate", res["success_rate"])
            self.logger.record("eval/mean_return", res["mean_return"])
            logger.info("step %d: success %.3f, return %.3f", res["timesteps"], res["success_rate"],
                        res["mean_return"])
            key = (res["success_rate"], res["mean_return"])
            if self.best is None or key > (self.best["success_rate"], self.best["mean_return"]):
                self.best = res
                self.model.save(out / "best_model.zip")
                if vecnorm is not None:
                    vecnorm.save(str(out / "best_model_vecnormalize.pkl"))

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

    cbs = [SuccessEvalCallback()]
    if progress_bar:
        cbs.append(TqdmCallback())
    return cbs


# ------------------------------------------------------------------------ outputs
def plot_learning_curve(history: Sequence[dict[str, float]], path: str | Path, title: str = "") -> Path:
    """Save success rate and mean return against environment steps as a PNG (matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    del plt  # the Figure API needs no global state
    steps = [h["timesteps"] for h in history]
    fig = Figure(figsize=(7, 5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(steps, [h["success_rate"] for h in history], marker=".")
    ax1.set_ylabel("success rate")
    ax1.set_ylim(-0.02, 1.02)
    ax1.grid(True, alpha=0.3)
    ax2.plot(steps, [h["mean_return"] for h in history], marker=".", color="tab:orange")
    ax2.set_ylabel("mean return")
    ax2.set_xlabel("environment steps")
    ax2.grid(True, alpha=0.3)
    if title:
        ax1.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return Path(path)


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages a run depends on."""
    import gymnasium
    import matplotlib
    import stable_baselines3
    import torch

    return {"python": platform.python_version(), "ballcatch_env": ballcatch_env.__version__,
            "numpy": np.__version__, "gymnasium": gymnasium.__version__,
            "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "matplotlib": matplotlib.__version__, "pyyaml": yaml.__version__,
            "platform": platform.platform()}


def _jsonable(hp: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(hp, default=str))


# -------------------------------------------------------------------------- train
def train(dynamics: str = "linear", timesteps: int = 1_000_000, seed: int = 0,
          out: str | Path | None = None, overrides: dict[str, Any] | Iterable[str] | None = None,
          hyperparams: str | Path | None = None, progress_bar: bool = True,
          command: str | None = None) -> Path:
    """Train PPO on ``gym.make("BallCatch-v0", dynamics=dynamics)`` and write a run directory.

    Parameters
    ----------
    dynamics : {"linear", "nonlinear"}
        Plant of the env (the rest of the env config is the default).
    timesteps : int
        Environment steps to train for (stable-baselines3 rounds up to whole rollouts).
    seed : int
        Seeds torch, numpy, the envs (env i gets ``seed + i``) and PPO; the same seed
        and hyperparameters give the same weights.
    out : str or Path, optional
        Run directory; ``runs/ppo_<dynamics>_seed<seed>`` by default. Created if needed;
        files in it are overwritten.
    overrides : dict or list of str, optional
        Hyperparameter overrides, as a (nested) dict or as ``"key=value"`` strings.
    hyperparams : str or Path, optional
        YAML file of hyperparameters; the committed ``benchmarks/ppo.yml`` by default.
    progress_bar : bool
        Show a tqdm progress bar (on stderr).
    command : str, optional
        The command line to record in the run's config (the CLI passes its own).

    Returns
    -------
    Path
        The run directory.

    Notes
    -----
    Sets ``torch.set_num_threads(torch_threads)`` (1 by default) for the process.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    _check_dynamics(dynamics)
    timesteps = _check_int("timesteps", timesteps, 1)
    seed = _check_int("seed", seed, 0)
    if not isinstance(progress_bar, bool):
        raise TypeError(f"progress_bar must be a bool, got {type(progress_bar).__name__}")
    hp = resolve_hyperparams(dynamics, hyperparams, overrides)
    out = default_out(dynamics, seed) if out is None else Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)

    torch.set_num_threads(hp.get("torch_threads", 1))
    set_random_seed(seed)
    vec_cls = SubprocVecEnv if hp.get("vec_env", "dummy") == "subproc" else DummyVecEnv
    env_fields = env_kwargs(hp, dynamics)
    venv = make_vec_env(ENV_ID, n_envs=hp["n_envs"], seed=seed, vec_env_cls=vec_cls,
                        env_kwargs={"dynamics": dynamics, **env_fields})
    norm = _normalize_kwargs(hp.get("normalize", True))
    if norm is not None:
        venv = VecNormalize(venv, gamma=hp.get("gamma", 0.99), **norm)
    ppo_kwargs = {k: hp[k] for k in ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda",
                                     "ent_coef", "vf_coef", "clip_range", "max_grad_norm", "target_kl")
                  if k in hp}
    model = PPO(hp.get("policy", "MlpPolicy"), venv, learning_rate=_learning_rate(hp["learning_rate"]),
                policy_kwargs=_policy_kwargs(hp.get("policy_kwargs") or {}), seed=seed, verbose=0,
                device="cpu", **ppo_kwargs)
    model.set_logger(configure(str(out), ["csv"]))
    callbacks = _callbacks(timesteps, hp, dynamics, out, progress_bar)
    logger.info("training PPO on %s (%s) for %d steps, seed %d -> %s", ENV_ID, dynamics, timesteps,
                seed, out)
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=timesteps, callback=callbacks, progress_bar=False)
    finally:
        model.logger.close()  # the CSV writer holds progress.csv open
    wall = time.perf_counter() - t0

    model.save(out / "model.zip")
    if norm is not None:
        venv.save(str(out / "model_vecnormalize.pkl"))
    venv.close()
    evals = callbacks[0]
    history = evals.history
    with open(out / "evaluations.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)
    plot_learning_curve(history, out / "learning_curve.png",
                        f"PPO on {ENV_ID} ({dynamics}), seed {seed}")
    env_config = BallCatchConfig(dynamics=dynamics, **env_fields).to_dict()
    config = {"env_id": ENV_ID, "dynamics": dynamics, "timesteps": timesteps, "seed": seed,
              "hyperparams_file": str(hyperparams or DEFAULT_HYPERPARAMS.name),
              "hyperparams": _jsonable(hp), "env_config": _jsonable(env_config),
              "command": command}
    with open(out / "config.yaml", "w", encoding="utf-8") as fh:
        yaml.safe_dump(config, fh, sort_keys=False)
    run = {"seed": seed, "dynamics": dynamics, "timesteps_requested": timesteps,
           "timesteps": int(model.num_timesteps), "wall_time_s": round(wall, 1),
           "versions": package_versions(), "final_eval": history[-1], "best_eval": evals.best,
           "eval_set": {"episodes": evals.episodes, "seed": evals.seed,
                        "definition": "env.reset(seed=eval_seed + i), deterministic policy"},
           "command": command}
    with open(out / "run.json", "w", encoding="utf-8") as fh:
        json.dump(run, fh, indent=2)
    logger.info("done in %.0f s: final success %.3f, best %.3f at step %d", wall,
                history[-1]["success_rate"], evals.best["success_rate"], evals.best["timesteps"])
    return out


# ---------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ballcatch-train", description=__doc__.split("\n\n")[0])
    p.add_argument("--dynamics", choices=DYNAMICS, default="linear", help="plant (default: linear)")
    p.add_argument("--timesteps", type=int, default=1_000_000, help="environment steps (default: 1e6)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--out", type=Path, default=None,
                   help="run directory (default: runs/ppo_<dynamics>_seed<S>)")
    p.add_argument("--hyperparams", type=Path, default=None,
                   help="hyperparameter YAML (default: the committed benchmarks/ppo.yml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a hyperparameter (repeatable; value parsed as YAML)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point ``ballcatch-train``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    cmd_args = sys.argv[1:] if argv is None else list(argv)
    command = "ballcatch-train " + shlex.join(cmd_args)
    try:
        out = train(args.dynamics, args.timesteps, args.seed, args.out, args.overrides,
                    args.hyperparams, progress_bar=not args.no_progress, command=command)
    except (ValueError, TypeError) as exc:
        parser.error(str(exc))
    with open(out / "run.json", encoding="utf-8") as fh:
        run = json.load(fh)
    print(f"run directory: {out}")
    print(f"steps: {run['timesteps']}, wall time: {run['wall_time_s']} s")
    print(f"final eval success rate: {run['final_eval']['success_rate']:.3f} "
          f"(best {run['best_eval']['success_rate']:.3f} at step {run['best_eval']['timesteps']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
