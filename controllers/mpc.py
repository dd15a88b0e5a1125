"""Linear MPC of the paper (eq. 11-16) on a QP built once: Clarabel by default, DAQP optional."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ballcatch_env import LinearModel
from ballcatch_env.checks import is_integer, is_real

from .base import Controller
from .lqr import check_weights, dlqr
from .qp import Backend, build_condensed_qp, make_backend, soften
from .sets import Polytope, TerminalSet, terminal_set
from .sets.xf_shortcuts import terminal_set_is_flat, terminal_set_within

__all__ = ["MPCController", "SolveInfo", "MAX_HORIZON", "EAGER_XF_LPS", "MAX_TIGHTENING"]

logger = logging.getLogger(__name__)

#: Longest horizon accepted. The condensed QP is dense in the 3N inputs with O(N^2)
#: state rows: at N = 50 it builds in ~0.3 s and solves in 0.2-0.5 s, at N = 100 one
#: solve takes ~6 s, and N = 1000 took 97 s and 6.8 GB to build.
MAX_HORIZON = 50

#: LPs the constructor spends on the LQR shortcut's X_f where X_f is no constraint
#: (the paper's weights need 84 under the physical preset, R = 10 I needs 209). A slower
#: loop (R = 1e5 I: ~10-30 s of LPs) defers X_f to the first solve.
EAGER_XF_LPS = 256

#: Largest share of a state box's half-width that :meth:`MPCController.set_state_uncertainty`
#: takes away: beyond it the box would be nearly empty and every plan softened.
MAX_TIGHTENING = 0.5


@dataclass(frozen=True)
class SolveInfo:
    """What happened in one MPC step.

    Attributes
    ----------
    status : str
        Solver status of the accepted solve, or ``"lqr_shortcut"`` / ``"fallback"``.
    iterations : int
        Solver iterations, summed over the hard and (if needed) softened solve.
    solve_time : float
        Seconds spent inside the solver(s).
    fallback : bool
        The solver failed and the clipped LQR input was returned.
    softened : bool
        The hard problem was infeasible; the softened problem was solved.
    slack : float
        Largest slack of a softened state/terminal row (0 when the hard problem held).
    lqr_shortcut : bool
        x0 lay in X_f, where K x0 is the MPC's optimal input; no QP was solved.
    """

    status: str
    iterations: int
    solve_time: float
    fallback: bool
    softened: bool
    slack: float
    lqr_shortcut: bool


class MPCController(Controller):
    """The paper's linear MPC, with the stable-baselines3 ``predict`` interface.

    Cost sum_k 1/2 (x'Qx + u'Ru) + 1/2 x(N)' P x(N) over inputs u(0)..u(N-1) in the
    input box (hard) and states x(1)..x(N) in the state box (eq. 15). The state rows
    (and the terminal set) are hard first; only when that problem is infeasible is
    it re-solved with those rows softened by an exact L1 penalty, so a feasible
    problem's solution is returned unchanged and an infeasible state still gets an
    admissible input, with the slack reported in :attr:`last_info`.

    Parameters
    ----------
    model : LinearModel
        ``env.unwrapped.model``.
    horizon : int
        N, 8 in the paper; 1 <= N <= ``MAX_HORIZON`` (50).
    Q, R : array_like, optional
        Stage weights; the paper's eq. 13 by default.
    P : array_like, optional
        Terminal weight; the DARE solution for (Q, R) by default.
    terminal : {"auto", True, False} or Polytope
        ``"auto"``: the constraint x(N) in X_f (Gilbert-Tan set of the LQR loop) where
        X_f has an interior (the ``"paper"`` preset); under the ``"physical"``
        preset (0 <= f) X_f has none and a hard terminal constraint would make the
        MPC infeasible from most states, so the terminal cost alone is used.
        ``True`` forces X_f, ``False`` drops it, a Polytope is used as given.
    solver : {"clarabel", "daqp"}
        QP backend. DAQP (dense active set, warm-started) is the fast option.
    soft_weight : float
        L1 penalty on slacks of the softened state rows (eq. 15).
    terminal_soft_weight : float
        L1 penalty on slacks of the softened terminal-set rows. Lower than
        ``soft_weight`` on purpose: outside X_N the terminal set cannot hold, and it
        is a device of the stability proof while eq. 15 are physical limits, so the
        softened problem gives up X_f before the tilt and speed bounds. (On the paper
        grid under the paper preset: 297 of 567 cells caught, all within eq. 15, against
        189, 63 within eq. 15, with both weights at 1e4.)
    tightening : float
        k of the constraint tightening under uncertainty (``row_uncertainty = True``: one
        std per row is taken): after
        :meth:`set_state_uncertainty` (std), each eq. 15 bound at x(1)..x(N) is moved
        inward by k * std of its component (at most ``MAX_TIGHTENING`` of the box's
        half-width), so a plan that rides a bound keeps k stds of the estimate's error in
        reserve. 2 by default; 0 turns it off. Without uncertainty (none set, None or
        zeros) the MPC is exactly the untightened one.
    lqr_shortcut : bool
        Return K x without solving where x lies in X_f (valid only with the DARE P).
        Where X_f is not also the terminal constraint and would take more than
        ``EAGER_XF_LPS`` LPs, the shortcut is off (the QP gives K x there anyway, to the
        solver's tolerance), so no weights make construction or the first solve slow.

    Attributes
    ----------
    K, P : ndarray
        LQR gain (u = K x) and terminal weight.
    terminal_set : Polytope or None
        The X_f enforced as terminal constraint, None where none is.
    last_info : list of SolveInfo
        One record per state of the last ``control``/``predict`` call.
    """

    row_uncertainty = True

    def __init__(
        self,
        model: LinearModel,
        horizon: int = 8,
        Q: Any = None,
        R: Any = None,
        P: Any = None,
        terminal: Any = "auto",
        solver: str = "clarabel",
        soft_weight: float = 1e4,
        lqr_shortcut: bool = True,
        terminal_soft_weight: float = 10.0,
        tightening: float = 2.0,
    ) -> None:
        if not isinstance(model, LinearModel):
            raise TypeError(f"model must be a LinearModel (env.unwrapped.model), got {type(model).__name__}")
        if not is_integer(horizon) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        if horizon > MAX_HORIZON:
            raise ValueError(f"horizon must be <= MAX_HORIZON = {MAX_HORIZON}, got {horizon}: the condensed "
                             f"QP grows as N^2 (one solve at N = 100 takes seconds)")
        terminal = _check_terminal(terminal)
        Backend.parse(solver, "solver")
        for name, w in (("soft_weight", soft_weight), ("terminal_soft_weight", terminal_soft_weight)):
            if not (is_real(w, numpy_scalars=False) and math.isfinite(w) and w > 0):
                raise ValueError(f"{name} must be a positive finite number, got {w!r}")
        if not (is_real(tightening, numpy_scalars=False) and math.isfinite(tightening) and tightening >= 0):
            raise ValueError(f"tightening must be a finite number >= 0, got {tightening!r}")
        self.tightening = float(tightening)
        self._margin: np.ndarray | list[np.ndarray | None] | None = None  # one, or one per row
        self.state_std: np.ndarray | None = None
        self.model = model
        self._args = dict(horizon=horizon, Q=Q, R=R, P=P, terminal=terminal, solver=solver,
                          soft_weight=soft_weight, lqr_shortcut=lqr_shortcut,
                          terminal_soft_weight=terminal_soft_weight)
        self.horizon = int(horizon)
        self.solver = solver
        self.Q, self.R = check_weights(Q, R)
        P_dare, self.K = dlqr(model.A, model.B, self.Q, self.R)
        if P is None:
            self.P = P_dare
        else:
            self.P = np.asarray(P, dtype=np.float64)
            if self.P.shape != (8, 8) or not np.isfinite(self.P).all():
                raise ValueError(f"P must be a finite (8, 8) array, got shape {self.P.shape}")
            if not np.allclose(self.P, self.P.T) or np.linalg.eigvalsh(self.P).min() < -1e-12:
                raise ValueError("P must be symmetric positive semidefinite")
        self._use_shortcut = bool(lqr_shortcut) and P is None
        # X_f of the LQR loop: now if cheap (or cached), else when first needed.
        self._xf: TerminalSet | None = terminal_set_within(model, self.K, EAGER_XF_LPS) \
            if self._use_shortcut else None
        self.terminal_set = self._choose_terminal(terminal)
        if self._use_shortcut and self._xf is None:
            # X_f is no constraint here and too expensive to compute just for a shortcut
            # whose answer the QP gives anyway (K x inside X_f, to solver tolerance).
            logger.info("MPC: X_f needs more than %d LPs; the LQR shortcut is off", EAGER_XF_LPS)
            self._use_shortcut = False
        qp = build_condensed_qp(model, self.horizon, self.Q, self.R, self.P, self.terminal_set)
        self._qp = qp
        self._hard = make_backend(solver, qp)
        self._soft = make_backend(solver, soften(qp, soft_weight, terminal_weight=terminal_soft_weight)) \
            if qp.G.shape[0] else None
        self.last_info: list[SolveInfo] = []

    # -------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        """The model and the constructor's arguments: a copy builds its own solvers."""
        return {"model": self.model, "args": self._args}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["model"], **state["args"])

    def _lqr_set(self) -> TerminalSet:
        if self._xf is None:
            self._xf = terminal_set(self.model, self.K)
        return self._xf

    @property
    def _shortcut_set(self) -> TerminalSet | None:
        """X_f where the LQR shortcut applies (computed on first use), else None."""
        return self._lqr_set() if self._use_shortcut else None

    def _choose_terminal(self, terminal: Any) -> Polytope | None:
        if isinstance(terminal, Polytope):
            return terminal
        if terminal is False or terminal is None:
            return None
        if terminal is True:
            return self._lqr_set()
        # "auto": X_f where it has an interior. Where X_f is not at hand, a flat one
        # (0 <= f) is proven flat by one LP on the thrust cone, without computing it.
        if self._xf is None and terminal_set_is_flat(self.model, self.K):
            return None
        xf = self._lqr_set()
        return xf if xf.has_interior() else None

    # -------------------------------------------------------------- solving
    def _solve_one(self, x0: np.ndarray, margin: np.ndarray | None) -> tuple[np.ndarray, SolveInfo]:
        model = self.model
        if margin is None and self._shortcut_set is not None and self._shortcut_set.contains(x0):
            # K x0 is admissible here up to round-off (e.g. f = -1e-17 under f >= 0).
            u = np.clip(self.K @ x0, model.u_min, model.u_max)
            return u, SolveInfo("lqr_shortcut", 0, 0.0, False, False, 0.0, True)
        q, b = self._qp.q(x0), self._qp.b(x0)
        if margin is not None:
            b = b - margin
        r = self._hard.solve_vectors(q, b)
        iters, t = r.iterations, r.solve_time
        if r.ok:
            return np.clip(r.z[:3], model.u_min, model.u_max), SolveInfo(
                r.status, iters, t, False, False, 0.0, False)
        if self._soft is not None:
            qs = np.concatenate([q, self._soft.qp.c_soft])
            rs = self._soft.solve_vectors(qs, b)
            iters, t = iters + rs.iterations, t + rs.solve_time
            if rs.ok:
                slack = float(max(0.0, rs.z[self._qp.n_var:].max()))
                return np.clip(rs.z[:3], model.u_min, model.u_max), SolveInfo(
                    rs.status, iters, t, False, True, slack, False)
            r = rs
        logger.warning("MPC solve failed (%s); falling back to clipped LQR", r.status)
        return np.clip(self.K @ x0, model.u_min, model.u_max), SolveInfo(
            "fallback", iters, t, True, False, 0.0, False)

    def set_state_uncertainty(self, std: Any) -> None:
        """Tighten eq. 15 by ``tightening`` x ``std`` from now on (see the class docstring).

        Parameters
        ----------
        std : array_like (8,) or (n, 8), or None
            Std of the state estimate (m, m/s, rad), e.g. ``BallStateEstimator.std``; (n, 8):
            one per row of the batches of n states that follow (each row tightened by its own
            estimate's error, whatever else is in the batch), which then must have n rows.
            None or zeros: no tightening, the exact untightened MPC (the LQR shortcut
            included, which is skipped while the bounds are tightened: X_f belongs to the
            full box).

        Raises
        ------
        ValueError
            If ``std`` is not 8 (or n x 8) finite numbers >= 0.
        """
        if std is None:
            self._margin, self.state_std = None, None
            return
        s = np.asarray(std, dtype=np.float64)
        if s.shape[-1:] != (8,) or s.ndim not in (1, 2) or not len(s) or not (
                np.isfinite(s).all() and (s >= 0).all()):
            raise ValueError(f"std must be 8 (or n x 8) finite numbers >= 0, got {np.shape(std)} {s!r}")
        self.state_std = s.copy()
        margins = [self._margin_of(r) for r in np.atleast_2d(s)]
        self._margin = margins if s.ndim == 2 else margins[0]

    def _margin_of(self, s: np.ndarray) -> np.ndarray | None:
        """The QP's right-hand-side margin for the std s (8,); None where it is zero."""
        model = self.model
        finite = np.isfinite(model.x_max) & np.isfinite(model.x_min)
        half = np.where(finite, 0.5 * (model.x_max - model.x_min), np.inf)
        step = np.minimum(self.tightening * s, MAX_TIGHTENING * half)
        hi, lo = np.flatnonzero(np.isfinite(model.x_max)), np.flatnonzero(np.isfinite(model.x_min))
        per_step = np.concatenate([step[hi], step[lo]])  # the row order of build_condensed_qp
        margin = np.concatenate([np.tile(per_step, self.horizon), np.zeros(self._qp.n_terminal)])
        return margin if margin.any() else None

    def reset(self) -> None:
        """Forget the backends' warm starts (DAQP's primal start) between episodes."""
        with self._exclusive():
            for backend in (self._hard, self._soft):
                if backend is not None and hasattr(backend, "reset"):
                    backend.reset()

    def control_batch(self, x: np.ndarray) -> np.ndarray:
        """Physical inputs (n, 3) for validated states (n, 8); one thread at a time
        (:class:`~controllers.base.ConcurrentUseError` otherwise)."""
        with self._exclusive():
            out = np.empty((x.shape[0], 3))
            infos = []
            margins = self._margin if isinstance(self._margin, list) else [self._margin] * x.shape[0]
            if len(margins) != x.shape[0]:
                raise ValueError(f"set_state_uncertainty was given {len(margins)} rows' std for a batch "
                                 f"of {x.shape[0]} states")
            for i in range(x.shape[0]):
                out[i], info = self._solve_one(x[i], margins[i])
                infos.append(info)
            self.last_info = infos
            return out

    def __repr__(self) -> str:
        ts = "none" if self.terminal_set is None else f"X_f ({self.terminal_set.H.shape[0]} rows)"
        return (f"MPCController(N={self.horizon}, solver={self.solver!r}, "
                f"constraints={self.model.constraints!r}, terminal={ts})")


def _check_terminal(terminal: Any) -> Any:
    """``terminal`` as "auto", True, False, None or an 8-dimensional Polytope, else an error."""
    if isinstance(terminal, Polytope):
        if terminal.H.shape[1] != 8:
            raise ValueError(f"terminal polytope must live in R^8, got dimension {terminal.H.shape[1]}")
        return terminal
    if terminal is None or isinstance(terminal, (bool, np.bool_)):
        return None if terminal is None else bool(terminal)
    if isinstance(terminal, str):
        if terminal != "auto":
            raise ValueError(f"terminal must be 'auto', True, False or a Polytope, got {terminal!r}")
        return terminal
    raise TypeError(f"terminal must be 'auto', True, False or a controllers.Polytope "
                    f"(Polytope(H, h) for an array of inequalities), got {type(terminal).__name__}")
