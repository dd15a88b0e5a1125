"""The number checks every input check shares: a bool is neither an integer nor a real number here."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["is_integer", "is_real"]


def is_integer(value: Any, numpy_scalars: bool = True) -> bool:
    """Whether ``value`` is an int (or a NumPy integer, with ``numpy_scalars``), and not a bool.

    ``True`` is an int to Python, not a count to a check.
    """
    return isinstance(value, (int, np.integer) if numpy_scalars else int) and not isinstance(value, bool)


def is_real(value: Any, numpy_scalars: bool = True) -> bool:
    """Whether ``value`` is an int or a float (or a NumPy number, with ``numpy_scalars``), and not a bool.

    Finiteness and range are the caller's to check.
    """
    types = (int, float, np.integer, np.floating) if numpy_scalars else (int, float)
    return isinstance(value, types) and not isinstance(value, bool)
