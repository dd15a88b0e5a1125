"""A trained stable-baselines3 PPO agent behind the controllers' ``predict`` interface.

Security note: a stable-baselines3 model zip and a ``VecNormalize`` ``.pkl`` are
partly pickled Python objects, and unpickling can run arbitrary code.
:meth:`PPOPolicy.load` only ever opens the agents shipped in ``controllers/agents/``
or the exact path its caller names; it never searches for or downloads files. Load
only files you trust (ones you trained yourself or the shipped ones).
"""

from __future__ import annotations

import json
import logging
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ballcatch_env import BallCatchConfig, Dynamics, linear_model

from .base import Controller, as_observations, model_observation_limit

__all__ = ["AGENTS_DIR", "SHIPPED_AGENTS", "PPOPolicy"]

logger = logging.getLogger(__name__)

#: Directory of the shipped agents.
AGENTS_DIR = Path(__file__).resolve().parent / "agents"
#: Shipped agent names and the plant (``dynamics``) each was trained on.
#: Shipped agent name -> plant. The ``-eq15`` agents were trained under the env's
#: ``constraint_mode="penalize"`` to keep the paper's eq. 15, the ``-distilled`` ones by DAgger
#: from InterceptMPC (they read ``observe_time=True`` observations), the ``-lagrangian`` ones
#: by PPO-Lagrangian (see ``agents/README.md``).
SHIPPED_AGENTS = {"default": "linear", "nonlinear": "nonlinear", "linear-eq15": "linear",
                  "nonlinear-eq15": "nonlinear", "linear-distilled": "linear",
                  "nonlinear-distilled": "nonlinear", "linear-lagrangian": "linear"}

_NORM_SUFFIX = "_vecnormalize.pkl"


_UNREADABLE = (pickle.UnpicklingError, EOFError, AttributeError, ImportError, IndexError, KeyError,
               TypeError, ValueError, RuntimeError, zipfile.BadZipFile, UnicodeDecodeError)


#: The agent zip a run directory stands for, first found: rl-baselines3-zoo's final agent,
#: ballcatch-train's final agent, then its best evaluation's (a run interrupted before its end).
RUN_DIR_AGENTS = ("BallCatch-v0.zip", "model.zip", "best_model.zip")


def run_dir_agent(path: Path) -> Path | None:
    """The agent zip of run directory ``path`` (:data:`RUN_DIR_AGENTS`), or None. The one rule
    ``PPOPolicy.load(RUN_DIR)`` and the benchmark's ``--policy RUN_DIR`` follow."""
    return next((path / n for n in RUN_DIR_AGENTS if (path / n).is_file()), None)


def load_sb3_zip(zip_path: Path, **kwargs: Any) -> Any:
    """``stable_baselines3.PPO.load(zip_path, **kwargs)``, logged (the zip holds pickled parts,
    and unpickling runs the code they hold: load only files you trust); a zip it cannot
    read raises ValueError naming the file."""
    from stable_baselines3 import PPO

    logger.info("loading the PPO zip %s (it holds pickled parts: loading runs the code in them)", zip_path)
    try:
        return PPO.load(zip_path, **kwargs)
    except _UNREADABLE as exc:
        raise ValueError(f"{zip_path} is not a readable stable-baselines3 PPO zip "
                         f"({type(exc).__name__}: {exc})") from None


def read_vecnormalize(norm_path: Path) -> dict[str, Any]:
    """The observation statistics of a VecNormalize pickle, as :class:`PPOPolicy`'s keywords
    ``obs_mean``, ``obs_var``, ``clip_obs``, ``epsilon``.

    Unpickling runs whatever code the file holds: the path is logged, and only files you
    trust should be loaded. Raises ValueError naming the file when it is not a readable
    VecNormalize pickle or holds no observation statistics.
    """
    logger.info("loading the VecNormalize pickle %s (loading a pickle runs the code in it)", norm_path)
    try:
        with open(norm_path, "rb") as fh:
            vecnorm = pickle.load(fh)
    except _UNREADABLE as exc:
        raise ValueError(f"{norm_path} is not a readable VecNormalize pickle ({type(exc).__name__}: {exc})") \
            from None
    rms = getattr(vecnorm, "obs_rms", None)
    if rms is None:
        raise ValueError(f"{norm_path} holds no VecNormalize observation statistics")
    mean, var = (rms.mean, rms.var) if getattr(vecnorm, "norm_obs", True) else (None, None)
    return {"obs_mean": mean, "obs_var": var, "clip_obs": getattr(vecnorm, "clip_obs", 10.0),
            "epsilon": getattr(vecnorm, "epsilon", 1e-8)}


