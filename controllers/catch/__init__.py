"""Catch planning: convex tests of whether (and how) a catch is reachable.

The ceiling of the success map (``benchmarks.ceiling``) and the ``InterceptMPC`` controller
share these programs, so the catch test is written once.
"""

from .types import RULE_SETS, Catchability, CatchPlan

__all__ = ["RULE_SETS", "CatchPlan", "Catchability"]
