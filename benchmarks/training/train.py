"""Train a stable-baselines3 PPO agent on ``BallCatch-v0`` and write a run directory.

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
``info["is_success"]`` (:func:`.evaluation.evaluate_success`).
"""

from __future__ import annotations

import json
import logging
import platform
import time
from collections.abc import Iterable, Sequence
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import ballcatch_env
from ballcatch_env import ENV_ID, BallCatchConfig

from ..files import atomic_write, csv_text, output_dir
from .hyperparams import (
    DEFAULT_HYPERPARAMS,
    check_dynamics,
    check_int,
    default_out,
    env_kwargs,
    learning_rate_schedule,
    normalize_kwargs,
    policy_kwargs,
    resolve_hyperparams,
)

__all__ = ["Algo", "package_versions", "plot_learning_curve", "train"]

logger = logging.getLogger(__name__)

class Algo(str, Enum):
    """The training algorithms of ``ballcatch-train --algo``."""

    PPO = "ppo"
    PPO_LAGRANGIAN = "ppo-lagrangian"
    DAGGER = "dagger"


_PPO_KEYS = ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "ent_coef", "vf_coef", "clip_range",
             "max_grad_norm", "target_kl")


def plot_learning_curve(history: Sequence[dict[str, float]], path: str | Path, title: str = "") -> Path:
    """Save success rate and mean return against environment steps as a PNG (matplotlib Agg)."""
    from matplotlib.figure import Figure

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


def _init_files(init: str | Path) -> tuple[Path, Path | None]:
    """The model zip of ``init`` (a run directory: its ``best_model.zip``; or a zip) and its
    ``<stem>_vecnormalize.pkl`` (None if absent)."""
    init = Path(init)
    zip_path = init / "best_model.zip" if init.is_dir() else init
    if not zip_path.is_file():
        raise ValueError(f"init {str(init)!r}: no model zip at {zip_path}")
    pkl = zip_path.with_name(zip_path.stem + "_vecnormalize.pkl")
    return zip_path, pkl if pkl.is_file() else None


