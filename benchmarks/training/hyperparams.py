"""PPO hyperparameters: the committed ``ppo.yml``, its sections, ``--set`` overrides, validation.

``ppo.yml`` is an rl-baselines3-zoo hyperparameter file that rl-zoo loads unchanged
(:mod:`.zoo`): the mapping under ``BallCatch-v0``, then ``ballcatch-train:`` (evaluation
and process settings rl-zoo ignores), then that section's ``linear:`` or ``nonlinear:``
for the plant. A file in the older format (``default:``, updated by ``linear:`` or
``nonlinear:``) is read too. Then come the ``--set key=value`` overrides (values parsed
with ``yaml.safe_load``; dotted keys reach into mappings).
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import yaml

from ballcatch_env import DYNAMICS, ENV_ID, BallCatchConfig, Dynamics
from ballcatch_env.checks import is_integer, is_real

from .zoo import zoo_sections

__all__ = ["DEFAULT_HYPERPARAMS", "HYPERPARAM_KEYS", "default_out", "env_kwargs", "load_hyperparams",
           "parse_overrides", "resolve_hyperparams"]

DEFAULT_HYPERPARAMS = Path(__file__).with_name("ppo.yml")

#: Every key a hyperparameter section may hold.
HYPERPARAM_KEYS = frozenset({
    "n_envs", "vec_env", "policy", "policy_kwargs", "learning_rate", "n_steps", "batch_size",
    "n_epochs", "gamma", "gae_lambda", "ent_coef", "vf_coef", "clip_range", "max_grad_norm",
    "target_kl", "normalize", "torch_threads", "eval_freq", "eval_episodes", "eval_seed",
    "env_kwargs", "n_timesteps",
})
_INT_KEYS = ("n_timesteps", "n_envs", "n_steps", "batch_size", "n_epochs", "torch_threads", "eval_freq",
             "eval_episodes", "eval_seed")
_FLOAT_KEYS = ("gamma", "gae_lambda", "ent_coef", "vf_coef", "clip_range", "max_grad_norm")
_NORMALIZE_KEYS = frozenset({"norm_obs", "norm_reward", "clip_obs", "clip_reward"})
_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")
_FLOAT_RE = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def default_out(dynamics: str, seed: int) -> Path:
    """Default run directory ``runs/ppo_<dynamics>_seed<seed>``."""
    return Path("runs") / f"ppo_{dynamics}_seed{seed}"


def check_dynamics(dynamics: Any) -> str:
    Dynamics.parse(dynamics, "dynamics")
    return dynamics


def check_int(name: str, value: Any, minimum: int) -> int:
    if not is_integer(value):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def load_hyperparams(path: str | Path | None, dynamics: str) -> dict[str, Any]:
    """Hyperparameters for one plant from a file (module docstring), merged in order.

    Parameters
    ----------
    path : str or Path or None
        YAML file; None for the committed ``benchmarks/training/ppo.yml``.
    dynamics : {"linear", "nonlinear"}
        Which plant's section applies last.

    Returns
    -------
    dict
        A fresh (deep-copied) mapping, not yet validated.
    """
    check_dynamics(dynamics)
    path = DEFAULT_HYPERPARAMS if path is None else Path(path)
    if not path.is_file():
        raise ValueError(f"hyperparameter file {str(path)!r} does not exist")
    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping ({ENV_ID}:, or default:, nonlinear:, ...)")
    if ENV_ID in data:
        sections = zoo_sections(data, dynamics, str(path))
    else:
        unknown = set(data) - {"default", *DYNAMICS}
        if unknown:
            raise ValueError(f"{path}: unknown section(s) {sorted(unknown)}; allowed: {ENV_ID} and "
                             f"ballcatch-train, or default and {DYNAMICS}")
        sections = [data.get(section) or {} for section in ("default", dynamics)]
    hp: dict[str, Any] = {}
    for values in sections:
        if not isinstance(values, dict):
            raise ValueError(f"{path}: every section must be a mapping, got {values!r}")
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
            check_int(key, hp[key], 0 if key == "eval_seed" else 1)
    for key in _FLOAT_KEYS:
        if key in hp:
            v = hp[key]
            if not is_real(v, numpy_scalars=False) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{key} must be a finite number >= 0, got {v!r}")
    for key in ("gamma", "gae_lambda"):
        if key in hp and not 0 < hp[key] <= 1:
            raise ValueError(f"{key} must lie in (0, 1], got {hp[key]!r}")
    if hp.get("target_kl") is not None:
        v = hp["target_kl"]
        if not is_real(v, numpy_scalars=False) or not v > 0:
            raise ValueError(f"target_kl must be null or > 0, got {v!r}")
    learning_rate_schedule(hp["learning_rate"])
    env_kwargs(hp)
    if hp.get("vec_env", "dummy") not in ("dummy", "subproc"):
        raise ValueError(f"vec_env must be 'dummy' or 'subproc', got {hp['vec_env']!r}")
    if hp.get("policy", "MlpPolicy") != "MlpPolicy":
        raise ValueError(f"policy must be 'MlpPolicy', got {hp['policy']!r}")
    if hp["batch_size"] > hp["n_envs"] * hp["n_steps"]:
        raise ValueError(f"batch_size ({hp['batch_size']}) exceeds n_envs * n_steps "
                         f"({hp['n_envs'] * hp['n_steps']})")
    normalize_kwargs(hp.get("normalize", True))
    policy_kwargs(hp.get("policy_kwargs") or {})


def learning_rate_schedule(value: Any) -> float | Callable[[float], float]:
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            start = float(value[4:])
        except ValueError:
            raise ValueError(f"learning_rate {value!r}: expected lin_<float>") from None
        if not (math.isfinite(start) and start > 0):
            raise ValueError(f"learning_rate {value!r} must be > 0")
        return lambda progress_remaining: progress_remaining * start
    if not is_real(value, numpy_scalars=False) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"learning_rate must be a number > 0 or 'lin_<float>', got {value!r}")
    return float(value)


def normalize_kwargs(value: Any) -> dict[str, Any] | None:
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


def policy_kwargs(value: Any) -> dict[str, Any]:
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
            is_integer(n, numpy_scalars=False) and n > 0 for n in arch)
        ok_dict = isinstance(arch, dict) and set(arch) <= {"pi", "vf"} and all(
            isinstance(v, list) and all(isinstance(n, int) and n > 0 for n in v) for v in arch.values())
        if not (ok_list or ok_dict):
            raise ValueError(f"net_arch must be a list of positive ints or {{pi: [...], vf: [...]}}, "
                             f"got {arch!r}")
    return kw
