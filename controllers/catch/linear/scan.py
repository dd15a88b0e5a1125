"""The exact catch test on the linear plant, and the scan over catch steps shared with the planner.

For each catch step k (1..K) and each fixed fraction s of that step's segment, one
:class:`~controllers.catch.linear.program.CatchProgram` decides whether an admissible input
sequence brings the segment point within the radius. Feasibility is not monotone in k, so
the scan goes through k (and s) in time order; the first feasible pair is the earliest
catch. A cheap necessary condition prunes most pairs before any solve: the three axes of the
linear model are decoupled, so the segment point's reachable set lies in a box; two outer
boxes are computed in closed form, the exact one under the input box alone and one by
interval arithmetic along each axis's chain (tilt, speed, position) with the state bounds
applied at every step (what makes the tilt bound of eq. 15 prune); if either box stays
farther than the radius from the origin, no solve is needed.

How the test can differ from the env's continuous one: the env catches when *some* point of
a step's segment is within the radius; the programs test the fixed points s in
{1/n, 2/n, ..., 1} (and s = 0 for the first step, the start itself). A plan found by the
scan really catches (each is rolled out with the env's own step and contact test before it
counts); a catch whose only contact falls between the fixed points is missed. The test can
therefore only under-report, by the discretization of s.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass

import numpy as np

from ballcatch_env import BallCatchConfig, LinearModel, linear_model, linear_step, segment_approach
from ballcatch_env.checks import is_integer
from ballcatch_env.rules import outside_failure_bound, rule_params

from ..types import Catchability, Tightening
from .program import CatchCost, CatchProgram, ProgramResult, check_rules, state_bounds

__all__ = ["SEGMENT_POINTS", "CatchScanner", "Found", "Rollout", "first_contact", "linear_catchability",
           "rollout", "scanner_for"]

#: Fixed points per segment: s in {1/4, 1/2, 3/4, 1}.
SEGMENT_POINTS = 4
#: A "closest" solve counts as a catch when its slack t stays below this (m); the plan radius
#: sits RADIUS_MARGIN (2e-6) inside the catch radius, so such a plan is still inside.
T_ACCEPT = 1e-6


@dataclass(frozen=True)
class Rollout:
    """What the env's linear plant does with an input sequence.

    ``hit_step``: the step (1-based) of the first contact that counts as a catch, None if
    none does (no contact, a failure bound crossed first, or a contact faster than
    ``catch_speed_max``: ``collided``). ``states`` (k + 1, 8): x(0..k) as the env computes them.
    """

    hit_step: int | None
    catch_time: float | None
    catch_speed: float | None
    collided: bool
    states: np.ndarray


def rollout(model: LinearModel, x0: np.ndarray, U: np.ndarray) -> Rollout:
    """Roll ``U`` (k, 3) out from ``x0`` with the env's step and contact test (``ballcatch_env``)."""
    c = model.config
    x = np.asarray(x0, dtype=np.float64).reshape(8, 1)
    columns = [x]
    for u in np.asarray(U, dtype=np.float64):
        x = linear_step(x, u.reshape(3, 1), c.dt, c.gravity)
        columns.append(x)
    return first_contact(model, np.hstack(columns))


def first_contact(model: LinearModel, S: np.ndarray) -> Rollout:
    """The env's contact and failure tests along states ``S`` (8, k + 1), step by step."""
    c = model.config
    _, hit, s_hit = segment_approach(S[0:3, :-1], S[0:3, 1:], c.catch_radius)
    p = rule_params(c)
    out = np.array([outside_failure_bound(p, *x) for x in S[:, 1:].T.tolist()], dtype=bool)
    events = np.flatnonzero(hit | out)
    states = S.T.copy()
    if events.size == 0 or not hit[events[0]]:  # no contact, or a failure bound first
        return Rollout(None, None, None, False, states)
    j = int(events[0])
    speed = float(np.linalg.norm(S[3:6, j]))
    fast = c.catch_speed_max is not None and speed > c.catch_speed_max
    return Rollout(None if fast else j + 1, (j + float(s_hit[j])) * c.dt, speed, fast, states)


@dataclass(frozen=True)
class Found:
    """A verified catching plan: catch step ``k``, segment fraction ``s`` and the solve behind it."""

    k: int
    s: float
    pair: int
    result: ProgramResult
    rollout: Rollout


