"""Controllers the benchmark can run, named by short strings that survive pickling.

A controller spec is one of

- ``"mpc"``: ``controllers.MPCController(model)``;
- ``"lqr"``: ``controllers.LQRController(model)``;
- ``"ppo"``: ``controllers.PPOPolicy.load("default")`` on the linear plant,
  ``.load("nonlinear")`` on the nonlinear plant;
- ``"module:attr"``: a plug-in; ``attr`` is an object with ``predict``, a zero-argument
  callable returning one, or a callable taking the env's model (``env.unwrapped.model``);
- ``"path/to/model.zip"``: a stable-baselines3 PPO zip (through
  ``controllers.PPOPolicy.load(path)`` when available, else ``stable_baselines3.PPO.load``).

Workers receive the spec string and build the controller themselves
(:func:`build_controller`); the main process only checks availability
(:func:`check_available`) and fingerprints the code (:func:`fingerprint`).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import logging
import os
import re
import sys
from pathlib import Path
from typing import Any

__all__ = ["BUILTIN", "build_controller", "check_available", "controller_label", "fingerprint",
           "is_plugin", "single_thread_torch"]

logger = logging.getLogger(__name__)

BUILTIN = ("mpc", "lqr", "ppo")
#: Modules each builtin controller imports (checked up front without importing them).
_BUILTIN_NEEDS = {"mpc": ("controllers", "scipy", "clarabel"), "lqr": ("controllers", "scipy"),
                  "ppo": ("controllers", "stable_baselines3", "torch")}
_PLUGIN_RE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")


def is_plugin(spec: str) -> bool:
    """Whether ``spec`` names a ``module:attr`` plug-in."""
    return bool(_PLUGIN_RE.match(spec))


def _is_zip(spec: str) -> bool:
    return spec.lower().endswith(".zip")


def validate_spec(spec: Any) -> str:
    """Return ``spec`` if it is a builtin name, ``module:attr`` or a ``.zip`` path; else raise."""
    if not isinstance(spec, str):
        raise TypeError(f"controller spec must be a string, got {type(spec).__name__}")
    if spec in BUILTIN or is_plugin(spec) or _is_zip(spec):
        return spec
    raise ValueError(f"unknown controller {spec!r}; use one of {BUILTIN}, 'module:attr' or a .zip path")


def controller_label(spec: str) -> str:
    """Name of the controller in the CSV and plots: the builtin name, the plug-in's
    ``module:attr`` or the zip's file stem."""
    if _is_zip(spec):
        return Path(spec).stem
    return spec


def check_available(spec: str, dynamics: tuple[str, ...] = ("linear",)) -> None:
    """Fail now, in the main process, if ``spec`` cannot be built for the plants ``dynamics``.

    Raises
    ------
    ImportError
        If a module a builtin controller needs is not installed, a shipped PPO agent's
        file is missing, or a plug-in's module/attribute is missing.
    TypeError
        If a plug-in names neither an object with ``predict`` nor a callable.
    FileNotFoundError
        If a policy zip does not exist.
    """
    validate_spec(spec)
    # The builtins are checked without importing them: that would import scipy and
    # clarabel (or torch) here, in the main process, for nothing: the workers build them.
    if spec in _BUILTIN_NEEDS:
        for module in _BUILTIN_NEEDS[spec]:
            _find_module(module, f"the {spec} controller")
    if spec == "ppo":
        agents = _agents_dir()
        for d in dynamics:
            path = agents / f"{_ppo_agent(d)}.zip"
            if not path.is_file():
                raise ImportError(f"the ppo controller needs the shipped agent {_ppo_agent(d)!r}, which is "
                                  f"missing ({path}); choose other controllers, e.g. --controllers mpc,lqr")
    elif _is_zip(spec):
        if not Path(spec).is_file():
            raise FileNotFoundError(f"policy zip {spec!r} does not exist")
    elif is_plugin(spec):
        obj = _resolve_plugin_attr(spec)
        if not (callable(obj) or hasattr(obj, "predict")):
            raise TypeError(f"policy {spec!r} is neither an object with predict nor a callable")


def _ppo_agent(dynamics: str) -> str:
    return "default" if dynamics == "linear" else "nonlinear"


def _find_module(module: str, what: str) -> None:
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise ImportError(f"{what} needs the module {module!r}, which is not installed; "
                          "choose other controllers, e.g. --controllers lqr")


def _package_dir(name: str) -> Path:
    """Directory of package ``name``, found without importing it (a plain path if missing)."""
    module = sys.modules.get(name)
    if module is not None and getattr(module, "__file__", None):
        return Path(module.__file__).parent
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        spec = None
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    return Path(locations[0]) if locations else Path(name)


