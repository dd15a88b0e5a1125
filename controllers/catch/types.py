"""Result types shared by the catch programs, the ceiling and the intercept controller."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch_env import Option
from ballcatch_env.checks import is_real

__all__ = ["RULE_SETS", "UNCERTAINTY_K", "CatchChoice", "CatchPlan", "Catchability", "RuleSet", "Tightening"]


class RuleSet(Option):
    """The rules a catch plan keeps.

    ``EQ15`` (``"eq15"``): the input box and the paper's state box (eq. 15) on x(1..k);
    ``FREE`` (``"free"``): the input box and the env's failure bounds only.
    """

    EQ15 = "eq15"
    FREE = "free"


#: The rule-set names, ``("eq15", "free")``.
RULE_SETS = RuleSet.values()
#: Default multiple of the state estimate's standard deviation a planner tightens by (about
#: 95 % of a Gaussian error per component).
UNCERTAINTY_K = 2.0


class CatchChoice(Option):
    """How a catch planner chooses among catching plans.

    ``GENTLE``: the contact, not only the touch: the lowest relative speed at contact, with
    margins on the radius (and, on the linear plant, in time) where the episode allows.
    ``TOUCH``: the earlier rule: any contact within the radius (the linear planner's lowest
    contact speed on the plan radius, the nonlinear planner's first plan within reach).
    """

    GENTLE = "gentle"
    TOUCH = "touch"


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


@dataclass(frozen=True)
class Tightening:
    """Margins a catch planner takes off eq. 15's bounds and off the catch radius.

    Attributes
    ----------
    vx, vy : float
        Off |v_x|, |v_y| <= v_max (m/s).
    theta, phi : float
        Off |theta|, |phi| <= tilt_max (rad).
    radius : float
        Off the catch radius the plan aims at (m).

    Margins add (``a + b``). :meth:`from_std` builds them from a state estimate's standard
    deviation.
    """

    vx: float = 0.0
    vy: float = 0.0
    theta: float = 0.0
    phi: float = 0.0
    radius: float = 0.0

    #: State components (of x = [p, v, theta, phi]) the margins apply to.
    COMPONENTS = (3, 4, 6, 7)

    def __post_init__(self) -> None:
        for name in ("vx", "vy", "theta", "phi", "radius"):
            v = getattr(self, name)
            if not is_real(v, numpy_scalars=False) or not np.isfinite(v) or v < 0:
                raise ValueError(f"margin {name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def from_std(cls, std: np.ndarray, k: float = UNCERTAINTY_K) -> Tightening:
        """k times the standard deviations ``std`` (8,) of the state estimate.

        Eq. 15's four bounds get k std of their own component; the radius gets
        k |std(p)| (the Euclidean norm of the position's three deviations).
        """
        std = np.asarray(std, dtype=np.float64)
        if std.shape != (8,) or not np.isfinite(std).all() or np.any(std < 0):
            raise ValueError(f"std must be 8 finite numbers >= 0, got {std!r}")
        if not is_real(k, numpy_scalars=False) or not np.isfinite(k) or k < 0:
            raise ValueError(f"k must be a finite number >= 0, got {k!r}")
        return cls(float(k * std[3]), float(k * std[4]), float(k * std[6]), float(k * std[7]),
                   float(k * np.linalg.norm(std[0:3])))

    def __add__(self, other: Tightening) -> Tightening:
        if not isinstance(other, Tightening):
            return NotImplemented
        return Tightening(self.vx + other.vx, self.vy + other.vy, self.theta + other.theta,
                          self.phi + other.phi, self.radius + other.radius)

    @property
    def is_zero(self) -> bool:
        return self == Tightening()

    @property
    def state(self) -> np.ndarray:
        """The four bound margins as an (8,) vector over the state's components."""
        out = np.zeros(8)
        out[list(self.COMPONENTS)] = (self.vx, self.vy, self.theta, self.phi)
        return out
