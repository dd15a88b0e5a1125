"""rl-baselines3-zoo's hyperparameter format, read without rl-zoo and without ``eval``.

rl-zoo (``python -m rl_zoo3.train --conf-file FILE --env BallCatch-v0``) reads the mapping
under the env id and passes every key it does not handle itself (``n_envs``,
``n_timesteps``, ``normalize``, ``policy_kwargs`` as a Python string, ...) to the
algorithm. ``ballcatch-train`` reads the same mapping, then its own section
``ballcatch-train:`` (which rl-zoo never looks at): its evaluation and process settings,
and per-plant changes under ``linear:`` / ``nonlinear:``.
"""

from __future__ import annotations

import ast
from typing import Any

from ballcatch_env import DYNAMICS, ENV_ID

__all__ = ["OWN_SECTION", "RL_ZOO_KEYS", "policy_kwargs_from_text", "zoo_sections"]

#: The file's section for ``ballcatch-train`` alone.
OWN_SECTION = "ballcatch-train"
#: Keys rl-zoo consumes itself (the others go to ``PPO(...)``) that ballcatch-train supports too.
RL_ZOO_KEYS = frozenset({"n_envs", "n_timesteps", "normalize"})
_ACTIVATION_NAMES = {"Tanh": "tanh", "ReLU": "relu", "ELU": "elu", "LeakyReLU": "leaky_relu"}
_TORCH_PREFIXES = ("nn", "th.nn", "torch.nn")


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def _value(node: ast.AST, text: str) -> Any:
    """A literal, ``dict(...)``/``{...}`` of them, or a torch activation class (as its name)."""
    if isinstance(node, ast.Call) and _dotted(node.func) == "dict" and not node.args:
        return {kw.arg: _value(kw.value, text) for kw in node.keywords}
    if isinstance(node, ast.Dict):
        return {ast.literal_eval(k): _value(v, text) for k, v in zip(node.keys, node.values)}
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_value(v, text) for v in node.elts]
    name = _dotted(node)
    if name is not None:
        prefix, _, cls = name.rpartition(".")
        if prefix in _TORCH_PREFIXES and cls in _ACTIVATION_NAMES:
            return _ACTIVATION_NAMES[cls]
        raise ValueError(f"policy_kwargs {text!r}: {name} is not one of the supported activations "
                         f"nn.{', nn.'.join(_ACTIVATION_NAMES)}")
    try:
        return ast.literal_eval(node)
    except ValueError:
        raise ValueError(f"policy_kwargs {text!r}: cannot read {ast.unparse(node)!r}") from None


def policy_kwargs_from_text(text: str) -> dict[str, Any]:
    """The mapping of rl-zoo's ``policy_kwargs`` string, e.g.
    ``"dict(net_arch=[128, 128], activation_fn=nn.Tanh)"`` -> ``{"net_arch": [128, 128],
    "activation_fn": "tanh"}``. Parsed, never evaluated.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval").body
    except SyntaxError as exc:
        raise ValueError(f"policy_kwargs {text!r} is not a Python expression: {exc.msg}") from None
    value = _value(tree, text)
    if not isinstance(value, dict):
        raise ValueError(f"policy_kwargs {text!r} must be dict(...) or {{...}}")
    return value


def zoo_sections(data: dict[str, Any], dynamics: str, where: str) -> list[dict[str, Any]]:
    """The mappings to merge, in order, from a file in rl-zoo's format (``data[ENV_ID]`` exists)."""
    unknown = set(data) - {ENV_ID, OWN_SECTION}
    if unknown:
        raise ValueError(f"{where}: unknown top-level key(s) {sorted(unknown)}; "
                         f"allowed: {ENV_ID}, {OWN_SECTION}")
    zoo = dict(data[ENV_ID] or {})
    own = dict(data.get(OWN_SECTION) or {})
    for name, section in (("the env id's", zoo), (OWN_SECTION, own)):
        if not isinstance(section, dict):
            raise ValueError(f"{where}: {name} section must be a mapping")
    if isinstance(zoo.get("policy_kwargs"), str):
        zoo["policy_kwargs"] = policy_kwargs_from_text(zoo["policy_kwargs"])
    per_plant = {d: own.pop(d, None) or {} for d in DYNAMICS}
    return [zoo, own, per_plant[dynamics]]
