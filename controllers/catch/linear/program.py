"""The catch program on the linear model: one SOCP per catch step k and segment fraction s.

A catch within step k means that some point of the step's straight segment p(k-1) -> p(k)
comes within the catch radius (the env's continuous test). For a fixed fraction s of that
segment the point

    q = p(k-1) + s (p(k) - p(k-1)) = p(k-1) + s dt v(k-1)

is affine in the states, so "a catch at (k, s)" is convex: linear dynamics, box
constraints and one second-order cone |q| <= r. States are variables (sparse, banded
KKT system; Clarabel solves it in well under a millisecond at k = 30):

    z = [x(0), x(1), ..., x(k), u(0), ..., u(k-1), t (, e)]
    x(0) = x0,  x(j+1) = A x(j) + B u(j)            (zero cone; x0 enters b only)
    u_min <= u(j) <= u_max,  state box on x(1..k)   (nonnegative cone)
    0 <= t <= t_cap                                 (t_cap: 0 "catch", large "closest")
    |q| <= r_plan + t                               (second-order cone)
    |v(k-1)| <= catch_speed_max (+ e)               (second-order cone, if set)

The speed cap is hard in ``"catch"`` mode. A planner's program (one with a cost) softens it
in ``"closest"`` mode by the excess e >= 0, priced like the distance slack: once the relative
speed is above the cap, a capped plan would be infeasible at every catch step the speed
cannot be brought down by, and the planner would have no plan at all; the closest-approach
plan then keeps eq. 15 and approaches as slowly as it can, and its contact, if any, is no
catch by the env's rule. The ceiling's programs keep the cap hard (their test stays exact).

In ``"closest"`` mode the slack t measures how far the best plan stays outside the radius
(t = 0: a catch); in ``"catch"`` mode t is pinned to 0 and infeasibility means no catch at
(k, s). A planner's closest-approach plan (a program with a cost, rules ``"eq15"``) also
ends in a state from which eq. 15 can be kept afterwards: with c = g max(dt, tilt_max /
w_max) the set |v_x + c theta| <= v_max, |theta| <= tilt_max (and its twin |v_y - c phi|
<= v_max) is invariant under leveling at the full rate, so these rows at x(k) leave the
next plan a feasible continuation whatever its horizon; without them a plan
that misses could end at the tilt and speed bounds, where the next plan has no feasible
continuation. (These rows are off in ``"catch"`` mode and absent from the ceiling's
programs, whose test stays exact.) Only b changes with x0 and the mode, so each program is built once and then
updated (``DefaultSolver.update(b=...)``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ballcatch_env import LinearModel
from ballcatch_env.checks import is_integer, is_real

from ..types import RuleSet, Tightening

__all__ = ["CatchCost", "CatchProgram", "ProgramResult", "RADIUS_MARGIN", "check_rules", "state_bounds"]

#: The plan aims at radius r - RADIUS_MARGIN, so that solver round-off (~1e-8) never turns a
#: planned catch into a miss by the env's exact test; bounds the env treats as strict get
#: the same margin.
RADIUS_MARGIN = 2e-6
_T_CAP_CLOSEST = 1e3  # "no cap" for the slack t in closest mode (m); far beyond any distance
_OFF = 1e6  # right-hand side of a row switched off (m/s)
_NO_TIGHTENING = np.zeros(8)


def check_rules(rules: str) -> str:
    """Return ``rules`` if it names a rule set of :data:`RULE_SETS`; else ValueError."""
    RuleSet.parse(rules, "rules")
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
    ``stage_margin`` tightens the rows on x(j) by j times it (state bounds, and at the catch
    step the radius and speed cap), so that replanning one step later from a state off the
    prediction by the float32 rounding of observations and actions stays feasible.
    """

    speed_weight: float = 1.0
    input_weight: float = 1e-3
    distance_weight: float = 1e3
    stage_margin: float = 1e-5

    def __post_init__(self) -> None:
        for name in ("speed_weight", "input_weight", "distance_weight", "stage_margin"):
            v = getattr(self, name)
            if not is_real(v, numpy_scalars=False) or not np.isfinite(v) or v < 0:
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

        if not is_integer(k) or k < 1:
            raise ValueError(f"catch step k must be an integer >= 1, got {k!r}")
        if not 0.0 <= s <= 1.0:
            raise ValueError(f"segment fraction s must lie in [0, 1], got {s!r}")
        self.model, self.k, self.s, self.rules, self.cost = model, int(k), float(s), rules, cost
        self.n_x, self.n_u = 8 * (self.k + 1), 3 * self.k
        self.soft_cap = cost is not None and model.config.catch_speed_max is not None
        self._it = self.n_x + self.n_u  # the distance slack t; the speed excess e follows if soft
        self.n_var = self.n_x + self.n_u + 1 + int(self.soft_cap)
        self.viable = cost is not None and rules == "eq15"
        A, b, cones = self._constraints(clarabel)
        self._b = b
        self._b_base = b.copy()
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

    def _margin(self, j: int) -> float:
        """Tightening of the rows on x(j): grows with j, so the rest of a plan, replanned one
        step later from a slightly perturbed state (float32 observations), is still feasible
        under the looser margin its rows then get."""
        return 0.0 if self.cost is None else j * self.cost.stage_margin

    def _dynamics_rows(self) -> sp.csc_matrix:
        """x(0) = x0 and x(j+1) - A x(j) - B u(j) = 0 (zero cone; b = [x0, 0])."""
        eq = sp.lil_matrix((8 * (self.k + 1), self.n_var))
        eq[0:8, self._ix(0)] = np.eye(8)
        for j in range(self.k):
            r = slice(8 * (j + 1), 8 * (j + 2))
            eq[r, self._ix(j + 1)] = np.eye(8)
            eq[r, self._ix(j)] = -self.model.A
            eq[r, self._iu(j)] = -self.model.B
        return eq.tocsc()

    def _bound_rows(self) -> tuple[sp.csc_matrix, list[float]]:
        """Input box, state box, 0 <= t <= t_cap (and the viability rows): rows z <= rhs."""
        model, k = self.model, self.k
        index, sign, rhs, comp = [], [], [], []

        def bound(i: int, sg: float, value: float, component: int = -1) -> None:
            if np.isfinite(value):
                index.append(i)
                sign.append(sg)
                rhs.append(sg * value)
                comp.append(component)

        for j in range(k):
            for i in range(3):
                bound(self._iu(j).start + i, 1.0, model.u_max[i])
                bound(self._iu(j).start + i, -1.0, model.u_min[i])
        lo, hi, lo_k, hi_k = state_bounds(model, self.rules)
        for j in range(1, k + 1):
            low, high = (lo_k, hi_k) if j == k else (lo, hi)
            for i in range(8):
                bound(8 * j + i, 1.0, high[i] - self._margin(j), i)
                bound(8 * j + i, -1.0, low[i] + self._margin(j), i)
        comp_arr = np.array(comp)
        tight = np.isin(comp_arr, Tightening.COMPONENTS)
        self._i_tight, self._c_tight = 8 * (k + 1) + np.flatnonzero(tight), comp_arr[tight]
        bound(self._it, -1.0, 0.0)
        self._i_cap = 8 * (k + 1) + len(rhs)
        bound(self._it, 1.0, 0.0)
        if self.soft_cap:
            bound(self._it + 1, -1.0, 0.0)
            self._i_excess_cap = 8 * (k + 1) + len(rhs)
            bound(self._it + 1, 1.0, 0.0)
        rows = sp.csc_matrix((sign, (np.arange(len(sign)), index)), shape=(len(sign), self.n_var))
        if self.viable:
            self._i_viable = 8 * (k + 1) + len(rhs)
            rows = sp.vstack([rows, self._viability_rows()]).tocsc()
            rhs += [_OFF] * 4
        return rows, rhs

    def _constraints(self, clarabel) -> tuple[sp.csc_matrix, np.ndarray, list]:
        nn, rhs = self._bound_rows()
        socs = [self._catch_cone(self._it)]
        if self.model.config.catch_speed_max is not None:
            socs.append(self._speed_cone(self.model.config.catch_speed_max))
        self._i_radius = 8 * (self.k + 1) + len(rhs)  # the catch cone's first row
        A = sp.vstack([self._dynamics_rows(), nn] + [m for m, _ in socs]).tocsc()
        b = np.concatenate([np.zeros(8 * (self.k + 1)), np.array(rhs)] + [v for _, v in socs])
        cones = [clarabel.ZeroConeT(8 * (self.k + 1)), clarabel.NonnegativeConeT(len(rhs))]
        cones += [clarabel.SecondOrderConeT(4) for _ in socs]
        return A, b, cones

    def _viability_rows(self) -> sp.csc_matrix:
        """+-(v_x + c theta) and +-(v_y - c phi) at x(k) (module docstring)."""
        m = self.model
        rate = min(m.u_max[1], -m.u_min[1], m.u_max[2], -m.u_min[2])
        c = m.gravity * max(m.dt, m.x_max[6] / rate)
        rows = sp.lil_matrix((4, self.n_var))
        base = 8 * self.k
        for r, (sign, v, a, ca) in enumerate(((1, 3, 6, c), (-1, 3, 6, c), (1, 4, 7, -c), (-1, 4, 7, -c))):
            rows[r, base + v] = sign
            rows[r, base + a] = sign * ca
        return rows.tocsc()

    def _catch_cone(self, it: int) -> tuple[sp.csc_matrix, np.ndarray]:
        """(r_plan + t, q) in the cone, as b - A z: q = p(k-1) + s dt v(k-1)."""
        m = sp.lil_matrix((4, self.n_var))
        m[0, it] = -1.0
        base = 8 * (self.k - 1)
        for i in range(3):
            m[1 + i, base + i] = -1.0
            m[1 + i, base + 3 + i] = -self.s * self.model.dt
        r_plan = self.model.config.catch_radius - RADIUS_MARGIN - self._margin(self.k)
        return m.tocsc(), np.array([r_plan, 0.0, 0.0, 0.0])

    def _speed_cone(self, speed_max: float) -> tuple[sp.csc_matrix, np.ndarray]:
        """|v(k-1)| <= catch_speed_max: the env reports the speed at the step's start."""
        m = sp.lil_matrix((4, self.n_var))
        base = 8 * (self.k - 1) + 3
        for i in range(3):
            m[1 + i, base + i] = -1.0
        if self.soft_cap:
            m[0, self._it + 1] = -1.0
        return m.tocsc(), np.array([speed_max - RADIUS_MARGIN - self._margin(self.k), 0.0, 0.0, 0.0])

    def _objective(self) -> tuple[sp.csc_matrix, np.ndarray]:
        q = np.zeros(self.n_var)
        diag = np.zeros(self.n_var)
        if self.cost is None:
            q[self._it] = 1.0
        else:
            q[self._it] = self.cost.distance_weight
            if self.soft_cap:
                q[self._it + 1] = self.cost.distance_weight
            v = 8 * (self.k - 1) + 3
            diag[v:v + 3] = 2.0 * self.cost.speed_weight
            scale = np.tile(self.model.action_scale, self.k)
            diag[self.n_x:self.n_x + self.n_u] = 2.0 * self.cost.input_weight / scale ** 2
        return sp.diags(diag).tocsc(), q

    # ---------------------------------------------------------------- solving
    def solve(self, x0: np.ndarray, mode: str = "closest",
              tightening: Tightening | None = None) -> ProgramResult:
        """Solve from ``x0`` (8,): ``mode="catch"`` (t = 0) or ``"closest"`` (t free).

        ``tightening`` lowers eq. 15's bounds on x(1..k) and the plan radius by its margins
        (:class:`~controllers.catch.types.Tightening`); None or zero margins solve the
        untightened program (the same right-hand side to the bit).
        """
        if mode not in ("catch", "closest"):
            raise ValueError(f"mode must be 'catch' or 'closest', got {mode!r}")
        t = tightening.state if tightening is not None else _NO_TIGHTENING
        b, base = self._b, self._b_base
        b[0:8] = x0
        b[self._i_cap] = 0.0 if mode == "catch" else _T_CAP_CLOSEST
        if self.soft_cap:
            b[self._i_excess_cap] = 0.0 if mode == "catch" else _T_CAP_CLOSEST
        b[self._i_tight] = base[self._i_tight] - t[self._c_tight]
        b[self._i_radius] = base[self._i_radius] - (tightening.radius if tightening is not None else 0.0)
        if self.viable:
            b[self._i_viable:self._i_viable + 4] = (
                _OFF if mode == "catch" else self.model.x_max[3] - self._margin(self.k) - t[[3, 3, 4, 4]])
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
        return ProgramResult(True, False, str(r.status), max(0.0, float(z[self._it])), U, X,
                             int(r.iterations), elapsed, float(r.obj_val))
