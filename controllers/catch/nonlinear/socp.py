"""A small builder of sparse Clarabel programs whose data change between solves.

Constraints are written in Clarabel's form A x + s = b, s in K, row block by row block
(``ZeroConeT`` for equalities, ``NonnegativeConeT`` for A x <= b, one ``SecondOrderConeT``
per cone block [s_0; s_1..] with s_0 >= |s_1..|). Some matrix entries and right-hand-side
rows are marked updatable; :meth:`SparseProgram.solve` writes new values into them and
calls ``DefaultSolver.update``, so the KKT pattern is built once.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["ProgramBuilder", "SparseProgram", "SolveResult"]


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one solve: ``x`` is None unless ``ok``."""

    x: np.ndarray | None
    ok: bool
    infeasible: bool
    status: str
    iterations: int
    solve_time: float


class ProgramBuilder:
    """Collects variables, row blocks with their cones, and marked updatable entries."""

    def __init__(self) -> None:
        self.n_var = 0
        self._rows: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._vals: list[np.ndarray] = []
        self._b: list[np.ndarray] = []
        self._cones: list[tuple[str, int]] = []
        self.n_rows = 0
        self._marks: dict[str, list[int]] = {}
        self._n_entries = 0

    def var(self, size: int) -> np.ndarray:
        """Indices of ``size`` new variables."""
        idx = np.arange(self.n_var, self.n_var + size)
        self.n_var += size
        return idx

    def block(self, kind: str, n_rows: int, terms: list[tuple], b: np.ndarray | float = 0.0) -> slice:
        """Add ``n_rows`` rows sum_i M_i x[idx_i] (+ s) = b in cone ``kind`` ("zero", "nonneg", "soc").

        ``terms`` holds (idx, M) or (idx, M, mark) with M of shape (n_rows, len(idx)); a
        term's entries (all of them, zeros included, row-major) become updatable under
        the name ``mark``; unmarked terms keep their nonzeros only.
        """
        r0 = self.n_rows
        for term in terms:
            idx, m = term[0], np.asarray(term[1], dtype=float).reshape(n_rows, len(term[0]))
            marked = len(term) > 2
            rr, cc = np.indices(m.shape).reshape(2, -1) if marked else np.nonzero(m)
            self._rows.append(r0 + rr)
            self._cols.append(np.asarray(idx)[cc])
            self._vals.append(m[rr, cc])
            if marked:
                self._marks.setdefault(term[2], []).extend(
                    range(self._n_entries, self._n_entries + len(rr)))
            self._n_entries += len(rr)
        self._b.append(np.broadcast_to(np.asarray(b, dtype=float), (n_rows,)).copy())
        if kind == "soc" or not self._cones or self._cones[-1][0] != kind:
            self._cones.append((kind, n_rows))
        else:
            self._cones[-1] = (kind, self._cones[-1][1] + n_rows)
        self.n_rows += n_rows
        return slice(r0, r0 + n_rows)

    def build(self, q: np.ndarray, P_diag: np.ndarray | None = None, **settings) -> SparseProgram:
        """A :class:`SparseProgram` with cost 1/2 x' diag(P_diag) x + q' x."""
        return SparseProgram(self, q, P_diag, settings)

    def assembled(self) -> tuple[sp.csc_matrix, np.ndarray, dict[str, np.ndarray], list]:
        rows = np.concatenate(self._rows)
        cols = np.concatenate(self._cols)
        vals = np.concatenate(self._vals)
        order = np.lexsort((rows, cols))
        if len(order) > 1:
            dup = (np.diff(rows[order]) == 0) & (np.diff(cols[order]) == 0)
            if dup.any():
                raise ValueError("duplicate matrix entries in a program")
        pos = np.empty_like(order)
        pos[order] = np.arange(len(order))
        indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=self.n_var))])
        A = sp.csc_matrix((vals[order], rows[order], indptr), shape=(self.n_rows, self.n_var))
        marks = {k: pos[np.array(v)] for k, v in self._marks.items()}
        return A, np.concatenate(self._b), marks, self._cones


class SparseProgram:
    """A built Clarabel solver with updatable right-hand side and marked matrix entries."""

    def __init__(self, builder: ProgramBuilder, q: np.ndarray, P_diag: np.ndarray | None,
                 settings: dict) -> None:
        import clarabel

        self.A, self.b, self.marks, cones = builder.assembled()
        n = builder.n_var
        P = sp.diags(P_diag if P_diag is not None else np.zeros(n), format="csc")
        make = {"zero": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT,
                "soc": clarabel.SecondOrderConeT}
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.presolve_enable = False  # keeps every row, so b can be updated in place
        for key, value in settings.items():
            setattr(s, key, value)
        self.q = np.asarray(q, dtype=float).copy()
        self.solver = clarabel.DefaultSolver(P, self.q, self.A, self.b,
                                             [make[k](m) for k, m in cones], s)
        S = clarabel.SolverStatus
        self._ok = (S.Solved, S.AlmostSolved)
        self._infeasible = (S.PrimalInfeasible, S.AlmostPrimalInfeasible)

    def set_entries(self, mark: str, values: np.ndarray) -> None:
        """Write ``values`` into the matrix entries marked ``mark`` (in the order marked)."""
        self.A.data[self.marks[mark]] = values

    def solve(self, q: np.ndarray | None = None) -> SolveResult:
        """Solve with the current ``b``, matrix data and (optionally) a new linear cost."""
        if q is not None:
            self.q[:] = q
        self.solver.update(A=self.A.data, b=self.b, q=self.q)
        t0 = time.perf_counter()
        r = self.solver.solve()
        elapsed = time.perf_counter() - t0
        ok = r.status in self._ok
        return SolveResult(x=np.array(r.x) if ok else None, ok=ok,
                           infeasible=r.status in self._infeasible, status=str(r.status),
                           iterations=int(r.iterations), solve_time=elapsed)
