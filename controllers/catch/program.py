"""The catch program on the linear model: one SOCP per catch step k and segment fraction s.

A catch within step k means that some point of the step's straight segment p(k-1) -> p(k)
comes within the catch radius (the env's continuous test). For a fixed fraction s of that
segment the point

    q = p(k-1) + s (p(k) - p(k-1)) = p(k-1) + s dt v(k-1)

is affine in the states, so "a catch at (k, s)" is convex: linear dynamics, box
constraints and one second-order cone |q| <= r. States are variables (sparse, banded
KKT system; Clarabel solves it in well under a millisecond at k = 30):

    z = [x(0), x(1), ..., x(k), u(0), ..., u(k-1), t]
    x(0) = x0,  x(j+1) = A x(j) + B u(j)            (zero cone; x0 enters b only)
    u_min <= u(j) <= u_max,  state box on x(1..k)   (nonnegative cone)
    0 <= t <= t_cap                                 (t_cap: 0 "catch", large "closest")
    |q| <= r_plan + t                               (second-order cone)
    |v(k-1)| <= catch_speed_max                     (second-order cone, if set)

In ``"closest"`` mode the slack t measures how far the best plan stays outside the radius
(t = 0: a catch); in ``"catch"`` mode t is pinned to 0 and infeasibility means no catch at
(k, s). Only b changes with x0 and the mode, so each program is built once and then
updated (``DefaultSolver.update(b=...)``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ballcatch_env import LinearModel

from .types import RULE_SETS

__all__ = ["CatchCost", "CatchProgram", "ProgramResult", "RADIUS_MARGIN", "check_rules", "state_bounds"]

#: The plan aims at radius r - RADIUS_MARGIN, so that solver round-off (~1e-8) never turns a
#: planned catch into a miss by the env's exact test; bounds the env treats as strict get
#: the same margin.
RADIUS_MARGIN = 2e-6
_T_CAP_CLOSEST = 1e3  # "no cap" for the slack t in closest mode (m); far beyond any distance


def check_rules(rules: str) -> str:
    """Return ``rules`` if it names a rule set of :data:`RULE_SETS`; else ValueError."""
    if not isinstance(rules, str) or rules not in RULE_SETS:
        raise ValueError(f"rules must be one of {RULE_SETS}, got {rules!r}")
    return rules


def state_bounds(model: LinearModel, rules: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bounds on x(1..k-1) and on the catch step's x(k) under ``rules``.

    The env's failure bounds (|p_i| <= position_limit, |v_i| <= velocity_limit, |angle| <=
    angle_limit) hold on x(1..k-1): a state past them ends the episode first. On x(k) they
    do not (a hit in the same step wins). ``"eq15"`` adds the paper's state box (the
    model's x_min/x_max) on x(1..k), the catch step included, since the env counts a
    violation there too. Returns (lo, hi, lo_k, hi_k), each (8,), +-inf where unbounded.
    """
    c = model.config
    if c is None:
        raise ValueError("the model carries no config (build it with ballcatch_env.linear_model)")
    check_rules(rules)
    m = RADIUS_MARGIN
    fail = np.array([c.position_limit] * 3 + [c.velocity_limit] * 3 + [c.angle_limit] * 2) - m
    lo, hi = -fail, fail.copy()
    lo_k, hi_k = np.full(8, -np.inf), np.full(8, np.inf)
    if rules == "eq15":
        lo, hi = np.maximum(lo, model.x_min), np.minimum(hi, model.x_max)
        lo_k, hi_k = model.x_min.copy(), model.x_max.copy()
    return lo, hi, lo_k, hi_k