def _make_model(hp: dict[str, Any], dynamics: str, seed: int, init: str | Path | None = None,
                lam: float | None = None) -> Any:
    """The PPO model on its (normalized) vector of training envs; ``init`` starts it from a
    trained agent's weights and observation statistics (a curriculum's next stage); ``lam``
    (PPO-Lagrangian) puts a :class:`.lagrangian.LagrangianReward` with that initial
    multiplier between the envs and the normalization."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    vec_cls = SubprocVecEnv if hp.get("vec_env", "dummy") == "subproc" else DummyVecEnv
    # "module:id": a subprocess env (vec_env: subproc) imports ballcatch_env, which registers the id
    venv = make_vec_env(f"ballcatch_env:{ENV_ID}", n_envs=hp["n_envs"], seed=seed, vec_env_cls=vec_cls,
                        env_kwargs={"dynamics": dynamics, **env_kwargs(hp, dynamics)})
    if lam is not None:
        from .lagrangian import LagrangianReward

        venv = LagrangianReward(venv, lam)
    norm = normalize_kwargs(hp.get("normalize", True))
    init_zip, init_pkl = _init_files(init) if init is not None else (None, None)
    if norm is not None and init_pkl is not None:
        logger.info("loading the VecNormalize pickle %s (loading a pickle runs the code in it)", init_pkl)
        venv = VecNormalize.load(str(init_pkl), venv)
        venv.training = True
    elif norm is not None:
        venv = VecNormalize(venv, gamma=hp.get("gamma", 0.99), **norm)
    model = PPO(hp.get("policy", "MlpPolicy"), venv,
                learning_rate=learning_rate_schedule(hp["learning_rate"]),
                policy_kwargs=policy_kwargs(hp.get("policy_kwargs") or {}), seed=seed, verbose=0,
                device="cpu", **{k: hp[k] for k in _PPO_KEYS if k in hp})
    if init_zip is not None:
        model.set_parameters(str(init_zip), exact_match=True, device="cpu")
    return model


def _write_run(out: Path, hp: dict[str, Any], evals: Any, model: Any, wall: float,
               record: dict[str, Any]) -> None:
    """evaluations.csv, learning_curve.png, config.yaml and run.json."""
    history = evals.history
    atomic_write(out / "evaluations.csv", csv_text(list(history[0]), history))
    dynamics, seed = record["dynamics"], record["seed"]
    algo = record.get("algo", "ppo")
    plot_learning_curve(history, out / "learning_curve.png", f"{algo} on {ENV_ID} ({dynamics}), seed {seed}")
    env_config = BallCatchConfig(dynamics=dynamics, **env_kwargs(hp, dynamics)).to_dict()
    config = {"env_id": ENV_ID, "algo": algo, "dynamics": dynamics, "timesteps": record["timesteps"],
              "seed": seed,
              "hyperparams_file": record["hyperparams_file"], "hyperparams": _jsonable(hp),
              "env_config": _jsonable(env_config), "command": record["command"]}
    with open(out / "config.yaml", "w", encoding="utf-8") as fh:
        yaml.safe_dump(config, fh, sort_keys=False)
    run = {"seed": seed, "algo": algo, "dynamics": dynamics, "timesteps_requested": record["timesteps"],
           "timesteps": int(model.num_timesteps), "wall_time_s": round(wall, 1),
           "versions": package_versions(), "final_eval": history[-1], "best_eval": evals.best,
           "eval_set": {"episodes": evals.episodes, "seed": evals.seed,
                        "definition": "env.reset(seed=eval_seed + i), deterministic policy"},
           "command": record["command"], **record.get("extra", {})}
    with open(out / "run.json", "w", encoding="utf-8") as fh:
        json.dump(run, fh, indent=2)


#: The files a run writes into its directory (module docstring).
RUN_FILES = ("model.zip", "model_vecnormalize.pkl", "best_model.zip", "best_model_vecnormalize.pkl",
             "config.yaml", "run.json", "evaluations.csv", "learning_curve.png", "progress.csv",
             "dataset.npz", "imitation.csv")


def _clear_run_dir(out: Path, overwrite: bool) -> None:
    """Refuse a directory holding another run's files, or (``overwrite``) delete them first,
    so that an interrupted run never leaves two runs' files mixed."""
    old = [n for n in RUN_FILES if (out / n).exists()]
    if not old:
        return
    if not overwrite:
        raise ValueError(f"out {str(out)!r} already holds a training run ({', '.join(old)}); choose another "
                         "directory, or overwrite it (--overwrite, overwrite=True: its run files are deleted "
                         "before training starts)")
    for name in old:
        (out / name).unlink()
    logger.info("deleted the earlier run's files in %s: %s", out, ", ".join(old))


