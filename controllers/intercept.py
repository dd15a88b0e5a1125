"""InterceptMPC: a controller that plans the catch itself, over the time left in the episode.

At each step it plans an input sequence, within the input box and the paper's state
constraints (eq. 15), whose predicted segment point reaches the catch radius at a catch step
it chooses, applies u(0) and replans. The planning is the ceiling's own catch program
(:mod:`controllers.catch`): on the linear plant :class:`~controllers.catch.linear.planner.LinearCatchPlanner`
(earliest feasible catch step, lowest relative speed at contact among plans for it, the
closest approach where no catch is feasible); on the nonlinear plant the thrust-direction
planner ``controllers.catch.nonlinear.planner.NonlinearCatchPlanner``.

Time. The episode is ``model.config.max_episode_steps`` long; the controller counts each
row's steps since :meth:`reset` or since ``episode_start`` marked it (stable-baselines3's
``evaluate_policy`` and the benchmark pass it). Without ``episode_start`` it infers a new
episode where the observed position jumps away from the plan's one-step prediction by more
than ``jump_tol`` (a reset does that), or once the count reaches the episode length. When a
batch changes size (the benchmark drops finished episodes), each observation is matched to
the row whose prediction it meets.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from ballcatch_env import LinearModel
from ballcatch_env.checks import is_real

from .base import Controller, as_states, model_observation_limit, row_handles
from .catch.leveling import leveling_input
from .catch.linear.planner import LinearCatchPlanner
from .catch.linear.program import CatchCost, check_rules
from .catch.linear.scan import SEGMENT_POINTS
from .catch.nonlinear.planner import NonlinearCatchPlanner
from .catch.types import UNCERTAINTY_K, CatchChoice, CatchPlan, Tightening

__all__ = ["InterceptInfo", "InterceptMPC"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class InterceptInfo:
    """What happened in one InterceptMPC step for one row.

    ``status``: ``"catch"`` (a catching plan), ``"closest"`` (no catch feasible: closest
    approach), ``"fallback"`` (the solver failed; ``fallback`` is True). ``catch_step``:
    the planned catch step counted from now (None without a catch). ``steps_left``: the
    steps the plan could use. ``episode_step``: the row's step count since its episode began.
    """

    status: str
    catch_step: int | None
    steps_left: int
    episode_step: int
    solve_time: float
    iterations: int
    fallback: bool


@dataclass
class _Row:
    planner: Any
    handle: int
    steps: int = 0
    predicted: np.ndarray | None = None  # the plan's x(1), what the next observation should be


class InterceptMPC(Controller):
    """Catch-planning MPC with the stable-baselines3 ``predict`` interface.

    ``row_uncertainty = True``: :meth:`set_state_uncertainty` takes one std per row.

    Parameters
    ----------
    model : LinearModel
        ``env.unwrapped.model``; ``model.dynamics`` selects the planner (linear or nonlinear
        plant), ``model.config`` gives the episode length, radius and ``catch_speed_max``.
    rules : {"eq15", "free"}
        State constraints the plans keep (linear planner).
    segment_points : int
        Fixed points per step's segment (linear planner).
    cost : CatchCost, optional
        Objective among the catching plans (linear planner).
    selection : {"earliest", "cheapest"}
        Which feasible catch step the linear planner takes when it scans.
    choice : CatchChoice or str
        ``"gentle"`` (default): plan the contact, not only the touch (the contact speed in
        the choice among catching plans, margins on the radius and in time where the episode
        allows); ``"touch"``: the earlier rule, any contact within the radius (both plants;
        :class:`~controllers.catch.types.CatchChoice`).
    jump_tol : float
        Position jump (m) from the predicted next state that starts a new episode when
        ``episode_start`` is not given.
    margins : Tightening, optional
        Fixed margins on eq. 15 and the catch radius that every plan keeps (default none).
    uncertainty_k : float
        Multiple of the state estimate's standard deviation the plans tighten by once
        :meth:`set_state_uncertainty` is given one (default 2).
    **planner_options
        Passed to the nonlinear planner.

    Attributes
    ----------
    last_info : list of InterceptInfo
        One record per row of the last ``predict``/``control`` call.
    fallbacks : int
        Steps whose solver failed, since construction.
    """

    row_uncertainty = True

    def __init__(self, model: LinearModel, rules: str = "eq15", segment_points: int = SEGMENT_POINTS,
                 cost: CatchCost | None = None, selection: str = "cheapest", jump_tol: float = 0.25,
                 choice: CatchChoice | str = CatchChoice.GENTLE, margins: Tightening | None = None,
                 uncertainty_k: float = UNCERTAINTY_K,
                 **planner_options: Any) -> None:
        if not isinstance(model, LinearModel) or model.config is None:
            raise TypeError(f"model must be a LinearModel (env.unwrapped.model), got {type(model).__name__}")
        if not is_real(jump_tol, numpy_scalars=False) or not jump_tol > 0:
            raise ValueError(f"jump_tol must be a positive number, got {jump_tol!r}")
        if margins is not None and not isinstance(margins, Tightening):
            raise TypeError(f"margins must be a Tightening, got {type(margins).__name__}")
        Tightening.from_std(np.zeros(8), uncertainty_k)  # ValueError on a bad k
        choice = CatchChoice.parse(choice, "choice")
        self._args = dict(rules=check_rules(rules), segment_points=segment_points, cost=cost,
                          selection=selection, jump_tol=float(jump_tol), choice=choice.value, margins=margins,
                          uncertainty_k=float(uncertainty_k), **planner_options)
        self.margins = margins if margins is not None else Tightening()
        self.uncertainty_k = float(uncertainty_k)
        self.tightening = self.margins
        self._row_tightening: list[Tightening] | None = None  # per row, for the next predict only
        self.model = model
        self.max_steps = model.config.max_episode_steps
        self.jump_tol = float(jump_tol)
        if model.dynamics == "nonlinear":
            self._new_planner = lambda: NonlinearCatchPlanner(model, choice=choice, **planner_options)
        else:
            if planner_options:
                raise TypeError(f"unknown option(s) for the linear planner: {sorted(planner_options)}")
            self._new_planner = lambda: LinearCatchPlanner(model, rules, segment_points, cost, selection,
                                                           choice)
        self._spare = [self._new_planner()]  # build (and fail) now, not in the env loop
        self._spare[0].set_tightening(self.tightening)
        self._rows: list[_Row] = []
        self._handles = 0  # the last row handle given out
        self.last_info: list[InterceptInfo] = []
        self.fallbacks = 0

    # -------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        return {"model": self.model, "args": self._args}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["model"], **state["args"])

    # -------------------------------------------------------------- uncertainty
    def set_state_uncertainty(self, std: Any) -> None:
        """Tighten the plans for a state estimate with standard deviation ``std``.

        Eq. 15's bounds (|vx|, |vy| <= v_max, |theta|, |phi| <= tilt_max) and the catch
        radius shrink by ``uncertainty_k`` times ``std``
        (:meth:`~controllers.catch.types.Tightening.from_std`), on top of the fixed
        ``margins``. ``std`` (8,): every row, from the next ``predict`` on; (n, 8): row i of
        the next ``predict``'s n observations by ``std[i]`` (each row by its own estimate's
        error, whatever else is in the batch; :class:`~controllers.estimated.Estimated`
        passes it so): each of those rows keeps its own until the next call, rows begun
        later take the largest of them.
        None or zeros restore the plans without it, to the bit.

        Raises
        ------
        ValueError
            If ``std`` is not (8,) or (n, 8) finite numbers >= 0.
        """
        self._row_tightening = None
        if std is None:
            self.tightening = self.margins
        else:
            s = np.asarray(std, dtype=np.float64)
            if s.ndim == 2 and s.shape[1:] == (8,) and len(s):
                self._row_tightening = [self.margins + Tightening.from_std(r, self.uncertainty_k) for r in s]
                s = s.max(axis=0)
            self.tightening = self.margins + Tightening.from_std(s, self.uncertainty_k)
        for planner in [r.planner for r in self._rows] + self._spare:
            planner.set_tightening(self.tightening)

    # -------------------------------------------------------------- episodes
    def reset(self) -> None:
        """Forget every row's plan and step count (warm starts included)."""
        with self._exclusive():
            for row in self._rows:
                row.planner.reset()
                self._spare.append(row.planner)
            self._rows = []

    def _fresh(self) -> _Row:
        planner = self._spare.pop() if self._spare else self._new_planner()
        planner.set_tightening(self.tightening)
        planner.reset()
        self._handles += 1
        return _Row(planner, self._handles)

    def _continues(self, row: _Row | None, x: np.ndarray) -> bool:
        return (row is not None and row.predicted is not None and row.steps < self.max_steps
                and float(np.max(np.abs(x[:3] - row.predicted[:3]))) <= self.jump_tol)

    def _assign(self, states: np.ndarray, starts: np.ndarray, handles: np.ndarray | None) -> list[_Row]:
        """Each observation's row: continued (by handle, or matched by prediction) or a new episode."""
        old = self._rows
        if handles is not None:
            by_handle = {r.handle: r for r in old}
            chosen: list[_Row | None] = [by_handle.get(int(h)) for h in handles]
            # the handle names the row: only episode_start or the episode's end starts a new one
            kept = [row if row is not None and not start and row.steps < self.max_steps else None
                    for row, start in zip(chosen, starts)]
            return self._keep(old, kept)
        if len(old) == len(states):
            chosen = list(old)
        else:
            pred = np.array([r.predicted[:3] if r.predicted is not None else np.full(3, np.inf) for r in old])
            chosen = []
            free = set(range(len(old)))
            for x in states:
                order = np.argsort(np.max(np.abs(pred - x[:3]), axis=1)) if len(old) else []
                j = next((int(i) for i in order if int(i) in free), None)
                chosen.append(old[j] if j is not None else None)
                free.discard(j)
        kept = [row if row is not None and not start and self._continues(row, x) else None
                for x, row, start in zip(states, chosen, starts)]
        return self._keep(old, kept)

    def _keep(self, old: list[_Row], kept: list[_Row | None]) -> list[_Row]:
        """The new rows: the kept ones, and fresh ones where ``kept`` is None."""
        # Every planner is in exactly one place: a kept row or the spare list. Planners of
        # rows that are not kept go back to the spare list before new rows take from it.
        kept_ids = {id(r) for r in kept if r is not None}
        self._spare += [r.planner for r in old if id(r) not in kept_ids]
        rows = [row if row is not None else self._fresh() for row in kept]
        self._rows = rows
        return rows

    # -------------------------------------------------------------- control
    def _plan_row(self, row: _Row, x: np.ndarray) -> tuple[np.ndarray, InterceptInfo]:
        steps_left = max(1, self.max_steps - row.steps)
        try:
            plan: CatchPlan = row.planner.plan(x, steps_left)
        except Exception as exc:  # noqa: BLE001 - a planner failure must not reach the env loop
            logger.warning("intercept planner raised %r; falling back to the leveling input", exc)
            row.planner.reset()
            plan = CatchPlan(leveling_input(self.model.config, x), None, "fallback", 0.0, 0, None)
        fallback = plan.status == "fallback"
        self.fallbacks += fallback
        u = np.clip(np.asarray(plan.u0, dtype=np.float64), self.model.u_min, self.model.u_max)
        if plan.predicted is not None and len(plan.predicted) > 1:
            row.predicted = np.asarray(plan.predicted[1], dtype=np.float64)
        else:
            row.predicted = self.model.step(x, u)
        info = InterceptInfo(plan.status, plan.catch_step, steps_left, row.steps, plan.solve_time,
                             plan.iterations, fallback)
        row.steps += 1
        return u, info

    def _control(self, states: np.ndarray, starts: np.ndarray,
                 handles: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        with self._exclusive():
            per_row = self._row_tightening
            if per_row is not None and len(per_row) != len(states):
                raise ValueError(f"set_state_uncertainty was given {len(per_row)} rows' std for a batch "
                                 f"of {len(states)} observations")
            self._row_tightening = None
            rows = self._assign(states, starts, handles)
            if per_row is not None:
                for row, tightening in zip(rows, per_row):
                    row.planner.set_tightening(tightening)
            out = np.empty((len(states), 3))
            infos = []
            for i, (row, x) in enumerate(zip(rows, states)):
                out[i], info = self._plan_row(row, x)
                infos.append(info)
            self.last_info = infos
            handles_out = np.array([r.handle for r in rows], dtype=np.int64)
            return out, handles_out

    def control_batch(self, x: np.ndarray) -> np.ndarray:
        """Physical inputs (n, 3) for validated states (n, 8); one thread at a time
        (:class:`~controllers.base.ConcurrentUseError` otherwise)."""
        return self._control(x, np.zeros(len(x), dtype=bool))[0]

    def label(self, states: Any, steps_left: Any) -> np.ndarray:
        """Physical inputs (n, 3) for states (n, 8) with the given steps left, each planned afresh.

        The expert call of imitation learning: no episode bookkeeping and no warm start, so a
        label depends on its state and its steps left only (the same in any order, on any
        worker). Solver failures count in :attr:`fallbacks` and log a warning, as in ``predict``;
        :attr:`last_info` holds one record per state (``fallback`` marks a failed plan, whose
        input is the fallback's, not a plan's).
        """
        x, _ = as_states(states, clock=True)
        left = np.asarray(steps_left).reshape(-1)
        if len(left) != len(x) or left.dtype.kind not in "iu" or (left < 1).any():
            raise ValueError(f"steps_left must hold {len(x)} integers >= 1, got {steps_left!r}")
        row = self._fresh()
        out = np.empty((len(x), 3))
        infos = []
        for i in range(len(x)):
            row.planner.reset()
            row.steps = self.max_steps - int(left[i])
            out[i], info = self._plan_row(row, x[i])
            infos.append(info)
        self._spare.append(row.planner)
        self.last_info = infos
        return out

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Normalized actions for observations (8,) -> (3,) or (n, 8) -> (n, 3).

        ``observe_time`` observations (9,) / (n, 9) are accepted; the time left is dropped
        (the controller counts the episode's steps itself). ``episode_start`` (bool or (n,)
        bools) marks rows whose episode begins with this
        observation. ``state`` is what the previous call returned, for the rows still
        running (a subset, in any order): an int array of row handles, one per observation,
        that names each observation's row exactly; None matches rows by prediction (module
        docstring). ``deterministic`` is accepted for stable-baselines3 compatibility.
        Returns ``(actions, handles)``: the handles (n,) int64 to pass back as ``state``.
        """
        states, batched = as_states(observation, model_observation_limit(self.model), clock=True)
        handles = None if state is None else row_handles(state, len(states))
        starts = np.zeros(len(states), dtype=bool)
        if episode_start is not None:
            try:
                starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1)
                                         if np.ndim(episode_start) else bool(episode_start),
                                         (len(states),)).copy()
            except ValueError:
                raise ValueError(f"episode_start must be a bool or {len(states)} bools, "
                                 f"got shape {np.shape(episode_start)}") from None
        u, out = self._control(states, starts, handles)
        actions = np.clip(self.model.to_normalized(u), -1.0, 1.0).astype(np.float32)
        return (actions if batched else actions[0]), (out if batched else out[:1])

    def __repr__(self) -> str:
        return (f"InterceptMPC(dynamics={self.model.dynamics!r}, rules={self._args['rules']!r}, "
                f"choice={self._args['choice']!r}, "
                f"episode={self.max_steps} steps)")