@dataclass(frozen=True)
class CatchCost:
    """Objective of a catch plan among the catching ones (the intercept controller's).

    ``speed_weight`` |v(k-1)|^2 (the relative speed at contact, what the env reports) plus
    ``input_weight`` times the squared normalized inputs (u / action_scale), which makes
    the optimum unique. ``distance_weight`` prices the slack t in ``"closest"`` mode.
    """

    speed_weight: float = 1.0
    input_weight: float = 1e-3
    distance_weight: float = 1e3

    def __post_init__(self) -> None:
        for name in ("speed_weight", "input_weight", "distance_weight"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")


@dataclass(frozen=True)
class ProgramResult:
    """Outcome of one catch program solve.

    ``ok``: solved; ``infeasible``: proved (or nearly) infeasible; neither: the solver failed.
    ``t`` is the slack (distance beyond the plan radius), ``U`` (k, 3) the physical inputs,
    ``X`` (k + 1, 8) the predicted states x(0..k) and ``objective`` the cost, where ``ok``.
    """

    ok: bool
    infeasible: bool
    status: str
    t: float
    U: np.ndarray | None
    X: np.ndarray | None
    iterations: int
    solve_time: float
    objective: float = np.inf


class CatchProgram:
    """The catch SOCP for catch step ``k`` at segment fraction ``s``; see the module docstring.

    Parameters
    ----------
    model : LinearModel
        The model (``env.unwrapped.model``); its config gives the radius, failure bounds and
        ``catch_speed_max``.
    k : int
        Catch step (>= 1): the catch happens within step k, on the segment x(k-1) -> x(k).
    s : float
        Fraction of that segment in [0, 1].
    rules : {"eq15", "free"}
        State constraints on the way (:func:`state_bounds`).
    cost : CatchCost, optional
        None: the feasibility program (objective t alone, what the ceiling solves).
    """

    def __init__(self, model: LinearModel, k: int, s: float, rules: str = "eq15",
                 cost: CatchCost | None = None) -> None:
        import clarabel

        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"catch step k must be an integer >= 1, got {k!r}")
        if not 0.0 <= s <= 1.0:
            raise ValueError(f"segment fraction s must lie in [0, 1], got {s!r}")
        self.model, self.k, self.s, self.rules, self.cost = model, int(k), float(s), rules, cost
        self.n_x, self.n_u = 8 * (self.k + 1), 3 * self.k
        self.n_var = self.n_x + self.n_u + 1
        A, b, cones, self._i_cap = self._constraints(clarabel)
        self._b = b
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False  # keep every row, so that b can be updated in place
        settings.tol_feas = 1e-9
        # Refinement halves the solve time when off; every plan is checked by a rollout
        # of the env's own step (controllers.catch.linear.rollout) before it counts.
        settings.iterative_refinement_enable = False
        settings.max_iter = 100
        P, q = self._objective()
        self.solver = clarabel.DefaultSolver(P, q, A, b, cones, settings)
        S = clarabel.SolverStatus
        self._ok = (S.Solved, S.AlmostSolved)
        self._infeasible = (S.PrimalInfeasible, S.AlmostPrimalInfeasible)

    # ---------------------------------------------------------------- assembly
    def _ix(self, j: int) -> slice:
        return slice(8 * j, 8 * j + 8)

    def _iu(self, j: int) -> slice:
        return slice(self.n_x + 3 * j, self.n_x + 3 * j + 3)

    def _constraints(self, clarabel) -> tuple[sp.csc_matrix, np.ndarray, list, int]:
        model, k, nv = self.model, self.k, self.n_var
        it = nv - 1
        eq = sp.lil_matrix((8 * (k + 1), nv))
        eq[0:8, self._ix(0)] = np.eye(8)
        for j in range(k):
            r = slice(8 * (j + 1), 8 * (j + 2))
            eq[r, self._ix(j + 1)] = np.eye(8)
            eq[r, self._ix(j)] = -model.A
            eq[r, self._iu(j)] = -model.B
        rows, rhs = [], []  # nonnegative cone: row z <= rhs, one variable per row

        def bound(index: int, sign: float, value: float) -> None:
            if np.isfinite(value):
                rows.append((index, sign))
                rhs.append(sign * value)

        for j in range(k):
            for i in range(3):
                bound(self._iu(j).start + i, 1.0, model.u_max[i])
                bound(self._iu(j).start + i, -1.0, model.u_min[i])
        lo, hi, lo_k, hi_k = state_bounds(model, self.rules)
        for j in range(1, k + 1):
            low, high = (lo_k, hi_k) if j == k else (lo, hi)
            for i in range(8):
                bound(8 * j + i, 1.0, high[i])
                bound(8 * j + i, -1.0, low[i])
        bound(it, -1.0, 0.0)
        i_cap = 8 * (k + 1) + len(rows)
        rows.append((it, 1.0))
        rhs.append(0.0)
        nn = sp.csc_matrix((np.array([sg for _, sg in rows]), ([r for r in range(len(rows))],
                                                               [ix for ix, _ in rows])),
                           shape=(len(rows), nv))
        socs = [self._catch_cone(it)]
        c = model.config
        if c.catch_speed_max is not None:
            socs.append(self._speed_cone(c.catch_speed_max))
        A = sp.vstack([eq.tocsc(), nn] + [m for m, _ in socs]).tocsc()
        b = np.concatenate([np.zeros(8 * (k + 1)), np.array(rhs)] + [v for _, v in socs])
        cones = [clarabel.ZeroConeT(8 * (k + 1)), clarabel.NonnegativeConeT(len(rows))]
        cones += [clarabel.SecondOrderConeT(4) for _ in socs]
        return A, b, cones, i_cap

    def _catch_cone(self, it: int) -> tuple[sp.csc_matrix, np.ndarray]:
        """(r_plan + t, q) in the cone, as b - A z: q = p(k-1) + s dt v(k-1)."""
        m = sp.lil_matrix((4, self.n_var))
        m[0, it] = -1.0
        base = 8 * (self.k - 1)
        for i in range(3):
            m[1 + i, base + i] = -1.0
            m[1 + i, base + 3 + i] = -self.s * self.model.dt
        r_plan = self.model.config.catch_radius - RADIUS_MARGIN
        return m.tocsc(), np.array([r_plan, 0.0, 0.0, 0.0])

    def _speed_cone(self, speed_max: float) -> tuple[sp.csc_matrix, np.ndarray]:
        """|v(k-1)| <= catch_speed_max: the env reports the speed at the step's start."""
        m = sp.lil_matrix((4, self.n_var))
        base = 8 * (self.k - 1) + 3
        for i in range(3):
            m[1 + i, base + i] = -1.0
        return m.tocsc(), np.array([speed_max - RADIUS_MARGIN, 0.0, 0.0, 0.0])

    def _objective(self) -> tuple[sp.csc_matrix, np.ndarray]:
        q = np.zeros(self.n_var)
        diag = np.zeros(self.n_var)
        if self.cost is None:
            q[-1] = 1.0
        else:
            q[-1] = self.cost.distance_weight
            v = 8 * (self.k - 1) + 3
            diag[v:v + 3] = 2.0 * self.cost.speed_weight
            scale = np.tile(self.model.action_scale, self.k)
            diag[self.n_x:self.n_x + self.n_u] = 2.0 * self.cost.input_weight / scale ** 2
        return sp.diags(diag).tocsc(), q

    # ---------------------------------------------------------------- solving
    def solve(self, x0: np.ndarray, mode: str = "closest") -> ProgramResult:
        """Solve from ``x0`` (8,): ``mode="catch"`` (t = 0) or ``"closest"`` (t free)."""
        if mode not in ("catch", "closest"):
            raise ValueError(f"mode must be 'catch' or 'closest', got {mode!r}")
        self._b[0:8] = x0
        self._b[self._i_cap] = 0.0 if mode == "catch" else _T_CAP_CLOSEST
        self.solver.update(b=self._b)
        t0 = time.perf_counter()
        r = self.solver.solve()
        elapsed = time.perf_counter() - t0
        ok = r.status in self._ok
        if not ok:
            return ProgramResult(False, r.status in self._infeasible, str(r.status), np.inf, None, None,
                                 int(r.iterations), elapsed)
        z = np.asarray(r.x)
        X = z[:self.n_x].reshape(self.k + 1, 8)
        U = np.clip(z[self.n_x:self.n_x + self.n_u].reshape(self.k, 3), self.model.u_min, self.model.u_max)
        return ProgramResult(True, False, str(r.status), max(0.0, float(z[-1])), U, X,
                             int(r.iterations), elapsed, float(r.obj_val))
