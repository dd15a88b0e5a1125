"""BallCatch: a Gymnasium env for quadrotor ball catching in the paper's relative frame.

Importing the package registers ``BallCatch-v0`` (with a native vector entry point)::

    import gymnasium as gym, ballcatch_env
    env = gym.make("BallCatch-v0", dynamics="nonlinear")
    envs = gym.make_vec("BallCatch-v0", num_envs=4096, vectorization_mode="vector_entry_point")
"""

from gymnasium.envs.registration import register, registry

from .config import CONSTRAINT_MODES, CONSTRAINT_PRESETS, DYNAMICS, BallCatchConfig
from .dynamics import linear_step, nonlinear_step, segment_approach, thrust_acceleration
from .env import OPTION_KEYS, BallCatchEnv, observation_limit
from .model import INPUT_NAMES, STATE_NAMES, LinearModel, linear_model
from .options import ConstraintMode, ConstraintPreset, Dynamics, Option
from .rules import start_state
from .vector_env import BallCatchVectorEnv

__all__ = [
    "BallCatchConfig", "BallCatchEnv", "BallCatchVectorEnv", "LinearModel", "linear_model",
    "linear_step", "nonlinear_step", "segment_approach", "thrust_acceleration", "OPTION_KEYS",
    "STATE_NAMES", "INPUT_NAMES", "start_state", "CONSTRAINT_PRESETS", "CONSTRAINT_MODES",
    "DYNAMICS", "ENV_ID", "__version__", "observation_limit", "ConstraintMode", "ConstraintPreset",
    "Dynamics", "Option",
]

__version__ = "0.1.0"
ENV_ID = "BallCatch-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="ballcatch_env.env:BallCatchEnv",
        vector_entry_point="ballcatch_env.vector_env:BallCatchVectorEnv",
        max_episode_steps=BallCatchConfig().max_episode_steps,
    )
