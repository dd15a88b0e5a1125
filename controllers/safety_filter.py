"""SafetyFilter: the admissible input closest to a policy's that keeps eq. 15 over a short horizon.

A model predictive safety filter (safe-control-gym's model predictive safety certification):
at each step the wrapped policy proposes u_pi; the filter solves

    min  |S (u(0) - u_pi)|^2 + eps sum_k |S (u(k) - u_pi)|^2 + rho sum s
    s.t. u(k) in [u_min, u_max],   x_min + m - s <= x(k) <= x_max - m + s,   s >= 0,
         x(k + 1) = A_k x(k) + B_k u(k) + c_k,   k = 0 .. H - 1,

over the states that eq. 15 bounds (vx, vy, theta, phi) and applies u(0). ``S`` scales each
input by the action map, so "closest" is measured in normalized actions. The slacks s carry an
exact L1 penalty (``rho``): where the hard problem is feasible its solution is returned
unchanged; where it is not (the state already breaks eq. 15 or will whatever the input), the
least violating plan is, and the step is reported as ``infeasible``.

Dynamics. On the linear plant A_k, B_k are the model's (eq. 7): exact, so a feasible filter
keeps eq. 15 on that plant. On the nonlinear plant the horizontal acceleration is
f R(theta, phi) e3, i.e. ``f cos(phi) sin(theta)`` and ``-f sin(phi)``, evaluated at the
step's midpoint angles (the angles move linearly within a step), which is not convex; the
filter linearizes it about the plan under the policy's input, solves, and linearizes again
about that solution (``iterations`` times), and tightens the bounds by ``margin`` for the
error left. The angles integrate the rates exactly on both plants.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from ballcatch_env import LinearModel
from ballcatch_env.checks import is_integer, is_real

from .base import Controller, as_states

__all__ = ["FilterInfo", "SafetyFilter"]

logger = logging.getLogger(__name__)

#: The states eq. 15 bounds: vx, vy, theta, phi.
_ROWS = np.array([3, 4, 6, 7])


@dataclass(frozen=True)
class FilterInfo:
    """One filtered step for one row.

    ``intervened``: the applied input differs from the policy's (by more than 1e-6 in
    normalized units); ``change``: the largest such difference; ``infeasible``: eq. 15 could
    not be kept over the horizon (``slack``: the largest bound excess planned);
    ``fallback``: the solver failed and the policy's input was applied unfiltered.
    """

    intervened: bool
    change: float
    infeasible: bool
    slack: float
    solve_time: float
    fallback: bool


class SafetyFilter(Controller):
    """Wraps any ``predict`` policy; returns the closest input that keeps eq. 15 for ``horizon`` steps.

    Parameters
    ----------
    policy : object with ``predict``
        The learned (or any) policy, with stable-baselines3's ``predict(observation, state,
        episode_start, deterministic)`` (every policy of this package has it); it receives the
        observations unchanged (with the clock where the env gives one), the filter reads the
        8 states.
    model : LinearModel
        ``env.unwrapped.model``, the nominal model; ``model.dynamics`` selects the dynamics
        above, ``model.x_min`` / ``x_max`` are eq. 15's bounds.
    horizon : int
        Steps H the plan must keep eq. 15 (1 to 50).
    margin : float, optional
        Bounds tightened by ``margin`` times their size; default 0 on the linear plant
        (exact) and 0.01 on the nonlinear one.
    iterations : int
        Linearizations on the nonlinear plant (1 on the linear one, where it is exact).

    Attributes
    ----------
    last_info : list of FilterInfo
        One record per row of the last call.
    interventions, infeasible, failures : int
        Steps changed, steps that could not keep eq. 15, solver failures, since construction.
    observe_time : bool
        The wrapped policy's (the benchmark gives it the clock it was trained with).
    """

    def __init__(self, policy: Any, model: LinearModel, horizon: int = 5, margin: float | None = None,
                 iterations: int = 2) -> None:
        if not callable(getattr(policy, "predict", None)):
            raise TypeError(f"policy must have a predict method, got {type(policy).__name__}")
        if not isinstance(model, LinearModel):
            raise TypeError(f"model must be a LinearModel (env.unwrapped.model), got {type(model).__name__}")
        for name, value, low, high in (("horizon", horizon, 1, 50), ("iterations", iterations, 1, 10)):
            if not is_integer(value, numpy_scalars=False) or not low <= value <= high:
                raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
        self.nonlinear = model.dynamics == "nonlinear"
        if margin is None:
            margin = 0.01 if self.nonlinear else 0.0
        if not is_real(margin, numpy_scalars=False) or not 0 <= margin < 0.5:
            raise ValueError(f"margin must be a number in [0, 0.5), got {margin!r}")
        self.policy, self.model, self.horizon, self.margin = policy, model, horizon, float(margin)
        self.iterations = iterations if self.nonlinear else 1
        self.observe_time = bool(getattr(policy, "observe_time", False))
        self.eps, self.rho = 1e-3, 1e4
        lo, hi = model.x_min[_ROWS], model.x_max[_ROWS]
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise ValueError("model has no finite eq. 15 bounds on vx, vy, theta, phi")
        self._lo, self._hi = lo + margin * (hi - lo) / 2, hi - margin * (hi - lo) / 2
        self._scale = np.asarray(model.action_scale, dtype=np.float64)
        self.last_info: list[FilterInfo] = []
        self.interventions = self.infeasible = self.failures = 0

    # ------------------------------------------------------------------ dynamics
    def _affine(self, s: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s+ = A s + B u + c about (s, u), s = (vx, vy, theta, phi)."""
        m = self.model
        if not self.nonlinear:
            return m.A[np.ix_(_ROWS, _ROWS)], m.B[_ROWS], np.zeros(4)
        dt = m.config.dt
        f, wt, wp = u
        th, ph = s[2] + 0.5 * dt * wt, s[3] + 0.5 * dt * wp  # midpoint angles
        ax, ay = f * np.cos(ph) * np.sin(th), -f * np.sin(ph)
        # d(ax, ay) / d(theta, phi) at the midpoint; d(midpoint)/d(angle, rate) = (1, dt / 2).
        dax = np.array([np.cos(ph) * np.cos(th), -np.sin(ph) * np.sin(th)]) * f
        day = np.array([0.0, -np.cos(ph)]) * f
        a = np.eye(4)
        b = np.zeros((4, 3))
        a[0, 2:] = dt * dax
        a[1, 2:] = dt * day
        b[0] = dt * np.array([np.cos(ph) * np.sin(th), 0.5 * dt * dax[0], 0.5 * dt * dax[1]])
        b[1] = dt * np.array([-np.sin(ph), 0.5 * dt * day[0], 0.5 * dt * day[1]])
        b[2, 1] = b[3, 2] = dt
        lin = a @ s + b @ u
        nxt = np.array([s[0] + dt * ax, s[1] + dt * ay, s[2] + dt * wt, s[3] + dt * wp])
        return a, b, nxt - lin

    def _condense(self, s0: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States s(1..H) = G U + h for the inputs U (3H) about the reference inputs ``ref`` (H, 3)."""
        H = self.horizon
        G = np.zeros((4 * H, 3 * H))
        h = np.zeros(4 * H)
        s_ref, g_prev, h_prev = s0, np.zeros((4, 3 * H)), s0
        for k in range(H):
            a, b, c = self._affine(s_ref, ref[k])
            g = a @ g_prev
            g[:, 3 * k:3 * k + 3] += b
            hk = a @ h_prev + c
            G[4 * k:4 * k + 4], h[4 * k:4 * k + 4] = g, hk
            g_prev, h_prev = g, hk
            s_ref = a @ s_ref + b @ ref[k] + c
        return G, h

    # ------------------------------------------------------------------ the QP
    def _solve(self, s0: np.ndarray, u_pi: np.ndarray) -> tuple[np.ndarray | None, float]:
        import clarabel

        m, H = self.model, self.horizon
        n_u, n_s = 3 * H, 4 * H
        w = np.tile(1.0 / self._scale ** 2, H) * self.eps
        w[:3] += 1.0 / self._scale ** 2
        target = np.tile(u_pi, H)
        P = sp.csc_matrix(sp.diags(np.concatenate([2 * w, np.zeros(n_s)])))
        q = np.concatenate([-2 * w * target, np.full(n_s, self.rho)])
        ref = np.tile(u_pi, (H, 1))
        z = None
        for _ in range(self.iterations):
            G, h = self._condense(s0, ref)
            lo, hi = np.tile(self._lo, H), np.tile(self._hi, H)
            eye_s = np.eye(n_s)
            A = np.block([[G, -eye_s], [-G, -eye_s], [np.zeros((n_s, n_u)), -eye_s],
                          [np.eye(n_u), np.zeros((n_u, n_s))], [-np.eye(n_u), np.zeros((n_u, n_s))]])
            b = np.concatenate([hi - h, h - lo, np.zeros(n_s), np.tile(m.u_max, H), -np.tile(m.u_min, H)])
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            solver = clarabel.DefaultSolver(P, q, sp.csc_matrix(A), b, [clarabel.NonnegativeConeT(len(b))],
                                            settings)
            sol = solver.solve()
            if str(sol.status) not in ("Solved", "AlmostSolved"):
                return None, 0.0
            z = np.asarray(sol.x)
            ref = np.clip(z[:n_u].reshape(H, 3), m.u_min, m.u_max)
        return ref[0], float(np.max(z[n_u:], initial=0.0))

    # ------------------------------------------------------------------ interface
    def _filter(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        m = self.model
        out = np.empty_like(actions)
        infos = []
        for i, (x, a) in enumerate(zip(states, actions)):
            t0 = time.perf_counter()
            u_pi = m.to_physical(np.clip(a, -1.0, 1.0))
            try:
                u, slack = self._solve(x[_ROWS], u_pi)
            except Exception as exc:  # noqa: BLE001 - a solver failure must not reach the env loop
                logger.warning("safety filter QP raised %r", exc)
                u, slack = None, 0.0
            fallback = u is None
            if fallback:
                self.failures += 1
                logger.warning("safety filter: QP failed at x=%s; the policy's input goes unfiltered", x)
                u = u_pi
            out[i] = np.clip(m.to_normalized(u), -1.0, 1.0)
            change = float(np.max(np.abs(out[i] - np.clip(a, -1.0, 1.0))))
            infeasible = slack > 1e-6
            self.interventions += change > 1e-6
            self.infeasible += infeasible
            infos.append(FilterInfo(change > 1e-6, change, infeasible, slack, time.perf_counter() - t0,
                                    fallback))
        self.last_info = infos
        return out

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """The policy's actions, filtered: (w,) -> (3,) or (n, w) -> (n, 3) (w = 8, or 9 with the clock).

        ``state``, ``episode_start`` and ``deterministic`` are passed on to the policy.
        """
        states, batched = as_states(observation, clock=True)
        out = self.policy.predict(observation, state=state, episode_start=episode_start,
                                  deterministic=deterministic)
        actions, state = out if isinstance(out, tuple) else (out, state)
        actions = self._policy_actions(actions, len(states))
        out = self._filter(states, actions).astype(np.float32)
        return (out if batched else out[0]), state

    def _policy_actions(self, actions: Any, n: int) -> np.ndarray:
        """The policy's actions as (n, 3) floats; a ValueError naming the policy if they are not
        ``n`` finite 3-vectors (a NaN would pass the filter unfiltered, an inf become a bound)."""
        name = type(self.policy).__name__
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"policy {name} returned actions that are not numbers: {actions!r}") from None
        if a.size != 3 * n:
            raise ValueError(f"policy {name} returned actions of shape {a.shape} for {n} observation(s); "
                             f"expected ({n}, 3)")
        a = a.reshape(n, 3)
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise ValueError(f"policy {name} returned non-finite actions for row(s) "
                             f"{np.flatnonzero(bad).tolist()}: {a[bad].tolist()}")
        return a

    def control_batch(self, x: np.ndarray) -> np.ndarray:
        actions, _ = self.predict(x)
        return self.model.to_physical(np.atleast_2d(actions))

    def reset(self) -> None:
        if callable(getattr(self.policy, "reset", None)):
            self.policy.reset()

    def __repr__(self) -> str:
        return f"SafetyFilter({self.policy!r}, horizon={self.horizon}, margin={self.margin})"
