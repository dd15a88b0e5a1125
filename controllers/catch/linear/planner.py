"""Catch planning on the linear plant, one replanning step at a time (the intercept controller's core).

Each step solves the same catch programs as the ceiling (:mod:`controllers.catch.linear.scan`),
with a cost among the catching plans (:class:`~controllers.catch.linear.program.CatchCost`: the
relative speed at contact, plus a small input weight):

1. **Keep the catch.** With a catch planned at step k (fraction s), try (k - 1, s) first:
   on the linear plant the rest of the previous plan is feasible there, so one solve a
   step suffices and the planned catch happens (tested).
2. **Scan** otherwise: catch steps k = 1..steps_left and fractions s in time order, pruned
   by the reach box, in ``"catch"`` mode, up to the first feasible pair (the earliest
   catch). With ``selection="cheapest"`` (the default) the planner then also tries, on
   every ``EXPLORE_EVERY``-th step, one of the later candidate pairs and switches to one
   whose plan has a lower objective (a slower contact), latest first (later catches tend
   to be slower): the full comparison is spread over the steps before the catch instead
   of stalling the first. A scan that finds nothing is remembered: on the linear plant
   nothing becomes catchable later while the state follows the prediction, so the scan
   is repeated only when the state leaves it (noise, another plant, a new episode).
3. **Closest approach** where no catch is feasible: the pair whose reach box comes nearest
   (or the previous one, one step closer) in ``"closest"`` mode, which minimizes the
   distance by which the segment point misses the radius.

With ``choice="gentle"`` (the default) the planner also keeps margins where the episode
allows (:class:`~controllers.catch.types.CatchChoice`): a catch found by the scan is tried
once more with the plan radius ``RADIUS_MARGIN_GENTLE`` (3 cm) smaller, and kept so while
that stays feasible (the rest of such a plan is); the later pairs the cheapest rule explores
are tried with that margin and must leave ``TIME_MARGIN_STEPS`` steps of the episode to spare.
A catch with no room for margins is still planned on the full radius, so the planner catches
every start it catches without them; ``choice="touch"`` plans every catch on the full radius.

A solve that fails in a scan (neither solved nor infeasible) counts as no catch there. When
no closest-approach plan can be had either (solver failure, or a state from which the
constraints cannot hold), the planner returns the previous plan's next input, or without
one the leveling input (:func:`~controllers.catch.leveling.leveling_input`: no thrust,
level at full rate, never tilting further), with status ``"fallback"``.
"""

from __future__ import annotations

import numpy as np

from ballcatch_env import LinearModel, Option

from ..leveling import leveling_input
from ..types import CatchChoice, CatchPlan, Tightening
from .program import CatchCost, ProgramResult, check_rules
from .scan import SEGMENT_POINTS, CatchScanner, Found, scanner_for

__all__ = ["SELECTIONS", "LinearCatchPlanner", "Selection"]


class Selection(Option):
    """Which catching plan the scan keeps: the ``EARLIEST`` catch, or the ``CHEAPEST`` one."""

    EARLIEST = "earliest"
    CHEAPEST = "cheapest"


SELECTIONS = Selection.values()

#: Deviation of the state from the prediction (any component, relative and absolute) beyond
#: which a remembered "no catch" is scanned again; above the observation's float32 rounding.
RESCAN_TOL = 1e-5
#: A "cheapest" planner tries one later catch pair every this many steps, besides keeping
#: its plan (every step doubles the solves of a step; every second step costs ~1.5 solves).
EXPLORE_EVERY = 2
#: ``"gentle"``: the plan radius margin (m) and the steps an explored catch leaves to spare.
RADIUS_MARGIN_GENTLE = 0.03
TIME_MARGIN_STEPS = 1


