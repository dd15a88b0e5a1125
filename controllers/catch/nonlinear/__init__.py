"""Catch planning on the nonlinear plant: the thrust sets, the point-mass SOCP, its bound and the planner."""

from .cone import cone_catchable
from .planner import NonlinearCatchPlanner

__all__ = ["NonlinearCatchPlanner", "cone_catchable"]
