"""The inputs both grid jobs share (the map and the ceiling): the grid, seeds, env kwargs, plants, keys.

:mod:`.plan` (the success map) and :mod:`.ceiling_job` (the ceiling) parse and check their
inputs here and nowhere else: the grid of starts, the comma lists and ``K=V`` env kwargs of
the command lines, the plants and their env configs, the integer checks, the seed of each
episode and the store key of each cell.

A grid is the Cartesian product of three axes of evenly spaced values. It is given
either by a preset name (see :data:`PRESETS`) or by an explicit spec::

    p_z0=START:STOP:NUM,p_x0=START:STOP:NUM,v_bz=START:STOP:NUM

where each axis holds NUM evenly spaced values from START to STOP, both ends included
(``numpy.linspace``). Cells are ordered v_bz-major, then p_z0, then p_x0, so that one
v_bz slice of the map is a contiguous block of cells.

Episode ``e`` of cell ``c`` (grid order) has seed
``seed * SEED_STRIDE + c * episodes_per_cell + e``, the same for every job and plant.
"""

from __future__ import annotations

import ast
import hashlib
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ballcatch_env import DYNAMICS, BallCatchConfig

__all__ = ["AXES", "FORMAT_VERSION", "PRESETS", "SEED_STRIDE", "Axis", "Grid", "as_grid", "cell_keys",
           "check_int", "check_names", "csv_list", "parse_env_kwargs", "parse_grid", "plant_configs",
           "seed_of"]

AXES = ("p_z0", "p_x0", "v_bz")
"""Grid axes, in the order they appear in a spec and in :attr:`Grid.cells`' tuples."""

# Preset specs.
# ``paper``: the authors' Fig. 13 grid, p_z0 and p_x0 in {-8, -6, ..., 8} m and relative
#   v_z0 in {-10, ..., 2} m/s, i.e. v_bz = -v_z0 in {-2, 0, ..., 10} m/s (567 cells).
# ``default``: 0.5 m steps over p_z0 in [-4, 4] m and p_x0 in [-5, 5] m, v_bz in
#   {-3, 0, 3, 6} m/s (1428 cells). Chosen from maps of the MPC (physical constraints,
#   linear plant) over p_z0, p_x0 in [-6, 6] m and v_bz in [-2, 10] m/s: its success
#   region is a column below the ball (|p_x0| <= 1 m) plus, once the ball rises, a wide
#   band above it that ends at |p_x0| ~ 4.5 m; falling balls (v_bz < 0) are caught only
#   from straight below. The default window shows every part of that frontier in each
#   slice (slice success 1 %, 11 %, 44 %, 46 %) and maps mpc, lqr and ppo in well under a
#   minute on two cores; the 0.5 m steps resolve the narrow column the coarse paper
#   grid (2 m steps) hits or misses by aliasing.
PRESETS: dict[str, str] = {
    "default": "p_z0=-4:4:17,p_x0=-5:5:21,v_bz=-3:6:4",
    "paper": "p_z0=-8:8:9,p_x0=-8:8:9,v_bz=-2:10:7",
}

_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_AXIS_RE = re.compile(rf"^\s*(\w+)\s*=\s*({_NUMBER})\s*:\s*({_NUMBER})\s*:\s*(\d+)\s*$")
MAX_AXIS_VALUES = 1000


@dataclass(frozen=True)
class Axis:
    """One grid axis: ``num`` evenly spaced values from ``start`` to ``stop`` inclusive."""

    name: str
    start: float
    stop: float
    num: int

    @property
    def values(self) -> np.ndarray:
        """The axis values, shape (num,). A single value is ``start``."""
        if self.num == 1:
            return np.array([self.start])
        return np.linspace(self.start, self.stop, self.num)

    def spec(self) -> str:
        """The axis in spec syntax, e.g. ``p_z0=-4:4:9``."""
        return f"{self.name}={_fmt(self.start)}:{_fmt(self.stop)}:{self.num}"


