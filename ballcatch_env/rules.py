"""The task's rules, written once: the start state (and, per step, catch, cost, failure, reward).

Every user of a rule calls it from here: the single env, the vector env, its compiled
kernel, the benchmarks and the figures.
"""

from __future__ import annotations

import numpy as np

__all__ = ["start_state"]


def start_state(p_z0: float | np.ndarray, p_x0: float | np.ndarray, v_bz: float | np.ndarray,
                p_y0: float | np.ndarray = 0.0) -> np.ndarray:
    """The relative state of a quadrotor at rest and level, the ball thrown up at ``v_bz``.

    x0 = [p_x0, p_y0, p_z0, 0, 0, -v_bz, 0, 0]: the quadrotor is still, so the relative
    vertical speed is minus the ball's upward speed.

    Parameters
    ----------
    p_z0, p_x0, p_y0 : float or array
        Initial relative position components in m (broadcast together).
    v_bz : float or array
        The ball's absolute initial vertical speed in m/s, up positive.

    Returns
    -------
    ndarray, shape (..., 8), float64
    """
    pz, px, vb, py = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                           for v in (p_z0, p_x0, v_bz, p_y0)))
    x0 = np.zeros(pz.shape + (8,))
    x0[..., 0], x0[..., 1], x0[..., 2], x0[..., 5] = px, py, pz, -vb
    return x0
