"""The point-mass SOCP over the thrust sets: the relaxed catch program and its shared parts.

States are variables (sparse form): X_0..X_k = (p, v) with X_0 fixed to the start,
per-step accelerations in the convex sets of :mod:`.thrust_set`, sample boxes for the
failure bounds and eq. 15. Built once per (limits, k); a new start only rewrites the
right-hand side, a new catch time two marked matrix entries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .socp import ProgramBuilder, SolveResult
from .thrust_set import N_NORMALS, angle_intervals, box_normals, set_rhs

__all__ = ["StepLimits", "PointMassProgram", "CatchSolve", "add_accel_set", "couple_share"]

_AXES = np.eye(3)
_LOW = np.vstack([np.zeros((1, 3)), -np.eye(3)])  # SOC rows [0; -x]


@dataclass(frozen=True)
class StepLimits:
    """What the plant allows per control step (physical units; see ``BallCatchConfig``)."""

    dt: float
    h: float
    f_min: float
    f_max: float
    rate_step: float
    angle_bound: float
    v_max: float | None
    position_limit: float
    velocity_limit: float
    free_last: bool = False

    @property
    def ball_radius(self) -> float:
        """Largest |acceleration|."""
        return max(self.f_max, -self.f_min)

    def boxes(self, x0: np.ndarray, k: int, middle: bool = False, free_last: bool | None = None
              ) -> np.ndarray:
        """Angle boxes (k, 4) = [th_lo, th_hi, ph_lo, ph_hi] of steps 0..k-1 from ``x0``."""
        free = self.free_last if free_last is None else free_last
        th = angle_intervals(x0[6], self.rate_step, self.angle_bound, k, free, middle)
        ph = angle_intervals(x0[7], self.rate_step, self.angle_bound, k, free, middle)
        return np.hstack([th, ph])

    def axis_bounds(self, boxes: np.ndarray) -> np.ndarray:
        """Exact per-axis acceleration ranges (k, 3, 2) of the plant over each box."""
        up = set_rhs(_AXES, boxes, self.f_min, self.f_max)
        down = set_rhs(-_AXES, boxes, self.f_min, self.f_max)
        return np.stack([-down, up], axis=-1)

    def axis_prune(self, x0: np.ndarray, n_steps: int, radius: float, grid: int = 16) -> np.ndarray:
        """Steps (n_steps,) in which a catch passes a per-axis necessary test.

        With per-axis acceleration bounds [A_lo, A_hi] (A_lo <= 0 <= A_hi) every segment
        point at time t has p_i(t) in p0_i + v0_i t + (t^2 / 2 + h^2 / 8) [A_lo, A_hi]
        (cone module, items 2-3). Tested on ``grid`` times per step with the bounds'
        slope times half the spacing as margin.
        """
        boxes = self.boxes(x0, n_steps, free_last=True)
        if np.any(boxes[:, 0] > boxes[:, 1]) or np.any(boxes[:, 2] > boxes[:, 3]):
            boxes = np.tile([-np.pi, np.pi, -np.pi, np.pi], (n_steps, 1))
        acc = self.axis_bounds(boxes)
        a_lo, a_hi = acc[:, :, 0].min(axis=0), acc[:, :, 1].max(axis=0)
        frac = np.linspace(0.0, 1.0, grid)
        t = (np.arange(n_steps)[:, None] + frac[None, :]) * self.dt  # (n_steps, grid)
        sig = 0.5 * t * t + self.h ** 2 / 8
        p0, v0 = x0[:3, None, None], x0[3:6, None, None]
        base = p0 + v0 * t
        lower, upper = base + sig * a_lo[:, None, None], base + sig * a_hi[:, None, None]
        t_end = n_steps * self.dt
        slope = np.abs(x0[3:6]) + t_end * np.maximum(-a_lo, a_hi)
        margin = (slope * self.dt / (grid - 1) / 2)[:, None, None]
        ok = (lower <= radius + margin) & (upper >= -radius - margin)
        return ok.all(axis=0).any(axis=1)


@dataclass(frozen=True)
class CatchSolve(SolveResult):
    """A relaxed catch solve: ``distance`` is the relaxed closest approach (inf if none)."""

    distance: float = np.inf


def couple_share(substeps: int) -> float:
    """P with c_j - b_j in P (C_j - C_j): the mass that the position weights put beyond the
    velocity weights, over the stage accelerations of ``substeps`` RK4 sub-steps, and never
    below 1/4, its value for the exact ODE (see :mod:`.cone`, item 2)."""
    n = int(substeps)
    if n < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps!r}")
    w_b, w_c = np.zeros(3 * n), np.zeros(3 * n)
    for i in range(n):  # stages a1, a_m (twice), a4 of sub-step i
        for m, (vel, pos) in enumerate(((1, 1), (4, 2), (1, 0))):
            w_b[3 * i + m] = vel / (6 * n)
            w_c[3 * i + m] = 2 / n ** 2 * ((n - 1 - i) * vel + pos) / 6
    g = w_c - w_b
    return max(float(g[g > 0].sum()), 0.25)


def add_accel_set(bld: ProgramBuilder, idx: np.ndarray, normals: np.ndarray) -> tuple[slice, slice]:
    """a = x[idx] in {|a| <= b_ball, normals a <= b_half}; returns the two rhs row slices."""
    half = bld.block("nonneg", N_NORMALS, [(idx, normals)])
    ball = bld.block("soc", 4, [(idx, np.vstack([np.zeros((1, 3)), -np.eye(3)]))])
    return half, ball


class PointMassProgram:
    """Relaxed program of a catch within step k - 1: two accelerations b_j, c_j per step.

    b_j and c_j each lie in C_j and their difference in the coupling rows of :mod:`.cone`,
    item 2 (a ball of radius 2 P R and a per-axis box P times the step's exact ranges), and,
    with ``catch_speed`` set, c_j - b_j = P (u_j - u'_j) with u_j, u'_j in C_j as well (two
    more sets per step: it tightens the bound under the cap and not under the paper's rule,
    where it would only cost time).

    Velocities V_0..V_k are variables (V_0 fixed to the start, V_j+1 = V_j + dt b_j); the
    position enters only the catch point, p(k-1) = p0 + dt sum_{j<k-1} V_j + dt^2/2
    sum_{j<k-1} c_j. Minimizes the distance t >= |p(k-1) + tau V_{k-1} + w|, w in
    sigma(tau) C_{k-1}, with the catch speed |V_{k-1} + tau e| (e in C_{k-1}) bounded when
    ``catch_speed`` is set. The position failure bound is left out (dropping a constraint
    only enlarges the relaxation).
    """

    def __init__(self, lim: StepLimits, k: int, catch_speed: float | None = None) -> None:
        self.lim, self.k, self.catch_speed = lim, k, catch_speed
        self.normals = box_normals(lim.boxes(np.zeros(8), k))
        dt, eye = lim.dt, np.eye(3)
        bld = ProgramBuilder()
        V = [bld.var(3) for _ in range(k + 1)]
        B = [bld.var(3) for _ in range(k)]
        Cc = [bld.var(3) for _ in range(k)]
        w, t = bld.var(3), bld.var(1)
        self._start = bld.block("zero", 3, [(V[0], eye)])
        for j in range(k):
            bld.block("zero", 3, [(V[j + 1], eye), (V[j], -eye), (B[j], -dt * eye)])
        pick = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]])
        for i in range(1, k + 1):
            if i < k:
                bld.block("nonneg", 6, [(V[i], np.vstack([eye, -eye]))], lim.velocity_limit)
            if lim.v_max is not None and (i < k or not lim.free_last):
                bld.block("nonneg", 4, [(V[i], pick)], lim.v_max)
        self._sets = [add_accel_set(bld, a, self.normals[j]) for j in range(k) for a in (B[j], Cc[j])]
        # c_j - b_j = P (u - u'), u, u' averages of the step's accelerations (couple_share)
        share = couple_share(round(lim.dt / lim.h))
        both = np.vstack([eye, -eye])
        self._couple = [bld.block("nonneg", 6, [(Cc[j], both), (B[j], -both)]) for j in range(k - 1)]
        for j in range(k - 1):
            bld.block("soc", 4, [(Cc[j], _LOW), (B[j], -_LOW)], np.r_[2 * share * lim.ball_radius, 0, 0, 0])
        self._share = share
        self._diff_sets = []
        if catch_speed is not None:  # and as P (u - u') exactly (it changes counts under the cap only)
            for j in range(k - 1):
                U, U2 = bld.var(3), bld.var(3)
                bld.block("zero", 3, [(Cc[j], eye), (B[j], -eye), (U, -share * eye), (U2, share * eye)])
                self._diff_sets += [(j, add_accel_set(bld, U, self.normals[j])),
                                    (j, add_accel_set(bld, U2, self.normals[j]))]
        self._w_set = add_accel_set(bld, w, self.normals[k - 1])
        terms = [(t, np.r_[-1.0, 0, 0, 0][:, None]), (V[k - 1], _LOW, "tau_v"), (w, _LOW)]
        for j in range(k - 1):
            terms += [(V[j], dt * _LOW), (Cc[j], 0.5 * dt * dt * _LOW)]
        self._catch = bld.block("soc", 4, terms)
        self._speed = None
        if catch_speed is not None:
            e = bld.var(3)
            self._e_set = add_accel_set(bld, e, self.normals[k - 1])
            self._speed = bld.block("soc", 4, [(V[k - 1], _LOW), (e, _LOW, "tau_e")])
        q = np.zeros(bld.n_var)
        q[t] = 1.0
        self.prog = bld.build(q)
        self.V, self.B, self.C, self.w, self.t = V, B, Cc, w, int(t[0])
        self.speed_bound = np.inf
        self._w_rhs = (np.zeros(N_NORMALS), 0.0)
        self._p0 = np.zeros(3)

    def set_start(self, x0: np.ndarray) -> bool:
        """Write the start into the program; False if no admissible attitude exists."""
        lim, k = self.lim, self.k
        boxes = lim.boxes(x0, k)
        if np.any(boxes[:, 0] > boxes[:, 1]) or np.any(boxes[:, 2] > boxes[:, 3]):
            return False
        b = self.prog.b
        b[self._start] = x0[3:6]
        b[self._catch.start + 1:self._catch.stop] = x0[:3]
        self._p0 = x0[:3].copy()
        R = lim.ball_radius
        rhs = set_rhs(self.normals, boxes, lim.f_min, lim.f_max)
        for n, (half, ball) in enumerate(self._sets):
            b[half] = rhs[n // 2]
            b[ball.start] = R
        self._w_rhs = (rhs[k - 1], R)
        for j, (half, ball) in self._diff_sets:
            b[half] = rhs[j]
            b[ball.start] = R
        if k > 1:
            width = np.diff(lim.axis_bounds(boxes[:k - 1]), axis=-1)[..., 0]  # (k - 1, 3)
            b[np.concatenate([np.arange(r.start, r.stop) for r in self._couple])] = (
                self._share * np.hstack([width, width])).ravel()
        if self.catch_speed is not None:
            half, ball = self._e_set
            b[half], b[ball.start] = self._w_rhs
        self.speed_bound = self._speed_bound(x0, boxes)
        return True

    def _speed_bound(self, x0: np.ndarray, boxes: np.ndarray) -> float:
        """Bound on |v(k-1)| over the plant's trajectories (exact per-axis supports, boxes)."""
        lim, j = self.lim, self.k - 1
        acc = lim.axis_bounds(boxes[:j]).sum(axis=0) * lim.dt if j else np.zeros((3, 2))
        v_lo, v_hi = x0[3:6] + acc[:, 0], x0[3:6] + acc[:, 1]
        top = np.maximum(np.abs(v_lo), np.abs(v_hi))
        if j >= 1:
            top = np.minimum(top, lim.velocity_limit)
            if lim.v_max is not None:
                top[:2] = np.minimum(top[:2], lim.v_max)
        return float(np.linalg.norm(top))

    def solve_catch(self, tau: float, speed_slack: float = 0.0) -> CatchSolve:
        """Least relaxed distance of a catch at ``tau`` into step k - 1."""
        lim, b = self.lim, self.prog.b
        sigma = 0.5 * tau * tau + lim.h ** 2 / 8
        half, ball = self._w_set
        b[half], b[ball.start] = sigma * self._w_rhs[0], sigma * self._w_rhs[1]
        self.prog.set_entries("tau_v", (tau * _LOW).ravel())
        if self.catch_speed is not None:
            b[self._speed.start] = self.catch_speed + speed_slack
            self.prog.set_entries("tau_e", (tau * _LOW).ravel())
        r = self.prog.solve()
        dist = np.inf
        if r.ok:
            x = r.x
            dt, k = lim.dt, self.k
            p = self._p0 + sum(dt * x[self.V[j]] + 0.5 * dt * dt * x[self.C[j]] for j in range(k - 1))
            dist = float(np.linalg.norm(p + tau * x[self.V[k - 1]] + x[self.w]))
        return CatchSolve(**r.__dict__, distance=dist)

    def relaxed_inputs(self, x: np.ndarray) -> np.ndarray:
        """Inputs [f, w_theta, w_phi] (k, 3) read off the relaxed velocity accelerations b_j.

        f = |b_j|, mid-step angles from b_j's direction, rates from their differences
        (clipped to the rate bound): they belong to the relaxation and need not catch.
        """
        lim = self.lim
        acc = np.array([x[i] for i in self.B])
        f = np.linalg.norm(acc, axis=1)
        th = np.arctan2(acc[:, 0], np.maximum(acc[:, 2], 1e-12))
        ph = -np.arcsin(np.clip(acc[:, 1] / np.maximum(f, 1e-12), -1, 1))
        ang = np.vstack([np.zeros((1, 2)), np.c_[th, ph]])
        rates = np.clip(np.diff(ang, axis=0) / lim.dt, -lim.rate_step / lim.dt, lim.rate_step / lim.dt)
        return np.c_[np.clip(f, lim.f_min, lim.f_max), rates]