class PPOPolicy(Controller):
    """A PPO agent mapping ``BallCatch-v0`` observations to normalized actions.

    Build it with :meth:`load`. The agent was trained on observations normalized by
    ``VecNormalize``; :meth:`predict` applies the same saved (frozen) statistics to
    raw env observations, so it plugs into the env directly, like the model-based
    controllers.

    Parameters
    ----------
    agent : stable_baselines3.PPO
        The trained model.
    obs_mean, obs_var : array_like of shape (8,) or (9,), optional
        Observation normalization statistics; None for an agent trained on raw
        observations.
    clip_obs : float
        Normalized observations are clipped to [-clip_obs, clip_obs].
    epsilon : float
        Added to the variance before the square root, as ``VecNormalize`` does.
    dynamics : {"linear", "nonlinear"}
        Plant the agent was trained on (informational; the action map is the same).
    metadata : dict, optional
        Training record (command, steps, evaluation), when one was found.

    Attributes
    ----------
    agent : stable_baselines3.PPO
        From :meth:`load`, without a torch optimizer unless ``trainable=True``.
    model : ballcatch_env.LinearModel
        The env's model, for the action map (``control`` returns physical inputs).
    dynamics : str
    observe_time : bool
        The agent reads ``observe_time`` observations (9,): the 8 states and the time left.
        It refuses the other shape (a clock it never saw, or one it needs and lacks).
    metadata : dict
    source : Path or None
        The model zip the policy was loaded from.
    """

    def __init__(self, agent: Any, obs_mean: Any = None, obs_var: Any = None, clip_obs: float = 10.0,
                 epsilon: float = 1e-8, dynamics: str = "linear", metadata: dict[str, Any] | None = None,
                 ) -> None:
        from stable_baselines3.common.base_class import BaseAlgorithm

        if not isinstance(agent, BaseAlgorithm):
            raise TypeError(f"agent must be a stable-baselines3 model, got {type(agent).__name__}")
        if agent.observation_space.shape not in ((8,), (9,)) or agent.action_space.shape != (3,):
            raise ValueError(f"agent must map (8,) or (9,) (observe_time) observations to (3,) actions, "
                             f"got {agent.observation_space.shape} -> {agent.action_space.shape}")
        width = agent.observation_space.shape[0]
        Dynamics.parse(dynamics, "dynamics")
        if (obs_mean is None) != (obs_var is None):
            raise ValueError("give both obs_mean and obs_var, or neither")
        if obs_mean is not None:
            obs_mean = np.asarray(obs_mean, dtype=np.float64)
            obs_var = np.asarray(obs_var, dtype=np.float64)
            if obs_mean.shape != (width,) or obs_var.shape != (width,):
                raise ValueError(f"obs_mean and obs_var must have the agent's shape ({width},), got "
                                 f"{obs_mean.shape} and {obs_var.shape}")
            if not (np.isfinite(obs_mean).all() and np.isfinite(obs_var).all() and (obs_var >= 0).all()):
                raise ValueError("obs_mean must be finite and obs_var finite and >= 0")
        if not (isinstance(clip_obs, (int, float)) and clip_obs > 0):
            raise ValueError(f"clip_obs must be > 0, got {clip_obs!r}")
        self.agent = agent
        self.observe_time = width == 9
        self.obs_mean = obs_mean
        self.obs_std = None if obs_var is None else np.sqrt(obs_var + float(epsilon))
        self.clip_obs = float(clip_obs)
        self.dynamics = dynamics
        self.metadata = dict(metadata or {})
        self.model = linear_model(BallCatchConfig(dynamics=dynamics))
        self.source: Path | None = None

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(cls, name_or_path: str | Path = "default", device: str = "cpu", trainable: bool = False,
             ) -> PPOPolicy:
        """Load a shipped agent or one the caller trained.

        Parameters
        ----------
        name_or_path : str or Path
            ``"default"``: the shipped agent for the default env (linear plant);
            ``"nonlinear"``: the shipped agent for ``dynamics="nonlinear"``;
            ``"linear-eq15"``, ``"nonlinear-eq15"``: agents trained to keep eq. 15
            (``constraint_mode="penalize"``); ``"linear-distilled"``, ``"nonlinear-distilled"``
            (DAgger from InterceptMPC, ``observe_time`` observations) and
            ``"linear-lagrangian"``, ``"nonlinear-lagrangian"``. Anything else is a path: a run directory
            written by ``ballcatch-train`` (its final ``model.zip``) or a model zip,
            whose normalization statistics are read from ``<stem>_vecnormalize.pkl``
            beside it.
        device : str
            Torch device for the network.
        trainable : bool
            Build the agent's torch optimizer, so that ``policy.agent`` can go on
            training or be saved. By default it gets a stand-in instead: stable-baselines3
            builds the optimizer on load, and a process's first torch optimizer imports
            ``torch._dynamo`` (~0.8 s, 40 % of the load) for nothing inference needs.
            Predictions are the same either way.

        Returns
        -------
        PPOPolicy

        Raises
        ------
        ValueError
            If the path does not exist, is not a run directory or zip, the zip is not
            a stable-baselines3 model (not a zip archive, or without its ``data`` and
            ``policy.pth`` members), or it has no readable ``<stem>_vecnormalize.pkl``
            beside it.
        TypeError
            If ``name_or_path`` is neither a str nor a path.

        Notes
        -----
        Loading unpickles parts of the zip and the ``.pkl``: only the shipped files
        and the path given here are opened. Load only files you trust.
        """
        if not isinstance(name_or_path, (str, Path)):
            raise TypeError(f"name_or_path must be a str or Path, got {type(name_or_path).__name__}")
        if isinstance(name_or_path, str) and name_or_path in SHIPPED_AGENTS:
            zip_path = AGENTS_DIR / f"{name_or_path}.zip"
            if not zip_path.is_file():
                raise ValueError(f"shipped agent {name_or_path!r} is missing ({zip_path})")
            dynamics = SHIPPED_AGENTS[name_or_path]
        else:
            path = Path(name_or_path)
            if path.is_dir():
                zip_path = run_dir_agent(path)
                if zip_path is None:
                    raise ValueError(f"{str(path)!r} is not a training run directory (none of "
                                     f"{', '.join(RUN_DIR_AGENTS)})")
            elif path.is_file() and path.suffix == ".zip":
                zip_path = path
            elif path.is_file():
                raise ValueError(f"{str(path)!r} is not a model zip")
            else:
                raise ValueError(f"no agent {str(name_or_path)!r}: not a shipped name "
                                 f"{tuple(SHIPPED_AGENTS)} nor an existing path")
            dynamics = None
        norm_path = zip_path.with_name(zip_path.stem + _NORM_SUFFIX)
        if not norm_path.is_file():
            raise ValueError(f"{str(zip_path)!r} has no observation normalization beside it "
                             f"({norm_path.name})")
        _check_model_zip(zip_path)
        metadata = _read_metadata(zip_path)
        if dynamics is None:
            dynamics = metadata.get("dynamics", "linear")
        # The schedules are only needed to continue training; do not unpickle them.
        custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
        if not isinstance(trainable, bool):
            raise TypeError(f"trainable must be a bool, got {type(trainable).__name__}")
        if not trainable:
            from stable_baselines3.common.save_util import json_to_data

            # Only the saved policy_kwargs (the network), without loading the weights twice.
            try:
                with zipfile.ZipFile(zip_path) as archive:
                    data = json_to_data(archive.read("data").decode(), custom_objects=custom)
            except (ValueError, UnicodeDecodeError) as exc:
                raise ValueError(f"{str(zip_path)!r}: its 'data' member is not stable-baselines3's "
                                 f"JSON ({exc})") from None
            kwargs = dict(data.get("policy_kwargs") or {})
            custom["policy_kwargs"] = {**kwargs, "optimizer_class": _InferenceOnlyOptimizer}
        agent = load_sb3_zip(zip_path, device=device, custom_objects=custom)
        policy = cls(agent, **read_vecnormalize(norm_path), dynamics=dynamics, metadata=metadata)
        policy.source = zip_path
        logger.debug("loaded PPO agent %s (%s plant)", zip_path, dynamics)
        return policy

    # --------------------------------------------------------------- inference
    def normalize(self, states: np.ndarray) -> np.ndarray:
        """Apply the saved observation normalization to validated observations (n, 8) or (n, 9)."""
        if self.obs_mean is None:
            return states.astype(np.float32)
        z = np.clip((states - self.obs_mean) / self.obs_std, -self.clip_obs, self.clip_obs)
        return z.astype(np.float32)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Normalized actions for raw observations (w,) -> (3,) or (n, w) -> (n, 3).

        Parameters
        ----------
        observation : array_like of shape (w,) or (n, w)
            Raw ``BallCatch-v0`` observations (physical units); w = 9 for an agent trained
            with ``observe_time=True`` (:attr:`observe_time`), else 8.
        state, episode_start
            Accepted for stable-baselines3 compatibility; the MLP policy has no
            memory. ``state`` is returned unchanged.
        deterministic : bool
            The mean action (True) or a sample from the policy's Gaussian.

        Returns
        -------
        actions : ndarray of float32, shape (3,) or (n, 3), in [-1, 1]
        state
            The ``state`` argument.

        Raises
        ------
        ValueError
            On NaN, inf or a wrong shape (an 8-entry observation for a clock agent, or
            the reverse: the message says which env setting the agent needs).
        """
        states, batched = self._observations(observation)
        actions, _ = self.agent.predict(self.normalize(states), deterministic=bool(deterministic))
        actions = np.clip(np.asarray(actions, dtype=np.float32).reshape(len(states), 3), -1.0, 1.0)
        return (actions if batched else actions[0]), state

    def _observations(self, observation: Any) -> tuple[np.ndarray, bool]:
        width = 9 if self.observe_time else 8
        try:
            return as_observations(observation, (width,), model_observation_limit(self.model))
        except ValueError as exc:
            other = 8 if self.observe_time else 9
            if np.shape(observation)[-1:] == (other,):
                need = "observe_time=True" if self.observe_time else "observe_time=False (the default)"
                raise ValueError(f"this agent was trained on ({width},) observations: make its env "
                                 f"with {need}; got shape {np.shape(observation)}") from None
            raise exc

    def control(self, x: Any) -> np.ndarray:
        """Physical input (3,) of the deterministic policy for one observation of the agent's shape."""
        states, batched = self._observations(x)
        if batched:
            raise ValueError(f"control takes one observation, got shape {np.shape(x)}")
        return self.control_batch(states)[0]

    def control_batch(self, x: np.ndarray) -> np.ndarray:
        """Physical inputs (n, 3) of the deterministic policy for validated observations (n, w)."""
        actions, _ = self.predict(x)
        return self.model.to_physical(actions)

    def __repr__(self) -> str:
        src = self.source.name if self.source is not None else None
        return f"PPOPolicy(source={src!r}, dynamics={self.dynamics!r}, observe_time={self.observe_time})"


