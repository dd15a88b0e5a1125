"""Catch planning on the nonlinear (thrust-direction) plant: a thrust-cone point-mass SOCP.

Design (the thrust-cone point-mass plan of powered-descent guidance, plus an attitude layer)
-------------------------------------------------------------------------------------------
- Plan. For a catch step k (1 <= k <= steps left) one SOCP over the relative point mass:
  x(j+1) = (p + dt v + dt^2/2 a_j, v + dt a_j), each a_j in the convex hull of the
  thrusts f d(theta, phi) (:mod:`controllers.catch.nonlinear.thrust_set`) over the *attitude box
  step j can reach*: the mid-step angles reachable from the current angles at the rate
  bound, within eq. 15's tilt. So the plan knows that the tilt changes only
  body_rate_max * dt per step. Eq. 15's |vx|, |vy| <= v_max (with a margin) hold at
  every sample, softened by an exact L1 penalty (with ``catch_speed_max`` set, so is
  |v(k)| <= catch_speed_max); the failure bounds (20 m, 40 m/s) are not modelled. The
  objective is the distance |p(k)| (second-order cone) plus a small input regularization;
  a plan that needs the slack is no catch.
- Catch step. On an episode's first step the steps that pass a per-axis reachability
  test are tried in order, up to ``max_solves`` solves; later, the previous plan's step
  minus one first, then the catch times not tried yet after the last one tried (wrapping
  around), up to ``replan_solves``. ``choice="touch"``: the first plan whose distance is
  within ``accept * catch_radius`` is taken ("catch"); otherwise the closest plan
  ("closest"). ``choice="gentle"`` (default) plans the contact: the program's distance is
  free within ``aim * catch_radius`` and the contact speed is priced there, as the larger of
  |v(k-1)| and |v(k)| (two second-order cones: the contact lies on the segment of step k,
  and the env reports the speed where the segment enters the radius, before p(k)); the
  catch steps are tried latest first (with f >= 0 a quadrotor closing in from below only
  gains relative speed, so it arrives slowest when it spreads the approach over the time
  left), and among the catching plans of the step's budget the slowest is taken.
- Attitude layer. f = |a_0|; the planned direction gives the mid-step angles
  (theta_m, phi_m) and the rates 2 (theta_m - theta) / dt, clipped to the rate box and to
  |theta(1)| <= tilt_max. At low thrust the direction of the next planned thrust that
  matters is prepared instead. A one-step roll-out with the plant
  (:func:`ballcatch_env.dynamics.nonlinear_step`) checks eq. 15's speed bound and lowers f
  if the step would break it.
- Failure. A solver failure or an empty attitude box gives f = 0 and rates that level the
  quadrotor (no thrust cannot break eq. 15's speed bound), status "fallback".
"""

from __future__ import annotations

import dataclasses
import logging
import threading

import numpy as np

from ballcatch_env.checks import is_integer
from ballcatch_env.dynamics import nonlinear_step
from ballcatch_env.model import LinearModel

from ...base import as_states
from ..leveling import leveling_input
from ..types import CatchChoice, CatchPlan, Tightening
from .pointmass import StepLimits
from .socp import ProgramBuilder
from .thrust_set import box_normals, set_rhs

__all__ = ["NonlinearCatchPlanner"]

logger = logging.getLogger(__name__)

_PROGRAMS: dict[tuple, _PlanProgram] = {}
#: Held while a planner uses the shared programs (planners in other threads wait).
_PROGRAMS_LOCK = threading.RLock()
#: A gentle planner that keeps a catch compares it with another catch step every this many steps.
EXPLORE_EVERY = 2
#: Default input regularization per choice. ``"gentle"`` keeps it far below the contact-speed
#: term (1/2 reg sum |a_j|^2 is up to 1/2 * 1e-6 * 900 * 90 = 0.04 at k = 30, against
#: speed_weight * |v| = 0.01 per m/s), so the plan trades effort for a slower contact;
#: ``"touch"`` keeps the earlier value.
REG_GENTLE, REG_TOUCH = 1e-6, 1e-4


def _speed_cone(bld: ProgramBuilder, A: np.ndarray, bound: np.ndarray, dt: float, j: int) -> slice:
    """Rows of |v(j)| <= b + bound[0] (b, v0 in the rows' right-hand side), with the planned
    v(j) = v0 + dt sum_{i<j} a_i over the accelerations ``A`` (k, 3)."""
    m = np.zeros((4, A.size))
    for axis in range(3):
        m[1 + axis, axis:3 * j:3] = -dt
    return bld.block("soc", 4, [(A.ravel(), m), (bound, np.r_[-1.0, 0, 0, 0][:, None])])


