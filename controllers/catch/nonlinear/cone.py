"""Certified upper bound on what the nonlinear plant can catch: an outer convex relaxation.

Why every catch the env can count lies in the relaxation
---------------------------------------------------------
1. Accelerations. Within control step j the plant's rates are held, so each angle moves
   linearly between its samples; from the start angles, the rate bound and the angle
   bound at the samples (eq. 15's tilt + the env's tolerance, or the failure bound under
   ``"free"``) every RK4 stage of step j sees angles in a box B_j
   (:func:`~controllers.catch.nonlinear.thrust_set.angle_intervals`). Every stage acceleration
   f d(theta, phi) then lies in the convex set C_j of :mod:`.thrust_set` (a ball and six
   supporting halfspaces; the exact convex hull for the level-start boxes).
2. Dynamics. An RK4 sub-step of length h with stage accelerations a1, a_m, a_m, a4
   (the acceleration depends on the angles only) gives v+ = v + h (a1 + 4 a_m + a4) / 6
   and p+ = p + h v + (h^2 / 2) (a1 + 2 a_m) / 3: each increment is its length times a
   convex combination of points of C_j. Summed over the sub-steps of a control step,
   v(j+1) - v(j) = dt b_j and p(j+1) - p(j) - dt v(j) = (dt^2 / 2) c_j, with b_j and c_j
   nonnegative combinations of stage accelerations whose weights add up to exactly dt
   and dt^2 / 2, i.e. b_j, c_j in C_j. The same holds for any measurable a(t) in C_j
   (weights 1 and dt - t). Both are averages of the same stage accelerations under two
   weightings w_b, w_c (each adding up to 1), so c_j - b_j = sum_i g_i a_i with
   g = w_c - w_b adding up to 0; with P the sum of its positive entries,
   c_j - b_j = P (u - u'), u and u' two averages of plant accelerations over the box
   B_j. Hence |c_j - b_j| <= 2 P max(f_max, -f_min) and, per axis, |(c_j - b_j)_i| <=
   P (hi_i - lo_i) with [lo_i, hi_i] the exact per-axis range of f d over B_j.
   P = 1/4 for the exact ODE (g(t) = (dt - 2 t) / dt^2) and at most 1/4 for RK4 with
   any number of sub-steps (0.2467 for 5; :func:`~.pointmass.couple_share` computes it,
   never below 1/4). With ``catch_speed_max`` set the relaxation also keeps
   c_j - b_j = P (u_j - u'_j) with u_j, u'_j two more points of C_j (under the paper's
   rule that changes no count on the paper grid, only the time). The relaxation keeps
   b_j and c_j as two points of C_j coupled by these rows only, so it contains the
   plant's RK4 trajectories and the exact ODE's alike.
3. The catch. The env tests the straight segment of each RK4 sub-step. A point of it at
   time tau into step j is (1 - s) P_i + s P_i+1, and by the sums of item 2 it equals
   p(j) + tau v(j) + w with w in sigma(tau) C_j, sigma(tau) = tau^2 / 2 + s (1 - s) h^2 / 2
   <= tau^2 / 2 + h^2 / 8 (C_j is convex and holds 0, so a smaller multiple is inside a
   larger one). Its velocity (the env's catch speed) is v(j) + tau e, e in C_j.
4. Catch time within the step. For a fixed tau the test "some w puts p(j) + tau v(j) + w
   within the radius" is convex; over tau it is not. The solver computes d*(tau_m), the
   least such distance at one tau_m; for |tau - tau_m| <= D any catch at tau would give
   d*(tau_m) <= r + D V + (tau_m D + D^2 / 2) R, with V a bound on |v(j)| (from the
   exact per-axis supports and the state boxes) and R the ball radius. So a solve
   rules out the whole interval around tau_m where that inequality fails, and the scan
   over [0, dt] ends when the step is ruled out or d* <= r + ``slack`` (1 mm by
   default: then the cell is reported catchable, so the bound errs only towards
   "catchable").
5. A start within the radius. The first sub-step's segment starts in the ball, so the
   env's first contact is at t = 0 at the start's speed: catchable exactly when that speed
   is within ``catch_speed_max`` (a contact faster than the cap ends the episode, and the
   relaxation, which does not order contacts, would admit a slower one later).
6. Constraints. The env ends an episode at the failure bound (|p_i|, |v_i|, angles) at
   samples before the catch and counts eq. 15 at every sample, the catching step's end
   included: the relaxation imposes those at the samples, with the env's violation
   tolerance, except the position failure bound (left out: dropping a constraint only
   enlarges the relaxation). With the sample constraints alone infeasible for step k they
   are infeasible for every later step too (a superset of them), and the scan stops.

Dropped: the rest of the coupling of b_j and c_j (they are two averages of one
acceleration path), the coupling of the catch step's point w and speed e, the thrust's
common magnitude within a step, and the attitude dynamics beyond the rate-limited angle
boxes. A start the relaxation
rules out is uncatchable; one it admits may still be out of the plant's reach.
"""

from __future__ import annotations

import logging
from collections import OrderedDict

import numpy as np

from ballcatch_env import BallCatchConfig
from ballcatch_env.env import VIOLATION_TOL

from ...base import as_states
from ..types import Catchability, RuleSet
from .pointmass import PointMassProgram, StepLimits

__all__ = ["ConeRelaxation", "cone_catchable"]

logger = logging.getLogger(__name__)

_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 8