def train(dynamics: str = "linear", timesteps: int | None = None, seed: int = 0,
          out: str | Path | None = None, overrides: dict[str, Any] | Iterable[str] | None = None,
          hyperparams: str | Path | None = None, progress_bar: bool = True,
          command: str | None = None, init: str | Path | None = None, algo: Algo | str = "ppo",
          cost_limit: float | None = None, lambda_lr: float = 0.05, lambda_init: float = 0.0,
          expert: str = "intercept", overwrite: bool = False) -> Path:
    """Train PPO on ``gym.make("BallCatch-v0", dynamics=dynamics)`` and write a run directory.

    Parameters
    ----------
    dynamics : {"linear", "nonlinear"}
        Plant of the env (other env fields from the ``env_kwargs`` hyperparameter).
    timesteps : int, optional
        Environment steps to train for (stable-baselines3 rounds up to whole rollouts);
        default the hyperparameters' ``n_timesteps`` (1e6 if they have none).
    seed : int
        Seeds torch, numpy, the envs (env i gets ``seed + i``) and PPO; the same seed
        and hyperparameters give the same weights.
    out : str or Path, optional
        Run directory; ``runs/ppo_<dynamics>_seed<seed>`` by default. Created if needed.
        One that already holds a run's files (:data:`RUN_FILES`) is refused unless
        ``overwrite``.
    overrides : dict or list of str, optional
        Hyperparameter overrides, as a (nested) dict or as ``"key=value"`` strings.
    hyperparams : str or Path, optional
        YAML file of hyperparameters; the committed ``benchmarks/training/ppo.yml`` by default.
    progress_bar : bool
        Show a tqdm progress bar (on stderr).
    command : str, optional
        The command line to record in the run's config (the CLI passes its own).
    init : str or Path, optional
        Start from a trained agent: a run directory (its ``best_model.zip``) or a model
        zip, with its ``_vecnormalize.pkl`` statistics where they exist. The network must
        match the hyperparameters'. For a curriculum: train on near starts, then go on
        from that agent on a wider box.
    overwrite : bool
        Delete an earlier run's files in ``out`` before training (else that is an error).
    algo : {"ppo", "ppo-lagrangian", "dagger"}
        ``"ppo-lagrangian"``: PPO on reward - lambda * cost with lambda by dual ascent on
        the episode cost against ``cost_limit`` (:mod:`.lagrangian`; ``lambda_lr``,
        ``lambda_init``). ``"dagger"``: imitation of ``expert`` (:mod:`.dagger`; the
        overrides set :class:`.dagger.DAggerConfig` fields and ``env_kwargs``; ``timesteps``
        and ``init`` do not apply).
    cost_limit, lambda_lr, lambda_init : float
        PPO-Lagrangian's limit on the mean episode cost, dual step size and initial lambda.
    expert : {"intercept", "mpc"}
        DAgger's expert.

    Returns
    -------
    Path
        The run directory.

    Notes
    -----
    Sets ``torch.set_num_threads(torch_threads)`` (1 by default) for the process.
    """
    import torch
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import set_random_seed

    from .callbacks import make_callbacks

    check_dynamics(dynamics)
    algo = Algo(algo)
    if (cost_limit is None) == (algo is Algo.PPO_LAGRANGIAN):
        raise ValueError("--cost-limit is required by --algo ppo-lagrangian and only taken by it")
    if algo is Algo.DAGGER:
        if init is not None:
            raise ValueError("--init does not apply to --algo dagger (fine-tune its run with --algo ppo)")
        return _train_dagger(dynamics, seed, out, overrides, expert, command, overwrite)
    if timesteps is not None:
        check_int("timesteps", timesteps, 1)
    seed = check_int("seed", seed, 0)
    if not isinstance(progress_bar, bool):
        raise TypeError(f"progress_bar must be a bool, got {type(progress_bar).__name__}")
    hp = resolve_hyperparams(dynamics, hyperparams, overrides)
    timesteps = int(hp.get("n_timesteps", 1_000_000) if timesteps is None else timesteps)
    out = output_dir(default_out(dynamics, seed) if out is None else out, "out")
    if not isinstance(overwrite, bool):
        raise TypeError(f"overwrite must be a bool, got {type(overwrite).__name__}")
    init_files = _init_files(init) if init is not None else None  # checked before anything is deleted
    out.mkdir(parents=True, exist_ok=True)
    inside = init_files is not None and any(p is not None and p.resolve().parent == out.resolve()
                                            for p in init_files)
    if inside:
        raise ValueError(f"init {str(init)!r} is inside out {str(out)!r}: the run would delete what it "
                         "starts from")
    _clear_run_dir(out, overwrite)

    torch.set_num_threads(hp.get("torch_threads", 1))
    set_random_seed(seed)
    lagrangian = algo is Algo.PPO_LAGRANGIAN
    model = _make_model(hp, dynamics, seed, init, lam=lambda_init if lagrangian else None)
    model.set_logger(configure(str(out), ["csv"]))
    callbacks = make_callbacks(timesteps, hp, dynamics, out, progress_bar)
    if lagrangian:
        from stable_baselines3.common.vec_env import unwrap_vec_wrapper

        from .lagrangian import DualAscentCallback, LagrangianReward

        callbacks.append(DualAscentCallback(unwrap_vec_wrapper(model.get_env(), LagrangianReward),
                                            cost_limit, lambda_lr))
    logger.info("training PPO on %s (%s) for %d steps, seed %d -> %s", ENV_ID, dynamics, timesteps, seed, out)
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=timesteps, callback=callbacks, progress_bar=False)
    finally:
        model.logger.close()  # the CSV writer holds progress.csv open
    wall = time.perf_counter() - t0
    model.save(out / "model.zip")
    venv = model.get_env()
    if model.get_vec_normalize_env() is not None:
        model.get_vec_normalize_env().save(str(out / "model_vecnormalize.pkl"))
    venv.close()
    evals = callbacks[0]
    extra = {}
    if lagrangian:
        dual = callbacks[-1]
        extra = {"lagrangian": {"cost_limit": cost_limit, "lambda_lr": lambda_lr, "lambda_init": lambda_init,
                                "rule": "lambda <- max(0, lambda + lambda_lr * (mean episode cost - "
                                        "cost_limit)) after each rollout", "history": dual.history}}
    _write_run(out, hp, evals, model, wall, {
        "dynamics": dynamics, "seed": seed, "timesteps": timesteps, "command": command, "algo": algo.value,
        "hyperparams_file": str(hyperparams or DEFAULT_HYPERPARAMS.name), "extra": extra})
    logger.info("done in %.0f s: final success %.3f, best %.3f at step %d", wall,
                evals.history[-1]["success_rate"], evals.best["success_rate"], evals.best["timesteps"])
    return out