class _PlanProgram:
    """The point-mass catch SOCP for one catch step k, in accelerations and horizontal speeds.

    Variables: a_0..a_{k-1}, the horizontal speeds vx, vy at samples 1..k (eq. 15 rows are
    simple bounds on them, softened by one slack s), and the distance t. With
    p(k) = p0 + dt v0 + dt sum_{j=1}^{k-1} v(j) + dt^2/2 sum_j a_j horizontally and
    pz(k) = pz0 + k dt vz0 + dt^2 sum_j (k - j - 1/2) a_zj, only the three catch rows are
    dense. The thrust-set normals and right-hand sides follow the start's attitude boxes.
    """

    def __init__(self, lim: StepLimits, k: int, soft_weight: float, reg: float,
                 catch_speed: float | None = None, speed_weight: float = 0.0) -> None:
        self.lim, self.k, self.catch_speed = lim, k, catch_speed
        dt = lim.dt
        bld = ProgramBuilder()
        A = bld.var(3 * k).reshape(k, 3)
        V = bld.var(2 * k).reshape(k, 2)  # V[j-1] = (vx, vy)(j)
        s, t = bld.var(1), bld.var(1)
        w = bld.var(1) if speed_weight > 0 else None
        eye2 = np.eye(2)
        self._v0_rows = bld.block("zero", 2, [(V[0], eye2), (A[0, :2], -dt * eye2)])
        for j in range(1, k):
            bld.block("zero", 2, [(V[j], eye2), (V[j - 1], -eye2), (A[j, :2], -dt * eye2)])
        box = np.vstack([eye2, -eye2])
        rows = [bld.block("nonneg", 4, [(V[j], box), (s, -np.ones((4, 1)))]) for j in range(k)]
        self._v_rows = np.concatenate([np.arange(r.start, r.stop) for r in rows])
        bld.block("nonneg", 1, [(s, [[-1.0]])])
        level = box_normals(lim.boxes(np.zeros(8), k, middle=True))
        half, ball = [], []
        low = np.vstack([np.zeros((1, 3)), -np.eye(3)])
        for j in range(k):
            r = bld.block("nonneg", 6, [(A[j], level[j], "normals")])
            half.append(np.arange(r.start, r.stop))
            ball.append(bld.block("soc", 4, [(A[j], low)]).start)
        self._half, self._ball = np.concatenate(half), np.array(ball)
        m_a = np.zeros((4, 3 * k))
        m_a[1, 0::3] = m_a[2, 1::3] = -0.5 * dt * dt
        m_a[3, 2::3] = -dt * dt * (k - np.arange(k) - 0.5)
        m_v = np.zeros((4, 2 * (k - 1)))
        m_v[1, 0::2] = m_v[2, 1::2] = -dt
        terms = [(t, np.r_[-1.0, 0, 0, 0][:, None]), (A.ravel(), m_a)]
        if k > 1:
            terms.append((V[:-1].ravel(), m_v))
        self._catch = bld.block("soc", 4, terms)
        self._speed = None
        if catch_speed is not None:  # |v(k)| <= catch_speed + s
            self._speed = _speed_cone(bld, A, s, dt, k)
        self._contact, self._contact_prev = None, None
        if w is not None:  # t >= 0 beyond the aim radius (b[catch.start]); w >= |v(k)|, |v(k-1)|
            bld.block("nonneg", 1, [(t, [[-1.0]])])
            self._contact = _speed_cone(bld, A, w, dt, k)
            if k > 1:  # the contact lies on the segment k-1 -> k
                self._contact_prev = _speed_cone(bld, A, w, dt, k - 1)
        q = np.zeros(bld.n_var)
        q[t], q[s] = 1.0, soft_weight
        if w is not None:
            q[w] = speed_weight
        P = np.zeros(bld.n_var)
        P[A.ravel()] = reg
        self.prog = bld.build(q, P, tol_gap_abs=1e-6, tol_gap_rel=1e-6, tol_feas=1e-7)
        self.A, self.t, self.s = A.ravel(), int(t[0]), int(s[0])
        self.w = None if w is None else int(w[0])

    def solve(self, x0: np.ndarray, boxes: np.ndarray, v_bound: np.ndarray | None = None,
              aim: float = 0.0):
        """Solve from ``x0`` with the attitude ``boxes`` (k, 4); ``v_bound`` (2,): the bounds on
        |vx|, |vy| (default: the limits' v_max); ``aim``: the radius within which the distance
        is free (a program with a contact-speed weight only)."""
        lim, b, k = self.lim, self.prog.b, self.k
        b[self._v_rows] = lim.v_max if v_bound is None else np.tile(np.r_[v_bound, v_bound], k)
        b[self._v0_rows] = x0[3:5]
        normals = box_normals(boxes)
        self.prog.set_entries("normals", normals.ravel())
        b[self._half] = set_rhs(normals, boxes, lim.f_min, lim.f_max).ravel()
        b[self._ball] = lim.ball_radius
        dt = lim.dt
        b[self._catch.start + 1:self._catch.stop] = x0[:3] + np.r_[dt, dt, k * dt] * x0[3:6]
        if self._contact is not None:
            b[self._catch.start] = aim
            b[self._contact.start + 1:self._contact.stop] = x0[3:6]
            if self._contact_prev is not None:
                b[self._contact_prev.start + 1:self._contact_prev.stop] = x0[3:6]
        if self._speed is not None:
            b[self._speed.start] = self.catch_speed
            b[self._speed.start + 1:self._speed.stop] = x0[3:6]
        return self.prog.solve()

    def rollout(self, x0: np.ndarray, acc: np.ndarray) -> np.ndarray:
        """States (k + 1, 6) of the plan's point mass."""
        dt = self.lim.dt
        out = np.empty((self.k + 1, 6))
        out[0] = x0[:6]
        for j, a in enumerate(acc):
            p, v = out[j, :3], out[j, 3:]
            out[j + 1, :3] = p + dt * v + 0.5 * dt * dt * a
            out[j + 1, 3:] = v + dt * a
        return out


