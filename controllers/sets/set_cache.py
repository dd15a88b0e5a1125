"""Process-local cache of maximal admissible sets, by a hash of their exact inputs.

:func:`controllers.sets.maximal_admissible_set` looks its inputs up here before it
computes, so building MPC controllers for the same model and weights (a horizon sweep,
the benchmark's chunks) computes X_f once. The benchmark also hands the sets one process
computed to another (:func:`cached_admissible_sets` there, :func:`add_admissible_sets`
here). A key hashes the exact A_K, F, g, max_iter and tol, so a set is only ever reused
for the same inputs.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from typing import Any

import numpy as np

__all__ = ["cached_admissible_sets", "add_admissible_sets", "clear_admissible_sets", "cache_key",
           "lookup", "store"]

#: (H, h, k_star) by input hash, least recently used first.
_MAS_CACHE: OrderedDict[str, tuple[np.ndarray, np.ndarray, int]] = OrderedDict()
_MAS_CACHE_SIZE = 32


def cache_key(A_K: np.ndarray, F: np.ndarray, g: np.ndarray, max_iter: int, tol: float) -> str:
    """Hash of the exact inputs of one maximal admissible set computation."""
    digest = hashlib.sha256(f"{A_K.shape} {F.shape} {max_iter} {tol!r}".encode())
    for a in (A_K, F, g):
        digest.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return digest.hexdigest()


def lookup(key: str) -> tuple[np.ndarray, np.ndarray, int] | None:
    """The cached (H, h, k_star) of ``key``, or None."""
    if key not in _MAS_CACHE:
        return None
    _MAS_CACHE.move_to_end(key)
    return _MAS_CACHE[key]


def store(key: str, H: np.ndarray, h: np.ndarray, k_star: int) -> None:
    """Remember a converged result (the oldest entries beyond 32 are dropped)."""
    _MAS_CACHE[key] = (H, h, k_star)
    _trim()


def _trim() -> None:
    while len(_MAS_CACHE) > _MAS_CACHE_SIZE:
        _MAS_CACHE.popitem(last=False)


def cached_admissible_sets() -> dict[str, tuple[np.ndarray, np.ndarray, int]]:
    """The maximal admissible sets computed in this process, by input hash: (H, h, k_star).

    With :func:`add_admissible_sets` another process can reuse them.
    """
    return dict(_MAS_CACHE)


def clear_admissible_sets() -> None:
    """Forget the cached maximal admissible sets (e.g. to time their computation)."""
    _MAS_CACHE.clear()


def add_admissible_sets(sets: dict[str, tuple[Any, Any, int]]) -> None:
    """Add results of :func:`cached_admissible_sets` (from another process) to this one's.

    Raises
    ------
    TypeError, ValueError
        If an entry is not (H, h, k_star) of matching shapes with k_star >= 0.
    """
    if not isinstance(sets, dict):
        raise TypeError(f"sets must be a dict from cached_admissible_sets(), got {type(sets).__name__}")
    checked = {}
    for key, entry in sets.items():
        if not isinstance(key, str) or not isinstance(entry, tuple) or len(entry) != 3:
            raise TypeError("each entry must map a str key to (H, h, k_star)")
        H, h, k_star = (np.asarray(entry[0], dtype=np.float64), np.asarray(entry[1], dtype=np.float64),
                        entry[2])
        if H.ndim != 2 or h.shape != (H.shape[0],) or not isinstance(k_star, int) or k_star < 0:
            raise ValueError(f"bad admissible-set entry {key[:12]}: H {H.shape}, h {h.shape}, "
                             f"k_star {k_star!r}")
        checked[key] = (H, h, k_star)
    _MAS_CACHE.update(checked)
    _trim()