class LinearCatchPlanner:
    """Replanning catch planner for one episode on the linear model.

    Parameters
    ----------
    model : LinearModel
        ``env.unwrapped.model`` (linear plant).
    rules : {"eq15", "free"}
        The state constraints plans keep (the paper's eq. 15 by default).
    segment_points : int
        Fixed points per step's segment (see :mod:`controllers.catch.linear.scan`).
    cost : CatchCost, optional
        Objective among catching plans; ``CatchCost()`` by default.
    selection : {"earliest", "cheapest"}
        Which feasible catch step a scan takes (module docstring).
    choice : CatchChoice or str
        ``"gentle"``: margins on the radius and in time where the episode allows;
        ``"touch"``: every catch on the full radius (module docstring).
    """

    def __init__(self, model: LinearModel, rules: str = "eq15", segment_points: int = SEGMENT_POINTS,
                 cost: CatchCost | None = None, selection: str = "cheapest",
                 choice: CatchChoice | str = CatchChoice.GENTLE) -> None:
        Selection.parse(selection, "selection")
        self.selection = selection
        self.choice = CatchChoice.parse(choice, "choice")
        if not isinstance(model, LinearModel) or model.config is None:
            raise TypeError("model must be a LinearModel built by ballcatch_env.linear_model")
        self.model = model
        self.scanner: CatchScanner = scanner_for(model.config, check_rules(rules), segment_points,
                                                 cost if cost is not None else CatchCost())
        self.scanner.build_all()
        self._index = {pair: i for i, pair in enumerate(self.scanner.pairs)}
        self.set_tightening(None)
        self.reset()

    def set_tightening(self, tightening: Tightening | None) -> None:
        """Margins on eq. 15 and the radius for the following plans (None or zero: none).

        A change of margins forgets the remembered "no catch" (it held for other margins).
        """
        tightening = None if tightening is None or tightening.is_zero else tightening
        if tightening != getattr(self, "tightening", None):
            self._no_catch_at = None
        self.tightening = tightening
        base = tightening if tightening is not None else Tightening()
        self._margined = (base + Tightening(radius=RADIUS_MARGIN_GENTLE)
                          if self.choice is CatchChoice.GENTLE else None)

    def reset(self) -> None:
        """Forget the previous plan (a new episode)."""
        self._catch_pair: int | None = None
        self._closest_pair: int | None = None
        self._no_catch_at: np.ndarray | None = None
        self._plan_U: np.ndarray | None = None
        self._queue: list[int] = []  # later catch pairs still to try ("cheapest")
        self._tick = -1
        self._with_margin = False  # the catch plan keeps the gentle radius margin

    def _shifted(self, pair: int | None) -> int | None:
        """The pair one step closer: (k - 1, s), None once k reaches 1."""
        if pair is None:
            return None
        k, s = self.scanner.pairs[pair]
        return self._index.get((k - 1, s)) if k > 1 else None

    def plan(self, x: np.ndarray, steps_left: int) -> CatchPlan:
        """Plan from state ``x`` (8,) with ``steps_left`` (>= 1) steps left in the episode.

        The scanner's solvers are shared by every planner of the same config in the process:
        a plan holds the scanner's lock, so planners in other threads wait for it.
        """
        with self.scanner.lock:
            return self._plan(x, steps_left)

    def _plan(self, x: np.ndarray, steps_left: int) -> CatchPlan:
        x = np.asarray(x, dtype=np.float64)
        steps_left = max(1, int(steps_left))
        results: list[ProgramResult] = []
        self._queue = [q for q in (self._shifted(p) for p in self._queue) if q is not None]
        found = self._keep(x, steps_left, results)
        known_none = self._no_catch_at is not None and np.allclose(x, self._no_catch_at, rtol=RESCAN_TOL,
                                                                    atol=RESCAN_TOL)
        if found is None and not known_none:
            found, scanned = self.scanner.earliest(x, steps_left, "catch", env_rollout=False,
                                                   tightening=self.tightening)
            results += scanned
            if found is not None and self._margined is not None:
                found = self._with_margin_if(x, found.pair, results) or found
            if found is not None and self.selection == "cheapest":
                self._queue = [int(p) for p in self.scanner.candidates(x, steps_left) if p > found.pair][::-1]
        if found is not None and self.selection == "cheapest":
            found = self._explore(x, steps_left, found, results)
        if found is not None:
            return self._accept(found.pair, found.result, "catch", results)
        return self._closest(x, steps_left, results)

    def _with_margin_if(self, x: np.ndarray, pair: int, results: list[ProgramResult]) -> Found | None:
        """The catch at ``pair`` with the gentle radius margin, if feasible (sets the flag)."""
        found, result = self.scanner.try_pair(x, pair, "catch", env_rollout=False, tightening=self._margined)
        results.append(result)
        self._with_margin = found is not None
        return found

    def _keep(self, x: np.ndarray, steps_left: int, results: list[ProgramResult]) -> Found | None:
        """The planned catch, one step on (feasible on the linear plant: the plan's rest)."""
        keep = self._shifted(self._catch_pair)
        if keep is None or self.scanner.pairs[keep][0] > steps_left:
            return None
        if self._with_margin:
            found = self._with_margin_if(x, keep, results)
            if found is not None:
                return found
        # "closest" second: a catch left on the plan radius may miss it by the float32
        # rounding of observations and actions, while still inside the catch radius.
        for mode in ("catch", "closest"):
            found, result = self.scanner.try_pair(x, keep, mode, env_rollout=False,
                                                  tightening=self.tightening)
            results.append(result)
            if found is not None:
                return found
        return None

    def _explore(self, x: np.ndarray, steps_left: int, best: Found, results: list[ProgramResult]) -> Found:
        """Every EXPLORE_EVERY-th step try a later catch pair; switch to it if its objective is lower."""
        self._tick += 1
        tried = 0 if self._tick % EXPLORE_EVERY == 0 else 1
        spare = TIME_MARGIN_STEPS if self._margined is not None else 0
        while self._queue and tried < 1:
            pair = self._queue.pop(0)
            if self.scanner.pairs[pair][0] > steps_left - spare:
                continue
            tried += 1
            found, result = self.scanner.try_pair(x, pair, "catch", env_rollout=False,
                                                  tightening=self._margined or self.tightening)
            results.append(result)
            if found is not None and result.objective < best.result.objective:
                best = found
                self._with_margin = self._margined is not None
        return best

    def _closest(self, x: np.ndarray, steps_left: int, results: list[ProgramResult]) -> CatchPlan:
        """Closest approach: the previous pair one step on, else the nearest reach box."""
        keep = self._shifted(self._closest_pair)
        pairs = [keep] if keep is not None and self.scanner.pairs[keep][0] <= steps_left else []
        for pair in pairs + [None]:
            if pair is None:  # the nearest reach box, computed only when needed
                bound = np.where(self.scanner.pair_k <= steps_left, self.scanner.distance_bound(x), np.inf)
                pair = int(np.argmin(bound))
            result = self.scanner.program(pair).solve(x, "closest", self.tightening)
            self.scanner.solves += 1
            results.append(result)
            if result.ok:
                plan = self._accept(pair, result, "closest", results)
                self._no_catch_at = result.X[1].copy()
                return plan
        return self._fallback(x, results)

    def _accept(self, pair: int, result: ProgramResult, status: str,
                results: list[ProgramResult]) -> CatchPlan:
        self._with_margin = self._with_margin and status == "catch"
        self._catch_pair = pair if status == "catch" else None
        self._closest_pair = pair if status == "closest" else None
        self._no_catch_at = None
        self._plan_U = result.U
        k = self.scanner.pairs[pair][0]
        return CatchPlan(result.U[0].copy(), k if status == "catch" else None, status,
                         sum(r.solve_time for r in results), sum(r.iterations for r in results),
                         result.X.copy())

    def _fallback(self, x: np.ndarray, results: list[ProgramResult]) -> CatchPlan:
        if self._plan_U is not None and len(self._plan_U) > 1:
            self._plan_U = self._plan_U[1:]
            u = self._plan_U[0].copy()
        else:
            self._plan_U = None
            u = leveling_input(self.model.config, x)
        self._catch_pair = self._closest_pair = self._no_catch_at = None
        return CatchPlan(u, None, "fallback", sum(r.solve_time for r in results),
                         sum(r.iterations for r in results), None)
