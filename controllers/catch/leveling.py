"""The safe input a catch planner applies when it has no plan: no thrust, level at full rate.

With f = max(f_min, 0) and the body rates driving the tilt back to level (clipped to the
rate bound), |theta| and |phi| only shrink, so this input never tilts past eq. 15's bound.
On the nonlinear plant (acceleration f R e3 = 0) it cannot change |vx|, |vy| either; on the
linear plant (g theta) they still move by at most g theta^2 / (2 w_max) while leveling, the
room the closest-approach plans' viability rows keep (:mod:`controllers.catch.linear.program`).
"""

from __future__ import annotations

import numpy as np

from ballcatch_env import BallCatchConfig

__all__ = ["leveling_input"]


def leveling_input(config: BallCatchConfig, x: np.ndarray) -> np.ndarray:
    """Physical input [f, w_theta, w_phi] (3,) that cuts thrust and levels the attitude from ``x`` (8,)."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (8,):
        raise ValueError(f"x must have shape (8,), got {x.shape}")
    rates = np.clip(-x[6:8] / config.dt, -config.body_rate_max, config.body_rate_max)
    return np.array([max(config.thrust_min, 0.0), *rates])
