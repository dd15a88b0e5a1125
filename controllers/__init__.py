"""Controllers for BallCatch-v0 with the stable-baselines3 ``predict`` interface.

The model-based controllers read the state from the observation and plan with
``env.unwrapped.model``; they never touch the env's internals.
"""

from .base import Controller, as_states
from .lqr import PAPER_Q, PAPER_R, LQRController, dlqr

__all__ = ["Controller", "LQRController", "PAPER_Q", "PAPER_R", "as_states", "dlqr"]


def __getattr__(name: str):
    # PPOPolicy pulls in torch and stable-baselines3: import it only when asked for.
    if name == "PPOPolicy":
        from .ppo import PPOPolicy

        return PPOPolicy
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")