def cone_catchable(config: BallCatchConfig, x0: np.ndarray, rules: str = "eq15",
                   slack: float = 1e-3) -> Catchability:
    """Whether the nonlinear plant might catch from ``x0``: a certified upper bound.

    Parameters
    ----------
    config : BallCatchConfig
        The env's config (any ``dynamics``; the bound is for the nonlinear plant).
    x0 : array (8,)
        Start state [px, py, pz, vx, vy, vz, theta, phi].
    rules : {"eq15", "free"}
        ``"eq15"``: input box and eq. 15 at every sample; ``"free"``: input box and the
        failure bounds only.
    slack : float
        A step is accepted once the relaxed closest approach is within ``radius + slack``.

    Returns
    -------
    Catchability
        ``bound="upper"``: ``catchable=False`` is certain (module docstring);
        ``earliest_catch_time`` is the relaxation's catch time in the earliest step not
        ruled out (a lower bound on the plant's earliest catch, up to the slack).
    """
    key = (config, rules)
    if key not in _CACHE:
        _CACHE[key] = ConeRelaxation(config, rules)
        if len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    _CACHE.move_to_end(key)
    return _CACHE[key].catchable(x0, slack=slack)


class ConeRelaxation:
    """The relaxation for one (config, rules): one SOCP per catch step, built when first used."""

    def __init__(self, config: BallCatchConfig, rules: str = "eq15") -> None:
        if not isinstance(config, BallCatchConfig):
            raise TypeError(f"config must be a BallCatchConfig, got {type(config).__name__}")
        RuleSet.parse(rules, "rules")
        self.config, self.rules = config, rules
        c = config
        eq15 = rules == "eq15"
        self.limits = StepLimits(
            dt=c.dt, h=c.dt / c.plant_substeps, f_min=c.thrust_min, f_max=c.thrust_max,
            rate_step=c.body_rate_max * c.dt,
            angle_bound=(c.tilt_max + VIOLATION_TOL) if eq15 else c.angle_limit,
            v_max=(c.v_max + VIOLATION_TOL) if eq15 else None,
            position_limit=c.position_limit, velocity_limit=c.velocity_limit,
            free_last=not eq15)
        self._programs: dict[int, PointMassProgram] = {}

    def program(self, k: int) -> PointMassProgram:
        """The relaxed program of a catch within step k - 1 (k = 1..episode steps)."""
        if k not in self._programs:
            self._programs[k] = PointMassProgram(self.limits, k, catch_speed=self.config.catch_speed_max)
        return self._programs[k]

    def catchable(self, x0: np.ndarray, slack: float = 1e-3) -> Catchability:
        """See :func:`cone_catchable`."""
        x0 = _check_state(x0)
        c = self.config
        if not slack >= 0:
            raise ValueError(f"slack must be >= 0, got {slack!r}")
        if np.linalg.norm(x0[:3]) <= c.catch_radius:
            # Inside at the start: the first sub-step's segment starts in the ball, so the
            # env's first contact is at t = 0 at the start's speed, whatever the inputs.
            if c.catch_speed_max is None or np.linalg.norm(x0[3:6]) <= c.catch_speed_max:
                return Catchability(True, "upper", 0.0, None)
            return Catchability(False, "upper", None, None)
        candidates = self.limits.axis_prune(x0, c.max_episode_steps, c.catch_radius)
        for k in np.flatnonzero(candidates) + 1:
            tau, inputs, infeasible = self._scan_step(int(k), x0, slack)
            if tau is not None:
                return Catchability(True, "upper", float((k - 1) * c.dt + tau), inputs)
            if infeasible and c.catch_speed_max is None:
                break  # the sample constraints alone are infeasible: so for every later k
        return Catchability(False, "upper", None, None)

    def _scan_step(self, k: int, x0: np.ndarray, slack: float):
        """Scan the catch time within step k - 1.

        Returns (tau, inputs, False) of a relaxed catch, or (None, None, infeasible) where
        ``infeasible`` says the program had no point at all (then no later k has one).
        """
        prog = self.program(k)
        if not prog.set_start(x0):
            return None, None, True
        dt, r = self.config.dt, self.config.catch_radius
        speed = prog.speed_bound
        radius = self.limits.ball_radius
        cap = dt / 8 if self.config.catch_speed_max is not None else dt
        todo = [(0.0, dt)]
        while todo:
            lo, hi = todo.pop()
            tau = min(0.5 * (lo + hi), lo + cap)
            res = prog.solve_catch(tau, speed_slack=cap * radius)
            if not res.ok and not res.infeasible:
                logger.warning("cone relaxation: solver status %s at k=%d, tau=%.4f; "
                               "not ruled out", res.status, k, tau)
                return tau, prog.relaxed_inputs(res.x) if res.x is not None else None, False
            if res.ok and res.distance <= r + slack:
                return tau, prog.relaxed_inputs(res.x), False
            if res.infeasible:
                if self.config.catch_speed_max is None:
                    return None, None, True
                reach = cap if self.config.catch_speed_max is not None else dt
            else:
                gap = res.distance - r
                # largest D with (R / 2) D^2 + (V + tau R) D < gap
                a, b = 0.5 * radius, speed + tau * radius
                reach = (2 * gap / (b + np.sqrt(b * b + 4 * a * gap))) * (1 - 1e-9)
                reach = min(reach, cap)
            left, right = (lo, tau - reach), (tau + reach, hi)
            for part in (right, left):  # pop the earlier part first
                if part[1] > part[0]:
                    todo.append(part)
        return None, None, False


def _check_state(x: np.ndarray) -> np.ndarray:
    states, batched = as_states(x)  # (8,), finite, else ValueError
    if batched:
        raise ValueError(f"x0 must have shape (8,), got {np.shape(x)}")
    return states[0]
