"""QP backends for the condensed MPC problem: Clarabel (default) and DAQP (optional).

Each backend is set up once from a :class:`CondensedQP`; ``solve(x0)`` only updates
the x0-dependent vectors (linear cost and constraint right-hand side).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ballcatch_env import Option

from .condensed import CondensedQP

__all__ = ["QPResult", "ClarabelQP", "DaqpQP", "make_backend", "Backend", "BACKENDS"]


class Backend(Option):
    """The QP solver of the MPC: ``CLARABEL`` (interior point, the default) or ``DAQP`` (active set)."""

    CLARABEL = "clarabel"
    DAQP = "daqp"


BACKENDS = Backend.values()


@dataclass(frozen=True)
class QPResult:
    """Outcome of one QP solve.

    ``ok``: an optimal solution was found; ``infeasible``: the solver proved (or
    nearly proved) primal infeasibility; otherwise it failed for another reason.
    """

    z: np.ndarray | None
    status: str
    iterations: int
    solve_time: float
    ok: bool
    infeasible: bool


class ClarabelQP:
    """Clarabel interior-point backend, built once, updated per solve.

    Tolerances are tightened well below Clarabel's defaults: near the target the
    f >= 0 bound is weakly active and the QP degenerate, where the default 1e-8
    gaps leave u(0) off by more than 1e-4. The solver stops at an absolute duality gap
    of ``tol``, whatever the size of the objective (``tol_gap_rel`` is out of reach by
    default): the objective is large (1e3-1e5, more with slack penalties) and nearly
    flat along some input directions, so even a 1e-11 relative gap leaves u(0) up to
    ~5e-4 off.
    """

    name = "clarabel"

    def __init__(self, qp: CondensedQP, tol: float = 1e-11, max_iter: int = 200,
                 tol_gap_rel: float = 1e-16) -> None:
        import clarabel

        self._clarabel = clarabel
        self.qp = qp
        nv = qp.n_var
        eye = np.eye(nv)
        hi = np.flatnonzero(np.isfinite(qp.ub))
        lo = np.flatnonzero(np.isfinite(qp.lb))
        A = np.vstack([qp.G, eye[hi], -eye[lo]])
        self._b_bounds = np.concatenate([qp.ub[hi], -qp.lb[lo]])
        self._n_rows = qp.G.shape[0]
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.presolve_enable = False  # keeps every row, so b can be updated in place
        s.tol_gap_abs = tol
        s.tol_gap_rel = tol_gap_rel
        s.tol_feas = tol
        s.tol_ktratio = 1e-9
        s.max_iter = max_iter
        self._b = np.concatenate([qp.b0, self._b_bounds])
        self.solver = clarabel.DefaultSolver(
            sp.triu(sp.csc_matrix(qp.H)).tocsc(), qp.q(np.zeros(qp.F.shape[1])),
            sp.csc_matrix(A), self._b, [clarabel.NonnegativeConeT(A.shape[0])], s)
        S = clarabel.SolverStatus
        self._ok = (S.Solved, S.AlmostSolved)
        self._infeasible = (S.PrimalInfeasible, S.AlmostPrimalInfeasible)

    def solve_vectors(self, q: np.ndarray, b: np.ndarray) -> QPResult:
        """Solve with linear cost ``q`` and right-hand side ``b`` of the G rows."""
        self._b[: self._n_rows] = b
        self.solver.update(q=q, b=self._b)
        t0 = time.perf_counter()
        r = self.solver.solve()
        elapsed = time.perf_counter() - t0
        ok = r.status in self._ok
        return QPResult(z=np.array(r.x) if ok else None, status=str(r.status),
                        iterations=int(r.iterations), solve_time=elapsed, ok=ok,
                        infeasible=r.status in self._infeasible)

    def solve(self, x0: np.ndarray) -> QPResult:
        return self.solve_vectors(self.qp.q(x0), self.qp.b(x0))


class DaqpQP:
    """DAQP dense dual active-set backend (``pip install daqp``), warm-started.

    Each solve starts from the previous solution (``primal_start``), so consecutive MPC
    steps start from the previous active set. ``daqp.Model.update`` is not used: with
    updated bounds it returned wrong optima and infeasible points on this QP (DAQP
    0.11), which the stateless call with a primal start does not. A reported optimum is
    accepted only if it is primal feasible.
    """

    name = "daqp"
    feasibility_tol = 1e-7

    def __init__(self, qp: CondensedQP) -> None:
        try:
            import daqp
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError("the 'daqp' backend needs the daqp package: pip install 'ballcatch[fast]'") \
                from exc
        self._daqp = daqp
        self.qp = qp
        big = 1e30  # DAQP takes large finite numbers for missing bounds
        self._n_bounds = qp.n_var
        self._bu = np.concatenate([np.minimum(qp.ub, big), qp.b0])
        self._bl = np.concatenate([np.maximum(qp.lb, -big), np.full(qp.G.shape[0], -big)])
        self._A = np.ascontiguousarray(qp.G)
        self._H = np.ascontiguousarray(qp.H)
        self._start: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the warm start."""
        self._start = None

    def solve_vectors(self, q: np.ndarray, b: np.ndarray) -> QPResult:
        self._bu[self._n_bounds:] = b
        kwargs = {} if self._start is None else {"primal_start": self._start}
        t0 = time.perf_counter()
        z, _, flag, info = self._daqp.solve(self._H, q, self._A, self._bu, self._bl, **kwargs)
        elapsed = time.perf_counter() - t0
        iterations = int(info.get("iterations", 0)) if isinstance(info, dict) else 0
        if flag < 1:
            return QPResult(None, f"daqp exitflag {flag}", iterations, elapsed, False, flag == -1)
        z = np.array(z)
        violation = max(float(np.max(self._A @ z - b, initial=0.0)),
                        float(np.max(z - self.qp.ub)), float(np.max(self.qp.lb - z)))
        if violation > self.feasibility_tol * (1.0 + float(np.max(np.abs(b), initial=0.0))):
            return QPResult(None, f"daqp exitflag {flag}, infeasible point (violation {violation:.2e})",
                            iterations, elapsed, False, True)
        self._start = z
        return QPResult(z, f"daqp exitflag {flag}", iterations, elapsed, True, False)

    def solve(self, x0: np.ndarray) -> QPResult:
        return self.solve_vectors(self.qp.q(x0), self.qp.b(x0))


def make_backend(name: str, qp: CondensedQP) -> ClarabelQP | DaqpQP:
    """Backend ``name`` ("clarabel" or "daqp") set up for ``qp``."""
    if Backend.parse(name, "solver") is Backend.CLARABEL:
        return ClarabelQP(qp)
    return DaqpQP(qp)
