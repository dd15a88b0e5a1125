"""Controllers the success map can run: specs parsed once into objects that pickle.

A controller spec is one of

- a builtin name, a key of :data:`BUILTINS` (:mod:`.builtins`): ``"mpc"``, ``"lqr"``,
  ``"intercept"``, ``"ppo"``, ``"ppo-free"``, ``"ppo-eq15"``;
- ``"module:attr"``: a plug-in; ``attr`` is an object with ``predict``, a zero-argument
  callable returning one, or a callable taking the env's model (``env.unwrapped.model``);
- a stable-baselines3 PPO agent: a ``.zip`` or an rl-baselines3-zoo run directory. Its
  VecNormalize statistics are looked up as ``<stem>_vecnormalize.pkl`` beside the zip
  (what ``ballcatch-train`` writes), then ``<dir>/<stem>/vecnormalize.pkl`` and
  ``<dir>/BallCatch-v0/vecnormalize.pkl`` (where rl-zoo writes them); an agent without
  them is refused unless ``normalize=False`` (``--no-normalize``) says to run it on raw
  observations.

:func:`parse_spec` checks the syntax; :meth:`ControllerSpec.resolve` checks, in the main
process and before any work, that the controller can be built for the plants, and
returns the spec with its code fingerprint. Workers receive the spec object and
:meth:`ControllerSpec.build` the controller themselves. A builtin controller is one
:class:`Builtin` entry of :data:`BUILTINS`.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import inspect
import logging
import os
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ballcatch_env import BallCatchConfig

from .builtins import BUILTINS, DEFAULT_CONTROLLERS, Builtin, import_attr
from .fingerprint import code_hash, plugin_sources, project_hash

__all__ = ["BUILTINS", "DEFAULT_CONTROLLERS", "Builtin", "ControllerSpec", "parse_spec", "resolve_specs",
           "single_thread_torch"]

logger = logging.getLogger(__name__)

_PLUGIN_RE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")
#: The env id rl-zoo names its run's files after (``BallCatch-v0.zip``, ``BallCatch-v0/``).
RL_ZOO_ENV_NAME = "BallCatch-v0"
_NORM_SUFFIX = "_vecnormalize.pkl"


# ------------------------------------------------------------------ locating code without importing it
def _find_module(module: str, what: str) -> None:
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise ImportError(f"{what} needs the module {module!r}, which is not installed; "
                          "choose other controllers, e.g. --controllers lqr")


# ------------------------------------------------------------------ the spec objects
@dataclass(frozen=True)
class ControllerSpec:
    """A parsed controller spec (see the module docstring); frozen, pickles, compares by value.

    Attributes
    ----------
    text : str
        What the user wrote; the store keys use it.
    kind : {"builtin", "plugin", "agent"}
    label : str
        Name in the CSV, the summary and the plots: the builtin name, the plug-in's
        ``module:attr``, or the agent zip's stem (its run directory's name for rl-zoo).
    agent : str, optional
        The agent zip (kind ``"agent"``).
    stats : str, optional
        Its VecNormalize statistics, or None on raw observations (``normalize=False``).
    fingerprint : str, optional
        Hash of the code and weights behind it, set by :meth:`resolve`.
    """

    text: str
    kind: str
    label: str
    agent: str | None = None
    stats: str | None = None
    fingerprint: str | None = None

    def resolve(self, plants: Sequence[str | BallCatchConfig] = ("linear",),
                project: Any = None) -> ControllerSpec:
        """Check now, in this process, that the controller can be built for ``plants``;
        returns the spec with its :attr:`fingerprint`.

        ``plants`` are plant names (a default config of each) or the run's env configs
        (what the ``ppo`` builtin's choice of agent depends on). The fingerprint does not
        depend on them: a spec that has one is checked again and returned as it is.
        ``project`` is the run's :func:`.fingerprint.project_hash` (read here if not given).

        Raises
        ------
        ImportError
            A module a builtin needs is not installed, a shipped agent is missing, or a
            plug-in's module or attribute cannot be imported (a SyntaxError in it included).
        TypeError
            A plug-in names neither an object with ``predict`` nor a callable.
        FileNotFoundError
            An agent file does not exist.
        """
        extra: list[Path] = []
        if self.kind == "builtin":
            builtin = BUILTINS[self.text]
            # Checked without importing: that would import scipy and clarabel (or torch)
            # here, in the main process, for nothing: the workers build them.
            for module in builtin.modules:
                _find_module(module, f"the {self.text} controller")
            for config in _configs(plants):
                for path in builtin.files(config) if builtin.files else []:
                    if not path.is_file():
                        raise ImportError(
                            f"the {self.text} controller needs {path.name} on the {config.dynamics} plant "
                            f"(constraint_mode={config.constraint_mode!r}), which is missing ({path}); "
                            "choose other controllers, e.g. --controllers mpc,lqr")
        elif self.kind == "plugin":
            obj = _resolve_plugin_attr(self.text)
            if not (callable(obj) or hasattr(obj, "predict")):
                raise TypeError(f"policy {self.text!r} is neither an object with predict nor a callable")
            extra += plugin_sources(self.text.split(":", 1)[0])
        else:
            extra = [Path(p) for p in (self.agent, self.stats) if p is not None]
            for path in extra:
                if not path.is_file():
                    raise FileNotFoundError(f"policy file {str(path)!r} does not exist")
        if self.fingerprint is not None:
            return self
        return dataclasses.replace(self, fingerprint=code_hash(extra, project))

    def build(self, model: Any, plant: str | BallCatchConfig) -> Any:
        """The controller for a plant with model ``model`` (``env.unwrapped.model``);
        ``plant`` is the run's env config of that plant, or a plant name (its default config).

        Returns anything with ``predict(obs, state=None, episode_start=None, deterministic=True)``.
        If torch is imported by then, its intra-op threads are set to one
        (:func:`single_thread_torch`): batches here are tens of states, and every core
        already runs a benchmark worker (extra threads made PPO 30x slower under load).
        """
        (config,) = _configs([plant])
        if self.kind == "builtin":
            policy = BUILTINS[self.text].build(model, config)
        elif self.kind == "plugin":
            policy = _plugin_from_attr(_resolve_plugin_attr(self.text), model, self.text)
        else:
            policy = _load_agent(Path(self.agent), None if self.stats is None else Path(self.stats),
                                 config.dynamics)
        single_thread_torch()
        return policy


def _configs(plants: Sequence[str | BallCatchConfig]) -> list[BallCatchConfig]:
    if isinstance(plants, (str, BallCatchConfig)):
        raise TypeError(f"plants must be a sequence of plant names or configs, got {plants!r}")
    return [p if isinstance(p, BallCatchConfig) else BallCatchConfig(dynamics=p) for p in plants]


def resolve_specs(specs: Sequence[ControllerSpec], plants: Sequence[str | BallCatchConfig],
                  on_unavailable: Callable[[str, ImportError], None] | None = None,
                  ) -> tuple[ControllerSpec, ...]:
    """:meth:`ControllerSpec.resolve` of each spec, the project's files read once for all.

    A spec that cannot be built (ImportError) raises, or, with ``on_unavailable``, is left
    out after ``on_unavailable(spec.text, error)`` (which may raise instead).
    """
    project = None
    out = []
    for spec in specs:
        if spec.fingerprint is None and project is None:
            project = project_hash()
        try:
            out.append(spec.resolve(plants, project))
        except ImportError as exc:
            if on_unavailable is None:
                raise
            on_unavailable(spec.text, exc)
    return tuple(out)


def parse_spec(spec: Any, normalize: bool = True) -> ControllerSpec:
    """Parse one controller spec (module docstring); the agent's statistics are found here.

    Raises
    ------
    TypeError
        If ``spec`` is not a string (or a ControllerSpec, returned as is).
    ValueError
        On an unknown name, or an agent whose VecNormalize statistics cannot be found
        (naming the files looked for) while ``normalize`` is True.
    FileNotFoundError
        For a ``.zip`` or directory that does not exist.
    """
    if isinstance(spec, ControllerSpec):
        return spec
    if isinstance(spec, os.PathLike):
        spec = os.fspath(spec)
    if not isinstance(spec, str):
        raise TypeError(f"controller spec must be a string, got {type(spec).__name__}")
    if spec in BUILTINS:
        return ControllerSpec(spec, "builtin", spec)
    if _PLUGIN_RE.match(spec):
        return ControllerSpec(spec, "plugin", spec)
    path = Path(spec)
    if spec.lower().endswith(".zip") or path.is_dir():
        agent, stats = find_agent_files(path, normalize)
        label = path.name if path.is_dir() else path.stem
        return ControllerSpec(spec, "agent", label, str(agent), None if stats is None else str(stats))
    raise ValueError(f"unknown controller {spec!r}; use one of {tuple(BUILTINS)}, 'module:attr', "
                     "a .zip path or an rl-zoo run directory")


def find_agent_files(path: Path, normalize: bool = True) -> tuple[Path, Path | None]:
    """(agent zip, VecNormalize statistics or None) of a zip or a run directory."""
    if path.is_dir():
        from controllers.ppo import RUN_DIR_AGENTS, run_dir_agent

        found_zip = run_dir_agent(path)
        if found_zip is None:
            raise FileNotFoundError(f"run directory {str(path)!r} holds none of {', '.join(RUN_DIR_AGENTS)}")
        path = found_zip
    elif not path.is_file():
        raise FileNotFoundError(f"policy zip {str(path)!r} does not exist")
    looked = [path.with_name(path.stem + _NORM_SUFFIX), path.parent / path.stem / "vecnormalize.pkl",
              path.parent / RL_ZOO_ENV_NAME / "vecnormalize.pkl"]
    found = next((p for p in looked if p.is_file()), None)
    if not normalize:
        return path, None
    if found is None:
        raise ValueError(f"agent {str(path)!r} has no VecNormalize statistics; looked for "
                         f"{', '.join(str(p) for p in dict.fromkeys(looked))}; pass --no-normalize "
                         "(normalize=False) to run it on raw observations")
    return path, found


def _load_agent(agent: Path, stats: Path | None, dynamics: str) -> Any:
    ppo_policy = import_attr("controllers", "PPOPolicy", "loading a PPO agent")
    if stats is not None and stats == agent.with_name(agent.stem + _NORM_SUFFIX):
        return ppo_policy.load(agent)  # ballcatch-train's layout: PPOPolicy finds it
    from controllers.ppo import load_sb3_zip, read_vecnormalize

    model = load_sb3_zip(agent, device="cpu")
    if stats is None:
        logger.warning("%s runs on raw observations (no normalization)", agent)
        return ppo_policy(model, dynamics=dynamics)
    return ppo_policy(model, **read_vecnormalize(stats), dynamics=dynamics)


def _resolve_plugin_attr(spec: str) -> Any:
    module, attr = spec.split(":", 1)
    try:
        obj = importlib.import_module(module)
    except SyntaxError as exc:
        raise ImportError(f"the module of policy {spec!r} has a syntax error: {exc.msg} "
                          f"({exc.filename}, line {exc.lineno})") from None
    except ImportError as exc:
        raise ImportError(f"cannot import the module of policy {spec!r}: {exc}") from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ImportError(f"module {module!r} has no attribute {attr!r} (policy {spec!r})") from None
    return obj


def _plugin_from_attr(obj: Any, model: Any, spec: str) -> Any:
    """An object with ``predict`` from what ``module:attr`` names (see module docstring)."""
    if hasattr(obj, "predict") and not inspect.isclass(obj):
        return obj
    if not callable(obj):
        raise TypeError(f"policy {spec!r} is neither an object with predict nor a callable")
    try:
        params = [p for p in inspect.signature(obj).parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)]
    except (TypeError, ValueError):
        params = []
    policy = obj(model) if params else obj()
    if not hasattr(policy, "predict"):
        raise TypeError(f"policy {spec!r} returned {type(policy).__name__}, which has no predict method")
    return policy


def single_thread_torch() -> None:
    """One torch intra-op thread for the calling thread, if torch is imported.

    The setting is per thread under OpenMP, so callers repeat it in each thread
    that runs a policy.
    """
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