class NonlinearCatchPlanner:
    """Plans the catch on the nonlinear plant over the time left (see the module docstring).

    Parameters
    ----------
    model : LinearModel
        The env's model; ``model.config`` gives the plant, the bounds and the episode.
    accept : float
        A plan counts as a catch when its distance is within ``accept * catch_radius``.
    max_solves : int
        SOCPs at most on the first step of an episode (no previous plan).
    replan_solves : int
        SOCPs at most on later steps: the previous plan's step minus one, then others.
    v_margin, tilt_margin : float
        Margins on eq. 15's speed (m/s) and tilt (rad) bounds for model error.
    soft_weight : float
        L1 weight of the eq. 15 slack.
    reg : float, optional
        Quadratic weight on the planned accelerations; None: ``REG_GENTLE`` under
        ``"gentle"``, ``REG_TOUCH`` under ``"touch"``.
    choice : CatchChoice or str
        ``"gentle"`` (default): the plan aims within ``aim * catch_radius`` and, there, at the
        lowest contact speed max(|v(k-1)|, |v(k)|) (weight ``speed_weight`` per m/s against 1
        per m of distance beyond the aim); catch steps are tried latest first, the step's
        solve budget is spent (on replans that keep a catch, every ``EXPLORE_EVERY``-th step)
        and the catching plan of lowest contact speed taken.
        ``"touch"``: the distance alone, the first catching plan.
    aim, speed_weight : float
        See ``choice`` (``"gentle"`` only).
    """

    def __init__(self, model: LinearModel, accept: float = 0.5, max_solves: int = 6,
                 replan_solves: int = 2,
                 v_margin: float = 0.05, tilt_margin: float = 1e-3, soft_weight: float = 1e3,
                 reg: float | None = None, choice: CatchChoice | str = CatchChoice.GENTLE, aim: float = 0.4,
                 speed_weight: float = 1e-2) -> None:
        if not isinstance(model, LinearModel) or model.config is None:
            raise TypeError("model must be a LinearModel built by linear_model(config)")
        self.choice = CatchChoice.parse(choice, "choice")
        if reg is None:
            reg = REG_GENTLE if self.choice is CatchChoice.GENTLE else REG_TOUCH
        for name, val in (("accept", accept), ("v_margin", v_margin), ("tilt_margin", tilt_margin),
                          ("soft_weight", soft_weight), ("reg", reg), ("aim", aim),
                          ("speed_weight", speed_weight)):
            if not (isinstance(val, (int, float)) and np.isfinite(val) and val >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {val!r}")
        for name, val in (("max_solves", max_solves), ("replan_solves", replan_solves)):
            if not is_integer(val, numpy_scalars=False) or val < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {val!r}")
        c = self.config = model.config
        self.model = model
        self.accept, self.max_solves = accept, max_solves
        self.tilt = c.tilt_max - tilt_margin
        self.lim = StepLimits(
            dt=c.dt, h=c.dt / c.plant_substeps, f_min=c.thrust_min, f_max=c.thrust_max,
            rate_step=c.body_rate_max * c.dt, angle_bound=self.tilt, v_max=c.v_max - v_margin,
            position_limit=c.position_limit, velocity_limit=c.velocity_limit)
        self._soft_weight, self._reg = soft_weight, reg
        gentle = self.choice is CatchChoice.GENTLE
        self._speed_weight = speed_weight if gentle else 0.0
        self._aim = aim if gentle else 0.0
        cs = c.catch_speed_max
        self._catch_speed = None if cs is None else max(cs - v_margin, 0.0)
        self.replan_solves = replan_solves
        self.set_tightening(None)
        self.reset()

    def set_tightening(self, tightening: Tightening | None) -> None:
        """Margins on eq. 15 and the radius for the following plans (None or zero: none).

        The tilt bound drops by the larger of the two angle margins (one bound serves both
        angles), |vx| and |vy| by their own, and a plan counts as a catch within
        ``accept * (catch_radius - radius margin)``.
        """
        c = self.config
        tightening = None if tightening is None or tightening.is_zero else tightening
        self.tightening = tightening
        if tightening is None:
            self._lim_now, self._tilt_now, self._v_bound = self.lim, self.tilt, None
            self._eq15_v, self._radius_now = np.full(2, c.v_max), c.catch_radius
            return
        self._tilt_now = max(self.tilt - max(tightening.theta, tightening.phi), 0.0)
        self._lim_now = dataclasses.replace(self.lim, angle_bound=self._tilt_now)
        margins = np.array([tightening.vx, tightening.vy])
        self._v_bound = np.maximum(self.lim.v_max - margins, 0.0)
        self._eq15_v = np.maximum(c.v_max - margins, 0.0)
        self._radius_now = max(c.catch_radius - tightening.radius, 0.0)

    def reset(self) -> None:
        """Forget the previous plan (call between episodes)."""
        self._prev_step, self._cursor, self._tick = None, None, -1

    def _program(self, k: int) -> _PlanProgram:
        key = (self.lim, k, self._soft_weight, self._reg, self._catch_speed, self._speed_weight)
        if key not in _PROGRAMS:  # shared by planners of the same model (one per sub-env)
            _PROGRAMS[key] = _PlanProgram(self.lim, k, self._soft_weight, self._reg,
                                          self._catch_speed, self._speed_weight)
        return _PROGRAMS[key]

    def plan(self, x: np.ndarray, steps_left: int) -> CatchPlan:
        """Plan from state ``x`` (8,) with ``steps_left`` control steps left in the episode
        (holding the lock of the programs every planner of the process shares)."""
        with _PROGRAMS_LOCK:
            return self._checked_plan(x, steps_left)

    def _checked_plan(self, x: np.ndarray, steps_left: int) -> CatchPlan:
        x = _check_state(x)
        if not is_integer(steps_left) or steps_left < 1:
            raise ValueError(f"steps_left must be an integer >= 1, got {steps_left!r}")
        try:
            return self._plan(x, int(steps_left))
        except Exception:  # never raise into the env loop
            logger.exception("nonlinear catch planner failed; fallback input")
            return self._fallback(x, 0.0, 0)

    def _plan(self, x: np.ndarray, steps_left: int) -> CatchPlan:
        lim, radius = self._lim_now, self._radius_now
        boxes_all = lim.boxes(x, steps_left, middle=True)
        if np.any(boxes_all[:, 0] > boxes_all[:, 1]) or np.any(boxes_all[:, 2] > boxes_all[:, 3]):
            return self._fallback(x, 0.0, 0)
        budget = self.max_solves if self._prev_step is None else self.replan_solves
        gentle = self.choice is CatchChoice.GENTLE
        self._tick += 1  # gentle replans compare catches every EXPLORE_EVERY-th step only
        explore = self._prev_step is None or self._tick % EXPLORE_EVERY == 0
        aim = self._aim * radius
        best, iters, solves, bare = None, 0, 0, 0.0
        for k in self._candidates(x, steps_left):
            if solves >= budget:
                break
            res = self._program(k).solve(x, boxes_all[:k], self._v_bound, aim)
            solves += 1
            iters += res.iterations
            bare += res.solve_time
            if not res.ok:
                continue
            prog = self._program(k)
            slack = res.x[prog.s]
            score = res.x[prog.t] + self._soft_weight * slack
            # a plan that needs the eq. 15 / catch-speed slack is no catch
            caught = res.x[prog.t] + aim <= self.accept * radius and slack <= 1e-4
            if gentle:  # a catch first, then the lowest contact speed among catches
                if caught:
                    score = self._speed_weight * res.x[prog.w]
                if best is None or (caught, -score) > (best[3], -best[1]):
                    best = (k, score, res.x, caught)
                if caught and not explore:
                    break
                continue
            if best is None or score < best[1]:
                best = (k, score, res.x, caught)
            if caught:
                break
        if best is None:
            return self._fallback(x, bare, iters)
        k, _, sol, caught = best
        self._prev_step = k
        prog = self._program(k)
        acc = sol[prog.A].reshape(k, 3)
        u0 = self._attitude(x, acc)
        states = prog.rollout(x, acc)
        predicted = np.hstack([states, np.full((k + 1, 2), np.nan)])
        predicted[0, 6:] = x[6:]
        return CatchPlan(u0=u0, catch_step=k if caught else None,
                         status="catch" if caught else "closest",
                         solve_time=bare, iterations=iters, predicted=predicted)

    def _candidates(self, x: np.ndarray, steps_left: int):
        """Catch steps to try, lazily: the previous plan's step minus one first, then the
        steps that pass the per-axis test, in order of catch time (latest first under
        ``"gentle"``), going on after the last one tried on earlier steps and wrapping around
        (so a start without a catch works through all its candidate catch times over a few
        steps, two solves per step)."""
        prev = self._prev_step
        first = prev - 1 if prev is not None and 1 <= prev - 1 <= steps_left else None
        if first is not None:
            yield first
        ok = self._lim_now.axis_prune(x, steps_left, self.config.catch_radius)
        rest = [int(k) + 1 for k in np.flatnonzero(ok) if int(k) + 1 != first]
        if not rest and first is None:
            rest = [steps_left]
        gentle = self.choice is CatchChoice.GENTLE
        if gentle:  # latest first: relative speed only grows under f >= 0 on the way in
            rest = rest[::-1]
        if self._cursor is not None:  # the cursor counts steps from the catch to the episode end
            start = next((i for i, k in enumerate(rest)
                          if (steps_left - k > self._cursor if gentle else steps_left - k < self._cursor)), 0)
            rest = rest[start:] + rest[:start]
        for k in rest:
            self._cursor = steps_left - k
            yield k

    def _attitude(self, x: np.ndarray, acc: np.ndarray) -> np.ndarray:
        """Thrust and body rates that realize the planned first acceleration (module docstring)."""
        c, dt = self.config, self.config.dt
        mags = np.linalg.norm(acc, axis=1)
        f = float(np.clip(mags[0], c.thrust_min, c.thrust_max))
        strong = np.flatnonzero(mags > 0.05 * c.thrust_max)
        j = int(strong[0]) if len(strong) else 0
        a = acc[j] if len(strong) else np.array([0.0, 0.0, 1.0])
        th_t = np.arctan2(a[0], max(a[2], 1e-9))
        ph_t = -np.arcsin(np.clip(a[1] / max(np.linalg.norm(a), 1e-9), -1.0, 1.0))
        tilt = self._tilt_now
        target = np.clip([th_t, ph_t], -tilt, tilt)
        gain = 2.0 if j == 0 else 1.0  # mid-step angle now, or the angle to hold later
        rates = gain * (target - x[6:8]) / dt
        rate = c.body_rate_max
        hi = np.minimum(rate, (tilt - x[6:8]) / dt)
        lo = np.maximum(-rate, (-tilt - x[6:8]) / dt)
        rates = np.clip(rates, np.minimum(lo, hi), hi)
        return self._speed_guard(x, np.array([f, *rates]))

    def _speed_guard(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Lower f until the plant's next |vx|, |vy| keep eq. 15 (if they can)."""
        c = self.config
        v_max = self._eq15_v
        if np.all(np.abs(x[3:5]) + c.dt * u[0] <= v_max):
            return u  # |dv| <= dt f: this step cannot break the bound
        for _ in range(6):
            nxt = nonlinear_step(x[:, None], u[:, None], c.dt, c.plant_substeps, c.catch_radius)[0]
            if np.all(np.abs(nxt[3:5, 0]) <= v_max) or u[0] <= 0:
                break
            u = u.copy()
            u[0] *= 0.5
        return u

    def _fallback(self, x: np.ndarray, bare: float, iters: int) -> CatchPlan:
        self._prev_step = None
        return CatchPlan(u0=leveling_input(self.config, x), catch_step=None,
                         status="fallback", solve_time=bare, iterations=iters)


def _check_state(x: np.ndarray) -> np.ndarray:
    states, batched = as_states(x)  # (8,), finite, else ValueError
    if batched:
        raise ValueError(f"x must have shape (8,), got {np.shape(x)}")
    return states[0]