class _History:
    """The evaluation record :func:`_write_run` reads, for a run without callbacks."""

    def __init__(self, history: list[dict[str, float]], episodes: int, seed: int) -> None:
        self.history, self.episodes, self.seed = history, episodes, seed
        self.best = max(history, key=lambda h: (h["eq15_success_rate"], h["mean_return"]))


def _train_dagger(dynamics: str, seed: int, out: str | Path | None,
                  overrides: dict[str, Any] | Iterable[str] | None, expert: str, command: str | None,
                  overwrite: bool = False) -> Path:
    """``--algo dagger``: :func:`.dagger.run_dagger` and the run directory's record."""
    import dataclasses

    from .dagger import DAggerConfig, run_dagger
    from .experts import ExpertSpec
    from .hyperparams import parse_overrides

    seed = check_int("seed", seed, 0)
    raw = dict(overrides) if isinstance(overrides, dict) else parse_overrides(overrides)
    kw = env_kwargs(raw, dynamics)
    names = {f.name for f in dataclasses.fields(DAggerConfig)}
    unknown = set(raw) - names - {"env_kwargs"}
    if unknown:
        raise ValueError(f"unknown DAgger setting(s) {sorted(unknown)}; known: {sorted(names)}, env_kwargs")
    cfg = DAggerConfig(**{k: v for k, v in raw.items() if k in names})
    config = BallCatchConfig(dynamics=dynamics, **kw)
    spec = ExpertSpec(expert, config, cfg.margin, cfg.selection)
    out = output_dir(Path("runs") / f"dagger_{dynamics}_seed{seed}" if out is None else out, "out")
    if not isinstance(overwrite, bool):
        raise TypeError(f"overwrite must be a bool, got {type(overwrite).__name__}")
    out.mkdir(parents=True, exist_ok=True)
    _clear_run_dir(out, overwrite)  # the same rule as PPO's: never two runs' files mixed
    import torch

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    run = run_dagger(config, cfg, spec, seed, out)
    wall = time.perf_counter() - t0
    hp = {"algo": "dagger", "expert": spec.expert.value, **dataclasses.asdict(cfg),
          "env_kwargs": {**kw, "observe_time": True}}
    atomic_write(out / "imitation.csv", csv_text(list(run.losses[0]), run.losses))
    run.model.num_timesteps = len(run.states)
    _write_run(out, hp, _History(run.history, cfg.eval_episodes, cfg.eval_seed), run.model, wall, {
        "dynamics": dynamics, "seed": seed, "timesteps": len(run.states), "command": command,
        "algo": "dagger", "hyperparams_file": "(DAggerConfig defaults and --set overrides)",
        "extra": {"imitation": run.losses, "observe_time": True}})
    return out
