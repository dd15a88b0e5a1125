"""Gilbert and Tan's iteration for the maximal output admissible set (the numerics).

The public entry point, with input checks and the cache, is
:func:`controllers.sets.maximal_admissible_set`.
"""

from __future__ import annotations

import logging

import numpy as np

from .lp import NORM_EPS, irredundant_mask, lp_max
from .polytope import Polytope

__all__ = ["MaximalAdmissibleSetError", "maximal_admissible_set_uncached"]

logger = logging.getLogger("controllers.sets")


class MaximalAdmissibleSetError(RuntimeError):
    """The Gilbert-Tan iteration did not converge within max_iter steps."""


def maximal_admissible_set_uncached(A_K: np.ndarray, F: np.ndarray, g: np.ndarray, max_iter: int, tol: float,
                                    raise_on_failure: bool, max_lps: int | None = None,
                                    ) -> tuple[Polytope | None, int]:
    """Gilbert and Tan's iteration on validated inputs (see ``sets.maximal_admissible_set``).

    With ``max_lps``, gives up with ``(None, -2)`` once the iteration would need more LPs.
    """
    n = A_K.shape[0]
    norms = np.linalg.norm(F, axis=1)
    zero = norms <= NORM_EPS
    if np.any(g[zero] < -tol):
        logger.info("maximal_admissible_set: a zero row with negative bound: the set is empty")
        return Polytope(np.zeros((1, n)), -np.ones(1)), 0
    F, g = F[~zero] / norms[~zero, None], g[~zero] / norms[~zero]
    if len(g) == 0:
        return Polytope(np.zeros((0, n)), np.zeros(0)), 0

    H_rows, h_rows = [F], [g]
    H, h = F.copy(), g.copy()
    if lp_max(np.zeros(n), H, h)[0] == "infeasible":
        logger.info("maximal_admissible_set: the constraints at t = 0 are infeasible")
        return Polytope(np.zeros((1, n)), -np.ones(1)), 0

    # Once a row is implied at some step it is implied at every later one:
    # max over P_k of F_i A^(k+1) x <= max over A P_k (a subset of P_(k-1)) of F_i A^k y.
    # So only the rows not yet implied need LPs.
    pending = np.ones(len(g), dtype=bool)
    witnesses: list[np.ndarray | None] = [None] * len(g)  # rows of step 0 have none
    n_lps = 0
    M = A_K.copy()
    k_star = -1
    for k in range(max_iter + 1):
        C = F @ M  # the rows at step k + 1
        new_rows, new_rhs = [], []
        for i in np.flatnonzero(pending):
            c = C[i]
            cn = np.linalg.norm(c)
            if cn <= NORM_EPS:
                if g[i] < -tol:  # 0 <= g_i < 0: nothing satisfies it
                    new_rows.append(c)
                    new_rhs.append(g[i])
                    witnesses.append(None)
                else:
                    pending[i] = False
                continue
            if max_lps is not None and n_lps >= max_lps:
                logger.debug("maximal_admissible_set: gave up after %d LPs (k = %d)", n_lps, k)
                return None, -2
            status, val, x = lp_max(c, H, h)
            n_lps += 1
            if status == "infeasible":
                raise RuntimeError("maximal_admissible_set: P_k became infeasible (numerical trouble)")
            if val > g[i] + tol:
                new_rows.append(c / cn)
                new_rhs.append(g[i] / cn)
                witnesses.append(x)  # in P_k, violating the new row (None if unbounded)
            else:
                pending[i] = False
        if not new_rows:
            k_star = k
            break
        H_rows.append(np.array(new_rows))
        h_rows.append(np.array(new_rhs))
        H, h = np.vstack(H_rows), np.concatenate(h_rows)
        M = M @ A_K
    if k_star < 0:
        msg = (f"maximal_admissible_set did not converge within max_iter={max_iter} steps "
               f"({h.size} rows); is A_K stable and the set bounded?")
        if raise_on_failure:
            raise MaximalAdmissibleSetError(msg)
        logger.warning(msg)
    # Pruning: a row whose witness satisfies every other final row is irredundant
    # without an LP; the others get the usual LP test.
    needed = np.zeros(len(h), dtype=bool)
    slack_tol = 1e-9
    for j, w in enumerate(witnesses):
        if w is not None:
            viol = H @ w - h
            viol[j] = -np.inf
            needed[j] = bool(np.all(viol <= slack_tol))
    keep = irredundant_mask(H, h, max(tol, 1e-12), needed=needed)
    pruned = Polytope(H[keep], h[keep])
    logger.debug("maximal_admissible_set: k*=%d, %d rows -> %d after pruning (%d without LP), "
                 "%d LPs before pruning", k_star, len(h), pruned.n_constraints, int(needed.sum()), n_lps)
    return pruned, k_star
