"""Result types shared by the catch programs, the ceiling and the intercept controller."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RULE_SETS", "CatchPlan", "Catchability"]

#: ``"eq15"``: the input box and the paper's state box (eq. 15) on x(1..k);
#: ``"free"``: the input box and the env's failure bounds only.
RULE_SETS = ("eq15", "free")


@dataclass(frozen=True)
class Catchability:
    """Whether one start can be caught at all, under one plant and rule set.

    Attributes
    ----------
    catchable : bool
        Some admissible input sequence reaches the catch radius before the time limit.
    bound : {"exact", "upper"}
        ``"exact"``: decided exactly (linear plant); ``"upper"``: an outer relaxation
        (nonlinear plant), so ``catchable=False`` is certain and ``True`` only possible.
    earliest_catch_time : float or None
        Time in s of the earliest catch step found (None if not catchable).
    inputs : ndarray (k, 3) or None
        Physical inputs u(0..k-1) of a catching sequence (None if not catchable); for an
        ``"upper"`` bound they belong to the relaxation and need not catch on the plant.
    """

    catchable: bool
    bound: str
    earliest_catch_time: float | None
    inputs: np.ndarray | None = None


@dataclass(frozen=True)
class CatchPlan:
    """One replanning step of a catch planner.

    Attributes
    ----------
    u0 : ndarray (3,)
        Physical input to apply now.
    catch_step : int or None
        Planned catch step k >= 1 counted from now (None where no catch is feasible).
    status : str
        ``"catch"``: a catching plan; ``"closest"``: no catch feasible, the fallback
        objective's plan; ``"fallback"``: the solver failed, a safe input was returned.
    solve_time : float
        Wall time of the solves in s.
    iterations : int
        Solver iterations summed over the solves.
    predicted : ndarray (k + 1, 8) or None
        Predicted states x(0..k) of the plan, where the planner has them.
    """

    u0: np.ndarray
    catch_step: int | None
    status: str
    solve_time: float
    iterations: int
    predicted: np.ndarray | None = None