def _agents_dir() -> Path:
    """``controllers.ppo.AGENTS_DIR``, without importing ``controllers`` if it is not loaded yet."""
    ppo = sys.modules.get("controllers.ppo")
    return Path(ppo.AGENTS_DIR) if ppo is not None else _package_dir("controllers") / "agents"


def _import_attr(module: str, attr: str, what: str) -> Any:
    try:
        mod = importlib.import_module(module)
        return getattr(mod, attr)
    except (ImportError, AttributeError) as exc:
        raise ImportError(f"{what} needs {module}.{attr}, which is not available yet ({exc}); "
                          "choose other controllers, e.g. --controllers lqr") from exc


def _resolve_plugin_attr(spec: str) -> Any:
    module, attr = spec.split(":", 1)
    try:
        obj = importlib.import_module(module)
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


def build_controller(spec: str, model: Any, dynamics: str) -> Any:
    """Build the controller ``spec`` names for a plant with model ``model``.

    Parameters
    ----------
    spec : str
        A controller spec (module docstring).
    model : ballcatch_env.LinearModel
        ``env.unwrapped.model``, what model-based controllers and plug-in factories get.
    dynamics : {"linear", "nonlinear"}
        The plant; selects the builtin PPO agent.

    Returns
    -------
    object
        Anything with ``predict(obs, state=None, episode_start=None, deterministic=True)``.

    Notes
    -----
    If torch has been imported by then, its intra-op threads are set to one
    (:func:`single_thread_torch`): batches here are tens of states, and every core
    already runs a benchmark worker (extra threads made PPO 30x slower under load).
    """
    policy = _build(spec, model, dynamics)
    single_thread_torch()
    return policy


def _build(spec: str, model: Any, dynamics: str) -> Any:
    validate_spec(spec)
    if spec == "lqr":
        from controllers import LQRController

        return LQRController(model)
    if spec == "mpc":
        return _import_attr("controllers", "MPCController", "the mpc controller")(model)
    if spec == "ppo":
        cls = _import_attr("controllers", "PPOPolicy", "the ppo controller")
        return cls.load(_ppo_agent(dynamics))
    if _is_zip(spec):
        return _load_zip(Path(spec))
    return _plugin_from_attr(_resolve_plugin_attr(spec), model, spec)


def _load_zip(path: Path) -> Any:
    """A PPO zip: through ``PPOPolicy.load`` (which applies the ``<stem>_vecnormalize.pkl``
    beside it), or as a bare stable-baselines3 PPO on raw observations when there is none."""
    norm = path.with_name(path.stem + "_vecnormalize.pkl")
    try:
        cls = _import_attr("controllers", "PPOPolicy", "loading a PPO zip")
    except ImportError:
        cls = None
    if cls is not None and norm.is_file():
        return cls.load(path)
    from stable_baselines3 import PPO

    logger.warning("%s has no %s beside it: its agent sees raw observations", path, norm.name)
    return PPO.load(path, device="cpu")


def single_thread_torch() -> None:
    """One torch intra-op thread for the calling thread, if torch is imported.

    The setting is per thread under OpenMP, so callers repeat it in each thread
    that runs a policy.
    """
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def _hash_files(h: Any, paths: list[Path]) -> None:
    for p in sorted(paths):
        if p.is_file():
            h.update(str(p.name).encode())
            h.update(p.read_bytes())


def fingerprint(spec: str) -> str:
    """Hash of the code and weights behind ``spec``, so changed code does not reuse stale cells.

    Builtins hash every source file of ``ballcatch_env`` and ``controllers`` (and the
    shipped agents); a plug-in adds its module's source file (not its imports), a zip
    its bytes and those of the ``<stem>_vecnormalize.pkl`` beside it.
    """
    h = hashlib.sha256()
    for pkg in ("ballcatch_env", "controllers"):
        root = _package_dir(pkg)
        _hash_files(h, [p for p in root.rglob("*") if p.suffix in (".py", ".zip", ".pkl", ".json")
                        and "__pycache__" not in p.parts])
    if _is_zip(spec):
        zip_path = Path(spec)
        _hash_files(h, [zip_path, zip_path.with_name(zip_path.stem + "_vecnormalize.pkl")])
    elif is_plugin(spec):
        module = sys.modules.get(spec.split(":", 1)[0])
        source = getattr(module, "__file__", None)
        if source and os.path.isfile(source):
            _hash_files(h, [Path(source)])
    return h.hexdigest()[:16]