@dataclass(frozen=True)
class Grid:
    """A (p_z0, p_x0, v_bz) grid.

    Attributes
    ----------
    p_z0, p_x0, v_bz : Axis
        The three axes.
    name : str
        Preset name, or ``"custom"`` for an explicit spec.
    """

    p_z0: Axis
    p_x0: Axis
    v_bz: Axis
    name: str = "custom"

    @property
    def axes(self) -> tuple[Axis, Axis, Axis]:
        return (self.p_z0, self.p_x0, self.v_bz)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(n_v_bz, n_p_z0, n_p_x0): the map's shape, slices first."""
        return (self.v_bz.num, self.p_z0.num, self.p_x0.num)

    @property
    def n_cells(self) -> int:
        return self.p_z0.num * self.p_x0.num * self.v_bz.num

    @property
    def cells(self) -> list[tuple[float, float, float]]:
        """All cells as (p_z0, p_x0, v_bz), v_bz-major, then p_z0, then p_x0."""
        pz, px, vb = (a.values.tolist() for a in self.axes)
        return [(z, x, v) for v in vb for z in pz for x in px]

    def index(self, i: int) -> tuple[int, int, int]:
        """(i_v_bz, i_p_z0, i_p_x0) of cell number ``i``."""
        n_z, n_x = self.p_z0.num, self.p_x0.num
        return (i // (n_z * n_x), (i // n_x) % n_z, i % n_x)

    def spec(self) -> str:
        """The explicit spec that :func:`parse_grid` turns back into this grid."""
        return ",".join(a.spec() for a in self.axes)

    def to_dict(self) -> dict:
        """JSON-serializable description (name, spec, values per axis)."""
        return {"name": self.name, "spec": self.spec(),
                **{a.name: a.values.tolist() for a in self.axes}}


def _fmt(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else repr(float(v))


def parse_grid(spec: str) -> Grid:
    """Parse a preset name or an explicit ``p_z0=A:B:N,p_x0=A:B:N,v_bz=A:B:N`` spec.

    Parameters
    ----------
    spec : str
        A key of :data:`PRESETS` or an explicit spec naming each axis exactly once
        (in any order). NUM must be a positive integer (at most 1000); with NUM = 1,
        START must equal STOP.

    Returns
    -------
    Grid

    Raises
    ------
    TypeError
        If ``spec`` is not a string.
    ValueError
        On an unknown preset, malformed or duplicated axis, missing axis, non-finite
        bounds, NUM < 1, or START > STOP.
    """
    if not isinstance(spec, str):
        raise TypeError(f"grid spec must be a string, got {type(spec).__name__}")
    text = spec.strip()
    if text in PRESETS:
        grid = parse_grid(PRESETS[text])
        return Grid(*grid.axes, name=text)
    if "=" not in text:
        raise ValueError(f"unknown grid preset {spec!r}; presets: {sorted(PRESETS)}, or give "
                         "'p_z0=START:STOP:NUM,p_x0=START:STOP:NUM,v_bz=START:STOP:NUM'")
    axes: dict[str, Axis] = {}
    for part in text.split(","):
        m = _AXIS_RE.match(part)
        if m is None:
            raise ValueError(f"malformed grid axis {part.strip()!r} in {spec!r}; expected "
                             "NAME=START:STOP:NUM with NUM a positive integer")
        name, start, stop, num = m.group(1), float(m.group(2)), float(m.group(3)), int(m.group(4))
        if name not in AXES:
            raise ValueError(f"unknown grid axis {name!r} in {spec!r}; axes are {AXES}")
        if name in axes:
            raise ValueError(f"grid axis {name!r} given twice in {spec!r}")
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise ValueError(f"grid axis {name!r} bounds must be finite, got {start}:{stop}")
        if not 1 <= num <= MAX_AXIS_VALUES:
            raise ValueError(f"grid axis {name!r} needs 1 <= NUM <= {MAX_AXIS_VALUES}, got {num}")
        if start > stop:
            raise ValueError(f"grid axis {name!r} needs START <= STOP, got {start}:{stop}")
        if num == 1 and start != stop:
            raise ValueError(f"grid axis {name!r} with NUM=1 needs START == STOP, got {start}:{stop}")
        if num > 1 and start == stop:
            raise ValueError(f"grid axis {name!r} with START == STOP needs NUM=1, got {num}")
        axes[name] = Axis(name, start, stop, num)
    missing = [a for a in AXES if a not in axes]
    if missing:
        raise ValueError(f"grid spec {spec!r} lacks axis/axes {missing}; all of {AXES} are required")
    return Grid(axes["p_z0"], axes["p_x0"], axes["v_bz"])


# ---------------------------------------------------------------- seeds
SEED_STRIDE = 1_000_000
#: Part of every store key: bump it when a stored result would mean something else.
FORMAT_VERSION = 2


def seed_of(seed: int, cell: int, episode: int, episodes_per_cell: int) -> int:
    """Seed of episode ``episode`` of cell number ``cell`` under base seed ``seed``."""
    return seed * SEED_STRIDE + cell * episodes_per_cell + episode


# ---------------------------------------------------------------- text from the command lines
def _split_top_level(text: str) -> list[str]:
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    if depth != 0:
        raise ValueError(f"unbalanced brackets in {text!r}")
    parts.append("".join(cur))
    return [p for p in (q.strip() for q in parts) if p]


def parse_env_kwargs(text: str | None) -> dict[str, Any]:
    """Parse ``key=value,key=value`` into env keyword arguments.

    Values are Python literals where they parse (``0.02``, ``(-1, 1)``), else strings
    (``constraints=paper``). Commas inside brackets belong to the value.

    Raises
    ------
    ValueError
        On a malformed item or a repeated key.
    """
    if text is None or not text.strip():
        return {}
    out: dict[str, Any] = {}
    for item in _split_top_level(text):
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key.isidentifier() or not value:
            raise ValueError(f"malformed env kwarg {item!r}; expected key=value")
        if key in out:
            raise ValueError(f"env kwarg {key!r} given twice")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return out


def csv_list(text: str) -> list[str]:
    """The non-empty, stripped items of a comma-separated list (``"mpc, lqr"`` -> ``["mpc", "lqr"]``)."""
    return [p.strip() for p in text.split(",") if p.strip()]


# ---------------------------------------------------------------- checks
def check_int(name: str, value: Any, low: int) -> int:
    """``value`` if it is an int (not a bool) >= ``low``; else a ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return value


def check_names(name: str, values: Any, allowed: Sequence[str]) -> tuple[str, ...]:
    """``values`` as a tuple of distinct names from ``allowed`` (plants, rule sets).

    Raises
    ------
    TypeError
        If ``values`` is a string (one name is given as a one-item sequence).
    ValueError
        If it is empty, repeats a name or holds one not in ``allowed``.
    """
    if isinstance(values, str):
        raise TypeError(f"{name} must be a sequence of names, not the string {values!r}")
    values = tuple(values)
    if not values or any(v not in allowed for v in values) or len(set(values)) != len(values):
        raise ValueError(f"{name} must be distinct values from {tuple(allowed)}, got {list(values)}")
    return values


def as_grid(grid: str | Grid) -> Grid:
    """A grid from a preset name or spec (:func:`.grid.parse_grid`), or the Grid given."""
    grid = parse_grid(grid) if isinstance(grid, str) else grid
    if not isinstance(grid, Grid):
        raise TypeError(f"grid must be a spec string or a Grid, got {type(grid).__name__}")
    return grid


def plant_configs(dynamics: Sequence[str], env_kwargs: Mapping[str, Any] | None,
                  ) -> tuple[BallCatchConfig, ...]:
    """The env config of each plant: ``env_kwargs`` with ``dynamics=d``; built once per run.

    Raises
    ------
    TypeError
        If ``env_kwargs`` is not a mapping (or names a field the config lacks).
    ValueError
        If it names the plant (``dynamics``), or the config refuses a value.
    """
    if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
        raise TypeError(f"env_kwargs must be a dict, got {type(env_kwargs).__name__}")
    env_kwargs = dict(env_kwargs or {})
    if "dynamics" in env_kwargs:
        raise ValueError("give the plant with dynamics=..., not in env_kwargs")
    check_names("dynamics", dynamics, DYNAMICS)
    return tuple(BallCatchConfig(**env_kwargs, dynamics=d) for d in dynamics)


# ---------------------------------------------------------------- store keys
def _normalized(value: Any) -> Any:
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, (tuple, list)):
        return [_normalized(v) for v in value]
    return value


def cell_keys(job: Mapping[str, Any], config: BallCatchConfig, cells: Sequence[tuple[float, ...]],
              seeds: Sequence[tuple[int, ...]]) -> list[str]:
    """Store key per cell of one job on one plant: a hash of the job (``job``: what computes the
    result and its code's fingerprint), the env config, the cell and its seeds."""
    payload = {"format": FORMAT_VERSION, **job,
               "config": {k: _normalized(v) for k, v in sorted(config.to_dict().items())}}
    base = json.dumps(payload, sort_keys=True).encode()
    keys = []
    for cell, cell_seeds in zip(cells, seeds):
        h = hashlib.sha256(base)
        h.update(json.dumps({"cell": [float(v) for v in cell], "seeds": list(cell_seeds)}).encode())
        keys.append(h.hexdigest()[:24])
    return keys
