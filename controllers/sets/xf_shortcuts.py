"""Cheap answers about the LQR loop's X_f without computing it in full (for the MPC).

* :func:`terminal_set_is_flat` -- a proof by one LP that X_f has no interior (the
  physical preset's 0 <= f), so ``terminal="auto"`` needs no X_f.
* :func:`terminal_set_within` -- X_f if it is cheap (cached or few LPs), else None,
  so the LQR shortcut's X_f can be deferred where it is expensive (a slow loop).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ballcatch_env.checks import is_integer

from .lp import NORM_EPS, lp_max
from .mpc_sets import TerminalSet, admissible_constraints, budgeted_terminal_set, check_model, gain_matrix

__all__ = ["terminal_set_is_flat", "terminal_set_within"]


def terminal_set_is_flat(model: Any, K: Any, max_steps: int = 512, tol: float = 1e-9) -> bool:
    """Whether X_f provably has no interior, shown without computing X_f.

    X_f lies in the cone {x : F_i A_K^t x <= 0, t >= 0} of the admissible rows whose
    bound is 0 (the origin on their boundary, as the thrust bound 0 <= f of the
    physical preset). One LP finds the largest ball in that cone (rows t = 0..T) within
    the unit box, for T = 8, 16, ... up to ``max_steps``; a radius <= ``tol`` proves X_f
    flat. ``False`` means "not shown": X_f may or may not have an interior.

    Parameters
    ----------
    model : LinearModel
    K : array_like (3, 8) or an LQRController
    max_steps : int
        Largest T tried.
    tol : float
        Radius (in the unit box) below which the cone counts as flat.
    """
    check_model(model)
    K = gain_matrix(model, K)
    A_K = np.asarray(model.A) + np.asarray(model.B) @ K
    F, g = admissible_constraints(model, K)
    norms = np.linalg.norm(F, axis=1)
    zero = (norms > NORM_EPS) & (np.abs(g) <= tol * norms)
    if not zero.any():
        return False
    n = A_K.shape[0]
    C, M = F[zero] / norms[zero, None], np.eye(n)
    box = np.hstack([np.vstack([np.eye(n), -np.eye(n)]), np.ones((2 * n, 1))])
    radius = np.zeros(n + 1)
    radius[-1] = 1.0
    rows, T = [], 8
    for t in range(max_steps + 1):
        rows.append(C @ M)
        M = M @ A_K
        if t == min(T, max_steps):
            R = np.vstack(rows)
            rn = np.linalg.norm(R, axis=1)
            R = R[rn > NORM_EPS] / rn[rn > NORM_EPS, None]
            A_ub = np.vstack([np.hstack([R, np.ones((len(R), 1))]), box])
            status, val, _ = lp_max(radius, A_ub, np.concatenate([np.zeros(len(R)), np.ones(2 * n)]))
            if status == "optimal" and val <= tol:
                return True
            T *= 2
    return False


def terminal_set_within(model: Any, K: Any, max_lps: int, max_iter: int = 500,
                        tol: float = 1e-9) -> TerminalSet | None:
    """:func:`terminal_set` if it is cached or needs at most ``max_lps`` LPs, else None.

    The same set as :func:`terminal_set` with these arguments (and cached as such);
    None costs at most ``max_lps`` LPs, so a caller can defer an expensive X_f.
    """
    if not is_integer(max_lps) or max_lps < 0:
        raise ValueError(f"max_lps must be a non-negative int, got {max_lps!r}")
    return budgeted_terminal_set(model, K, max_iter, tol, int(max_lps))
