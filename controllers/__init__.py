"""Controllers for BallCatch-v0 with the stable-baselines3 ``predict`` interface.

The model-based controllers read the state from the observation and plan with
``env.unwrapped.model``; they never touch the env's internals.
"""

from .base import ConcurrentUseError, Controller, as_states
from .estimated import Estimated
from .estimator import BallStateEstimator, EstimatorSettings
from .intercept import InterceptInfo, InterceptMPC
from .lqr import PAPER_Q, PAPER_R, LQRController, dlqr
from .mpc import MPCController, SolveInfo
from .safety_filter import FilterInfo, SafetyFilter
from .sets import (
    Polytope,
    TerminalSet,
    admissible_constraints,
    controllability_rank,
    feasible_set_lifted,
    feasible_set_samples,
    lyapunov_decrease,
    maximal_admissible_set,
    terminal_set,
)

__all__ = [
    "BallStateEstimator", "ConcurrentUseError", "Controller", "Estimated", "EstimatorSettings",
    "FilterInfo", "InterceptInfo", "InterceptMPC", "LQRController", "MPCController", "PPOPolicy",
    "PAPER_Q", "PAPER_R", "Polytope", "SafetyFilter",
    "SolveInfo", "TerminalSet", "admissible_constraints", "as_states", "controllability_rank", "dlqr",
    "feasible_set_lifted", "feasible_set_samples", "lyapunov_decrease", "maximal_admissible_set",
    "terminal_set",
]


def __getattr__(name: str):
    # PPOPolicy pulls in torch and stable-baselines3: import it only when asked for.
    if name == "PPOPolicy":
        from .ppo import PPOPolicy

        return PPOPolicy
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")