class CatchScanner:
    """All catch programs of one model and rule set, scanned in time order.

    Parameters
    ----------
    model : LinearModel
    rules : {"eq15", "free"}
    segment_points : int
        n: the fixed points s = 1/n, ..., 1 of each step's segment.
    cost : CatchCost, optional
        None: feasibility programs (the ceiling); a cost: the planner's programs.

    Programs are built on first use and kept; a scan updates and solves them.
    """

    def __init__(self, model: LinearModel, rules: str = "eq15", segment_points: int = SEGMENT_POINTS,
                 cost: CatchCost | None = None) -> None:
        if not isinstance(model, LinearModel) or model.config is None:
            raise TypeError("model must be a LinearModel built by ballcatch_env.linear_model")
        if not is_integer(segment_points, numpy_scalars=False) or segment_points < 1:
            raise ValueError(f"segment_points must be a positive integer, got {segment_points!r}")
        self.model, self.rules, self.cost = model, check_rules(rules), cost
        self.max_steps = model.config.max_episode_steps
        fractions = [j / segment_points for j in range(1, segment_points + 1)]
        self.pairs = [(1, 0.0)] + [(k, s) for k in range(1, self.max_steps + 1) for s in fractions]
        self.pair_k = np.array([k for k, _ in self.pairs])
        self._programs: dict[int, CatchProgram] = {}
        self._box_map, self._box_lo, self._box_hi = self._reach_boxes()
        self.pair_s = np.array([s for _, s in self.pairs])
        self._lo, self._hi = state_bounds(model, rules)[:2]
        self.solves = 0
        #: Held while a planner or a catch test uses this scanner's solvers (shared per process).
        self.lock = threading.RLock()

    def _reach_boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q(k, s) = M x0 + D U; under the input box alone each axis of q spans an interval."""
        from controllers.qp import prediction_matrices

        m, K = self.model, self.max_steps
        Phi, Gamma = prediction_matrices(m.A, m.B, K)
        maps, lo, hi = [], [], []
        for k, s in self.pairs:
            C = np.hstack([np.eye(3), s * m.dt * np.eye(3), np.zeros((3, 2))])
            if k == 1:
                M, D = C, np.zeros((3, 0))
            else:
                M = C @ Phi[8 * (k - 2):8 * (k - 1)]
                D = C @ Gamma[8 * (k - 2):8 * (k - 1), :3 * (k - 1)]
            umin, umax = np.tile(m.u_min, k - 1), np.tile(m.u_max, k - 1)
            maps.append(M)
            lo.append(np.minimum(D * umin, D * umax).sum(axis=1))
            hi.append(np.maximum(D * umin, D * umax).sum(axis=1))
        return np.array(maps), np.array(lo), np.array(hi)

    def _chain_boxes(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per pair, an outer box of q by interval arithmetic along the axes' chains.

        Per axis (x, y, z) the velocity increment of step j is g dt theta(j), -g dt phi(j) and
        dt f(j); the angles move at most dt w_max a step. Every state's interval is cut to
        the rule set's bounds from x(1) on (q involves x(0..k-1), all under those bounds).
        """
        m, K, lo, hi = self.model, self.max_steps, self._lo, self._hi
        gdt, dt = m.gravity * m.dt, m.dt
        ang_lo, ang_hi = x0[6:8].copy(), x0[6:8].copy()
        v_lo, v_hi, p_lo, p_hi = x0[3:6].copy(), x0[3:6].copy(), x0[0:3].copy(), x0[0:3].copy()
        out_p_lo, out_p_hi, out_v_lo, out_v_hi = [p_lo], [p_hi], [v_lo], [v_hi]
        for _ in range(K - 1):
            dv_lo = np.array([gdt * ang_lo[0], -gdt * ang_hi[1], dt * m.u_min[0]])
            dv_hi = np.array([gdt * ang_hi[0], -gdt * ang_lo[1], dt * m.u_max[0]])
            p_lo, p_hi = np.maximum(p_lo + dt * v_lo, lo[0:3]), np.minimum(p_hi + dt * v_hi, hi[0:3])
            v_lo, v_hi = np.maximum(v_lo + dv_lo, lo[3:6]), np.minimum(v_hi + dv_hi, hi[3:6])
            ang_lo = np.maximum(ang_lo + dt * m.u_min[1:3], lo[6:8])
            ang_hi = np.minimum(ang_hi + dt * m.u_max[1:3], hi[6:8])
            out_p_lo.append(p_lo), out_p_hi.append(p_hi), out_v_lo.append(v_lo), out_v_hi.append(v_hi)
        j = self.pair_k - 1
        sdt = (self.pair_s * dt)[:, None]
        q_lo = np.array(out_p_lo)[j] + sdt * np.array(out_v_lo)[j]
        q_hi = np.array(out_p_hi)[j] + sdt * np.array(out_v_hi)[j]
        return q_lo, q_hi

    def distance_bound(self, x0: np.ndarray) -> np.ndarray:
        """Per pair, a lower bound on the distance its segment point can reach (m)."""
        x0 = np.asarray(x0, dtype=np.float64)
        center = self._box_map @ x0
        q_lo, q_hi = self._chain_boxes(x0)
        q_lo, q_hi = np.maximum(q_lo, center + self._box_lo), np.minimum(q_hi, center + self._box_hi)
        gap = np.maximum(np.maximum(q_lo, -q_hi), 0.0)
        return np.sqrt((gap * gap).sum(axis=1))

    def candidates(self, x0: np.ndarray, steps_left: int) -> np.ndarray:
        """Pair indices, in time order, within ``steps_left`` steps that the box bound keeps."""
        keep = (self.distance_bound(x0) <= self.model.config.catch_radius) & (self.pair_k <= steps_left)
        return np.flatnonzero(keep)

    def build_all(self) -> None:
        """Build every program now (a controller should not build them inside the env loop)."""
        for pair in range(len(self.pairs)):
            self.program(pair)

    def program(self, pair: int) -> CatchProgram:
        if pair not in self._programs:
            k, s = self.pairs[pair]
            self._programs[pair] = CatchProgram(self.model, k, s, self.rules, self.cost)
        return self._programs[pair]

    def try_pair(self, x0: np.ndarray, pair: int, mode: str, env_rollout: bool = True,
                 tightening: Tightening | None = None) -> tuple[Found | None, ProgramResult]:
        """Solve one pair; a Found if it yields a catch that the contact test confirms.

        ``env_rollout``: test the inputs rolled out by the env's step (the ceiling); False
        tests the program's own states (they meet the dynamics to solver precision, far
        inside the radius margin), which a replanning controller can afford every step.
        ``tightening``: margins on eq. 15 and the radius (:meth:`CatchProgram.solve`).
        """
        result = self.program(pair).solve(x0, mode, tightening)
        self.solves += 1
        if not result.ok or result.t > T_ACCEPT:
            return None, result
        ro = rollout(self.model, x0, result.U) if env_rollout else first_contact(self.model, result.X.T)
        if ro.hit_step is None:
            return None, result
        k, s = self.pairs[pair]
        return Found(k, s, pair, result, ro), result

    def earliest(self, x0: np.ndarray, steps_left: int | None = None, mode: str = "closest",
                 env_rollout: bool = True,
                 tightening: Tightening | None = None) -> tuple[Found | None, list[ProgramResult]]:
        """The earliest verified catch within ``steps_left`` (default: the whole episode).

        Returns the catch (or None) and every solve's result, so callers can tell "no catch"
        from solver failures.
        """
        steps = self.max_steps if steps_left is None else int(steps_left)
        results = []
        for pair in self.candidates(x0, steps):
            found, result = self.try_pair(x0, int(pair), mode, env_rollout, tightening)
            results.append(result)
            if found is not None:
                return found, results
        return None, results


