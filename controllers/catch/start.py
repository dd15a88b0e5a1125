"""Whether a start at rest and level can be caught at all: the ceiling's one cell.

Linear plant: exact (up to the fixed points on each step's segment, see
:mod:`controllers.catch.linear.scan`), one SOCP per catch step and segment point.
Nonlinear plant: an upper bound from the thrust-cone relaxation (:mod:`controllers.catch.nonlinear.cone`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ballcatch_env import BallCatchConfig, start_state
from ballcatch_env.checks import is_real

from .linear.program import check_rules
from .linear.scan import linear_catchability
from .nonlinear.cone import cone_catchable
from .types import Catchability

__all__ = ["catchable", "nonlinear_bound"]


def nonlinear_bound() -> Callable[[BallCatchConfig, np.ndarray, str], Catchability]:
    """``cone_catchable(config, x0, rules) -> Catchability``, the nonlinear plant's upper bound."""
    return cone_catchable


def catchable(config: BallCatchConfig, p_z0: float, p_x0: float, v_bz: float, p_y0: float = 0.0,
              rules: str = "eq15") -> Catchability:
    """Can the start (p_z0, p_x0, v_bz, p_y0), quadrotor at rest and level, be caught at all?

    Parameters
    ----------
    config : BallCatchConfig
        The env's config: plant (``dynamics``), bounds, radius, episode length and
        ``catch_speed_max``.
    p_z0, p_x0, p_y0 : float
        Initial relative position in m.
    v_bz : float
        The ball's initial upward speed in m/s.
    rules : {"eq15", "free"}
        ``"eq15"``: the input box and the paper's state box on x(1..k); ``"free"``: the
        input box and the env's failure bounds only.

    Returns
    -------
    Catchability
        ``bound="exact"`` on the linear plant, ``"upper"`` on the nonlinear one.

    Raises
    ------
    TypeError
        If ``config`` is not a BallCatchConfig.
    ValueError
        On unknown ``rules`` or a non-finite start.
    """
    if not isinstance(config, BallCatchConfig):
        raise TypeError(f"config must be a BallCatchConfig, got {type(config).__name__}")
    check_rules(rules)
    for name, value in (("p_z0", p_z0), ("p_x0", p_x0), ("v_bz", v_bz), ("p_y0", p_y0)):
        if not is_real(value) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite real number, got {value!r}")
    x0 = start_state(p_z0, p_x0, v_bz, p_y0)
    if config.dynamics == "nonlinear":
        return nonlinear_bound()(config, x0, rules)
    return linear_catchability(config, x0, rules)
