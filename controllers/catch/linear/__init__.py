"""Catch planning on the linear plant: the catch program, the exact catch test and the planner."""

from .planner import LinearCatchPlanner
from .program import CatchProgram
from .scan import linear_catchability

__all__ = ["CatchProgram", "LinearCatchPlanner", "linear_catchability"]