def _contact_at_start(model: LinearModel, x0: np.ndarray, rules: str) -> Catchability | None:
    """A start within the radius touches in step 1 whatever the input, at speed |v(0)|.

    Decided by the env's own test with zero input, not by the programs, whose speed cap
    keeps a round-off margin: a start at the ball moving exactly at ``catch_speed_max`` is a
    catch by the env's rule. None where the start is outside the radius, collides, or the
    step breaks the rule set.
    """
    if np.linalg.norm(x0[:3]) > model.config.catch_radius:
        return None
    U = np.clip(np.zeros((1, 3)), model.u_min, model.u_max)
    ro = rollout(model, x0, U)
    if ro.hit_step != 1 or (rules == "eq15" and np.any(model.state_violation(ro.states[1]))):
        return None
    return Catchability(True, "exact", ro.catch_time, U)


@functools.lru_cache(maxsize=16)
def scanner_for(config: BallCatchConfig, rules: str, segment_points: int = SEGMENT_POINTS,
                cost: CatchCost | None = None) -> CatchScanner:
    """The scanner of ``config`` (built once per process and arguments)."""
    return CatchScanner(linear_model(config), rules, segment_points, cost)


def linear_catchability(config: BallCatchConfig, x0: np.ndarray, rules: str = "eq15",
                        segment_points: int = SEGMENT_POINTS) -> Catchability:
    """Exact catch test of start ``x0`` (8,) on the linear plant of ``config`` (bound ``"exact"``).

    Exact up to the discretization of each segment (module docstring): a ``True`` comes with
    inputs that catch in the env; a ``False`` may miss a catch whose only contact falls
    between the fixed points. Raises ValueError for a non-finite ``x0`` or unknown ``rules``,
    RuntimeError if no catch is found and some solve failed (never seen on the grids).
    """
    x0 = np.asarray(x0, dtype=np.float64)
    if x0.shape != (8,) or not np.isfinite(x0).all():
        raise ValueError(f"x0 must be a finite array of shape (8,), got {x0!r}")
    scanner = scanner_for(config, check_rules(rules), segment_points)
    start = _contact_at_start(scanner.model, x0, rules)
    if start is not None:
        return start
    with scanner.lock:
        found, results = scanner.earliest(x0)
    if found is None:
        failed = [r.status for r in results if not (r.ok or r.infeasible)]
        if failed:
            raise RuntimeError(f"catch programs failed ({', '.join(sorted(set(failed)))}) for x0 = {x0}")
        return Catchability(False, "exact", None, None)
    ro = found.rollout
    return Catchability(True, "exact", ro.catch_time, found.result.U[:ro.hit_step].copy())
