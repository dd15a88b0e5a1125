"""PPO training and shipping: ``ballcatch-train`` / ``python -m benchmarks.training``.

Modules: :mod:`.hyperparams` (``ppo.yml``, sections, overrides, validation),
:mod:`.evaluation` (the success evaluation on the shared episode runner),
:mod:`.callbacks` (SB3 callbacks; imports stable-baselines3), :mod:`.train` (the run),
:mod:`.cli`, :mod:`.ship` (``python -m benchmarks.training.ship``: copy an agent into
``controllers/agents/`` with its record).
"""

from .cli import build_parser, main
from .evaluation import evaluate_success
from .hyperparams import (
    DEFAULT_HYPERPARAMS,
    HYPERPARAM_KEYS,
    default_out,
    env_kwargs,
    load_hyperparams,
    parse_overrides,
    resolve_hyperparams,
)
from .train import package_versions, plot_learning_curve, train

__all__ = ["DEFAULT_HYPERPARAMS", "HYPERPARAM_KEYS", "build_parser", "default_out", "env_kwargs",
           "evaluate_success", "load_hyperparams", "main", "package_versions", "parse_overrides",
           "plot_learning_curve", "resolve_hyperparams", "train"]
