"""The world the env simulates beyond the paper's ideal one: presets, validation, parameter rows.

A *world* is the set of :class:`.config.BallCatchConfig` fields that make the env less
ideal than the paper's: noisy and late sensing, a ball in air, imperfect actuation, wind.
Every such field is off by default (``world="ideal"``), and the env then runs exactly the
ideal code path. The physics of these fields is in :mod:`.world_plant`; this module holds
what is decided before an episode runs:

- :data:`WORLD_DEFAULTS`: the ideal value of every world field;
- :data:`WORLD_PRESETS`: the named worlds (``"ideal"``, ``"mocap"``, ``"onboard"``;
  sources in docs/world.md);
- :func:`resolve_world`: a preset's values under the explicitly given fields, validated;
- :data:`ROW` and :func:`base_row`: the per-episode true parameters as one float row, the
  layout the compiled loops read (:data:`RANDOMIZABLE` entries of it drawn per episode,
  latency and input delay on the plant's sub-step grid, :func:`substep_grid`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["WORLD_DEFAULTS", "WORLD_PRESETS", "WORLD_FIELDS", "RANDOMIZABLE", "ON_SUBSTEPS", "ROW",
           "WORLD_NAMES", "resolve_world", "world_active", "base_row", "substep", "steps_of",
           "substep_grid", "field_of", "MAX_HISTORY"]

#: The ideal value of every world field (what ``world="ideal"`` gives).
WORLD_DEFAULTS: dict[str, Any] = {
    "position_noise_std": 0.0, "velocity_noise_std": 0.0, "attitude_noise_std": 0.0,
    "latency": 0.0, "ball_drag": 0.0, "thrust_gain": 1.0, "actuator_tau": 0.0,
    "input_delay": 0.0, "quad_drag": 0.0, "wind": (0.0, 0.0, 0.0), "gust_std": 0.0,
    "gust_tau": 0.5, "randomize": (),
}
WORLD_FIELDS = tuple(WORLD_DEFAULTS)

#: Named worlds; each lists the fields it changes from :data:`WORLD_DEFAULTS` (sources in
#: docs/world.md). ``randomize`` ranges are drawn uniformly per episode.
WORLD_PRESETS: dict[str, dict[str, Any]] = {
    "ideal": {},
    "mocap": {  # motion-capture arena: mm noise, ~10 ms latency, drag, a few % thrust error
        "position_noise_std": 0.001, "velocity_noise_std": 0.02, "attitude_noise_std": 0.002,
        "latency": 0.01, "ball_drag": 0.02,
        "randomize": {"thrust_gain": (0.97, 1.03)},
    },
    "onboard": {  # onboard vision: cm noise, ~30 ms latency, uncertain drag, ~10 % thrust, gusts
        "position_noise_std": 0.02, "velocity_noise_std": 0.1, "attitude_noise_std": 0.01,
        "latency": 0.03, "ball_drag": 0.02, "gust_std": 0.3, "gust_tau": 0.5,
        "randomize": {"thrust_gain": (0.9, 1.1), "ball_drag": (0.015, 0.025)},
    },
}
WORLD_NAMES = tuple(WORLD_PRESETS)

#: Layout of the per-episode row of true parameters (``wind`` is three entries).
ROW = ("position_noise_std", "velocity_noise_std", "attitude_noise_std", "ball_drag",
       "thrust_gain", "actuator_tau", "quad_drag", "wind_x", "wind_y", "wind_z", "gust_std",
       "gust_tau", "latency", "input_delay")
#: Entries of :data:`ROW` that ``randomize`` may draw per episode: every one (the wind per
#: component, ``wind_x``, ``wind_y``, ``wind_z``).
RANDOMIZABLE = ROW
#: Randomizable fields on the plant's sub-step grid: drawn uniformly among the multiples of
#: the sub-step h within [low, high] (:func:`substep_grid`), so a draw is always a whole
#: number of sub-steps.
ON_SUBSTEPS = ("latency", "input_delay")
#: At most this many plant sub-steps of latency or of input delay.
MAX_HISTORY = 1000
_NON_NEGATIVE = ("position_noise_std", "velocity_noise_std", "attitude_noise_std", "latency",
                 "ball_drag", "actuator_tau", "input_delay", "quad_drag", "gust_std")
_POSITIVE = ("thrust_gain", "gust_tau")


def _number(name: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def _check_value(name: str, value: float, label: str | None = None) -> None:
    label = name if label is None else label
    if name in _NON_NEGATIVE and value < 0:
        raise ValueError(f"{label} must be >= 0, got {value!r}")
    if name in _POSITIVE and not value > 0:
        raise ValueError(f"{label} must be > 0, got {value!r}")


def _wind(value: Any) -> tuple[float, float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
        raise TypeError(f"wind must be a 3-vector (m/s), got {value!r}")
    return tuple(_number("wind", v) for v in value)  # type: ignore[return-value]


def _randomize(value: Any) -> tuple[tuple[str, float, float], ...]:
    """``randomize`` as a sorted tuple of (field, low, high); a mapping or such a tuple."""
    if isinstance(value, Mapping):
        items = [(k, *v) if isinstance(v, (tuple, list)) else (k, v) for k, v in value.items()]
    elif isinstance(value, (tuple, list)):
        if not all(isinstance(v, (tuple, list)) for v in value):
            raise TypeError(f"randomize must be a mapping field -> (low, high), got {value!r}")
        items = [tuple(v) for v in value]
    else:
        raise TypeError(f"randomize must be a mapping field -> (low, high), got {value!r}")
    out = []
    for item in items:
        name = item[0]
        if name not in RANDOMIZABLE:
            raise ValueError(f"randomize: {name!r} cannot vary per episode; fields that can: "
                             f"{RANDOMIZABLE} (the wind per component)")
        if len(item) != 3:
            raise TypeError(f"randomize[{name!r}] must be a (low, high) pair, got {item[1:]!r}")
        low, high = _number(f"randomize[{name!r}]", item[1]), _number(f"randomize[{name!r}]", item[2])
        if low > high:
            raise ValueError(f"randomize[{name!r}] must have low <= high, got ({low}, {high})")
        _check_value(name, low, label=f"randomize[{name!r}] low")
        out.append((name, low, high))
    names = [n for n, _, _ in out]
    if len(set(names)) != len(names):
        raise ValueError(f"randomize names a field twice: {names}")
    return tuple(sorted(out))


def substep(dt: float, substeps: int) -> float:
    """The plant sub-step h = dt / substeps in s: the grid of latency and input delay."""
    return dt / substeps


def steps_of(name: str, value: float, h: float) -> int:
    """``value`` (s) as a whole number of sub-steps h, or ValueError naming ``name``."""
    k = round(value / h)
    if abs(k * h - value) > 1e-9 * max(1.0, value):
        raise ValueError(f"{name} ({value} s) must be a multiple of the plant sub-step "
                         f"dt / plant_substeps = {h:g} s")
    if k > MAX_HISTORY:
        raise ValueError(f"{name} ({value} s) is {k} plant sub-steps; at most {MAX_HISTORY}")
    return int(k)


def field_of(entry: str) -> str:
    """The config field a :data:`ROW` entry belongs to (``wind_x`` -> ``wind``)."""
    return "wind" if entry.startswith("wind_") else entry


def substep_grid(name: str, low: float, high: float, h: float) -> tuple[int, int]:
    """The sub-step counts (k_lo, k_hi) whose multiples of h lie in [low, high] (s).

    A draw of ``name`` from ``randomize`` is k h with k uniform on k_lo..k_hi. ValueError
    naming the field where no multiple of h lies in the range or k_hi exceeds
    :data:`MAX_HISTORY`.
    """
    k_lo, k_hi = math.ceil(low / h - 1e-9), math.floor(high / h + 1e-9)
    if k_lo > k_hi:
        raise ValueError(f"randomize[{name!r}] = ({low}, {high}) s holds no multiple of the plant "
                         f"sub-step dt / plant_substeps = {h:g} s")
    if k_hi > MAX_HISTORY:
        raise ValueError(f"randomize[{name!r}] high ({high} s) is {k_hi} plant sub-steps; at most "
                         f"{MAX_HISTORY}")
    return k_lo, k_hi


def resolve_world(world: str, given: Mapping[str, Any], dt: float, substeps: int) -> dict[str, Any]:
    """Every world field's value: the preset ``world``'s, under those ``given`` (not None).

    A field given explicitly is fixed: it overrides the preset's value and drops the
    preset's ``randomize`` range for it; an explicit ``randomize`` replaces the preset's.
    Returns normalized values (floats, ``wind`` a 3-tuple, ``randomize`` a sorted tuple of
    (field, low, high)). Raises ValueError / TypeError naming the field on bad values.
    """
    if not isinstance(world, str) or world not in WORLD_PRESETS:
        raise ValueError(f"world must be one of {WORLD_NAMES}, got {world!r}")
    preset = {**WORLD_DEFAULTS, **WORLD_PRESETS[world]}
    explicit = {k: v for k, v in given.items() if v is not None}
    values = {**preset, **explicit}
    out: dict[str, Any] = {}
    for name in WORLD_FIELDS:
        v = values[name]
        if name == "wind":
            out[name] = _wind(v)
        elif name == "randomize":
            out[name] = _randomize(v)
        else:
            out[name] = _number(name, v)
            _check_value(name, out[name])
    if "randomize" not in explicit:
        out["randomize"] = tuple(r for r in out["randomize"] if field_of(r[0]) not in explicit)
    h = substep(dt, substeps)
    for name in ON_SUBSTEPS:
        steps_of(name, out[name], h)
    for name, low, high in out["randomize"]:
        if name in ON_SUBSTEPS:
            substep_grid(name, low, high, h)
    return out


def world_active(values: Mapping[str, Any], obs_noise_std: float) -> bool:
    """Whether any world field (or ``obs_noise_std``) differs from the ideal world."""
    return obs_noise_std != 0.0 or any(
        _normalized_default(k) != values[k] for k in WORLD_FIELDS)


def _normalized_default(name: str) -> Any:
    v = WORLD_DEFAULTS[name]
    return float(v) if isinstance(v, (int, float)) else v


def base_row(values: Mapping[str, Any]) -> np.ndarray:
    """The :data:`ROW` of ``values`` before randomization (float64, shape (len(ROW),))."""
    w = values["wind"]
    flat = {**values, "wind_x": w[0], "wind_y": w[1], "wind_z": w[2]}
    return np.array([flat[k] for k in ROW], dtype=np.float64)
