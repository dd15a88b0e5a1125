"""The LPs under the polytope operations: one LP with HiGHS' fallbacks, and redundancy removal."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import linprog

__all__ = ["NORM_EPS", "irredundant_mask", "lp_max"]

NORM_EPS = 1e-12  # rows with a smaller norm count as zero rows


def lp_max(c: np.ndarray, A_ub: np.ndarray, b_ub: np.ndarray,
            A_eq: np.ndarray | None = None, b_eq: np.ndarray | None = None,
            bounds: Any = (None, None)) -> tuple[str, float, np.ndarray | None]:
    """max c'x s.t. A_ub x <= b_ub (and A_eq x = b_eq); free variables by default.

    Returns (status, value, x) with status one of "optimal", "infeasible", "unbounded".
    """
    c = np.asarray(c, dtype=np.float64)
    if A_ub.shape[0] == 0:
        A_ub, b_ub = None, None
    res = linprog(-c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status == 2 and "unbounded" in str(res.message).lower():
        # HiGHS' presolve may not tell infeasible from unbounded; solve without it.
        res = linprog(-c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs",
                      options={"presolve": False})
    if res.status == 4:
        # Numerical difficulties: HiGHS' dual simplex can end "Unknown" on degenerate
        # LPs (e.g. remove_redundant on rows with scaled duplicates); its IPM solves them.
        res = linprog(-c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs-ipm")
    if res.status == 0:
        return "optimal", float(-res.fun), np.asarray(res.x)
    if res.status == 2:
        return "infeasible", -np.inf, None
    if res.status == 3:
        return "unbounded", np.inf, None
    raise RuntimeError(f"linprog (highs) failed: status {res.status}, {res.message}")


def irredundant_mask(H: np.ndarray, h: np.ndarray, tol: float,
                      needed: np.ndarray | None = None) -> np.ndarray:
    """Mask of the rows to keep so that {H x <= h} is unchanged and no kept row is redundant.

    Rows flagged in ``needed`` are known to be irredundant (e.g. from a witness point)
    and get no LP. Each other row is dropped when the LP max H_i x over the rows still
    kept stays within ``tol`` of h_i (rows should be unit-norm, so tol is a distance);
    loosest rows are tried first.
    """
    keep = np.ones(len(h), dtype=bool)
    needed = np.zeros(len(h), dtype=bool) if needed is None else np.asarray(needed, dtype=bool)
    for i in np.argsort(-h):
        if needed[i]:
            continue
        keep[i] = False
        # Cap the objective row itself so the LP stays bounded.
        A = np.vstack([H[keep], H[i]])
        b = np.concatenate([h[keep], [h[i] + 1.0]])
        status, val, _ = lp_max(H[i], A, b)
        if status == "infeasible" or val > h[i] + tol:  # infeasible: numerically empty, keep
            keep[i] = True
    return keep