class _InferenceOnlyOptimizer:
    """Stands in for the torch optimizer of an agent loaded for inference (see ``trainable``).

    It accepts the saved optimizer state on load and refuses everything else with an
    error that says how to load a trainable agent.
    """

    def __init__(self, params: Any, **kwargs: Any) -> None:
        pass

    def load_state_dict(self, state_dict: Any, strict: bool = True) -> None:
        pass

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        raise RuntimeError(f"this PPO agent was loaded for inference only (its optimizer has no {name!r}); "
                           "load it with PPOPolicy.load(..., trainable=True) to train or save it")


_MODEL_MEMBERS = ("data", "policy.pth")  # what stable-baselines3's save writes and load reads


def _check_model_zip(zip_path: Path) -> None:
    """Refuse a file that is not a stable-baselines3 model zip, naming it and what is missing."""
    try:
        with zipfile.ZipFile(zip_path) as archive:
            names = set(archive.namelist())
    except (zipfile.BadZipFile, OSError) as exc:
        raise ValueError(f"{str(zip_path)!r} is not a zip archive, so not a stable-baselines3 model "
                         f"({exc})") from None
    missing = [m for m in _MODEL_MEMBERS if m not in names]
    if missing:
        raise ValueError(f"{str(zip_path)!r} is not a stable-baselines3 model zip: it lacks "
                         f"{', '.join(repr(m) for m in missing)} (holds {len(names)} members)")


def _read_metadata(zip_path: Path) -> dict[str, Any]:
    """The shipped ``<stem>.json`` or a run directory's ``run.json``, if there is one."""
    for candidate in (zip_path.with_suffix(".json"), zip_path.parent / "run.json"):
        if candidate.is_file():
            try:
                with open(candidate, encoding="utf-8") as fh:
                    data = json.load(fh)
            except (OSError, json.JSONDecodeError) as exc:
                logger.warning("ignoring unreadable metadata %s: %s", candidate, exc)
                continue
            if isinstance(data, dict):
                return data
    return {}
