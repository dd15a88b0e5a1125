"""State samplers of the set tests (grids and uniform draws over a box in chosen coordinates)."""

from __future__ import annotations

from typing import Any

import numpy as np


def _box(dims: tuple[int, ...], bounds: Any, base: Any, n_states: int) -> tuple[tuple[int, ...], np.ndarray,
                                                                                 np.ndarray]:
    dims = tuple(int(d) for d in dims)
    bounds = np.asarray(bounds, dtype=np.float64)
    if bounds.shape != (len(dims), 2):
        raise ValueError(f"bounds must have shape ({len(dims)}, 2), got {bounds.shape}")
    if any(not 0 <= d < n_states for d in dims):
        raise ValueError(f"dims must lie in [0, {n_states}), got {dims}")
    base_x = np.zeros(n_states) if base is None else np.asarray(base, dtype=np.float64)
    if base_x.shape != (n_states,):
        raise ValueError(f"base must have shape ({n_states},), got {base_x.shape}")
    return dims, bounds, base_x


def state_grid(dims: tuple[int, ...] = (0, 2), bounds: Any = ((-1.0, 1.0), (-1.0, 1.0)),
               num: int | tuple[int, ...] = 41, base: Any = None, n_states: int = 8) -> np.ndarray:
    """A regular grid over ``dims`` (``num`` points each, first dim slowest), others from ``base``."""
    dims, bounds, base_x = _box(dims, bounds, base, n_states)
    nums = (num,) * len(dims) if isinstance(num, (int, np.integer)) else tuple(num)
    if len(nums) != len(dims) or any(int(k) < 1 for k in nums):
        raise ValueError(f"num must be a positive int or one per dim, got {num!r}")
    axes = [np.linspace(lo, hi, int(k)) for (lo, hi), k in zip(bounds, nums)]
    mesh = np.meshgrid(*axes, indexing="ij")
    X = np.tile(base_x, (mesh[0].size, 1))
    for d, g in zip(dims, mesh):
        X[:, d] = g.ravel()
    return X


def random_states(n: int, dims: tuple[int, ...] = (0, 2), bounds: Any = ((-1.0, 1.0), (-1.0, 1.0)),
                  rng: Any = None, base: Any = None, n_states: int = 8) -> np.ndarray:
    """``n`` states uniform over the box ``bounds`` in ``dims`` (seeded by ``rng``), others from ``base``."""
    dims, bounds, base_x = _box(dims, bounds, base, n_states)
    X = np.tile(base_x, (n, 1))
    X[:, list(dims)] = np.random.default_rng(rng).uniform(bounds[:, 0], bounds[:, 1], size=(n, len(dims)))
    return X
