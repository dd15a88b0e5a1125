"""Run CleanRL's gymnasium-0.29 scripts on gymnasium 1.x, unchanged, and a native vector variant.

CleanRL's single-file scripts (e.g. ``cleanrl/ppo_continuous_action.py``) pin gymnasium
0.29. On gymnasium 1.x, as they are, they break in two places:

- ``gym.wrappers.TransformObservation(env, f)``: 1.x requires the observation space as a
  third argument (a TypeError);
- the logging loop reads ``infos["final_info"]`` as 0.29's per-sub-env array of info
  dicts. In 1.x's default autoreset mode (``NEXT_STEP``) there is no ``final_info`` and
  the script logs no episode; with ``SAME_STEP`` it is a dict of batched arrays and the
  loop fails on its keys (``string indices must be integers``).

:func:`gymnasium_029` patches exactly these two names of ``gymnasium`` for the duration of
a ``with`` block: ``TransformObservation`` takes the space as optional, and
``gym.vector.SyncVectorEnv`` runs in ``SAME_STEP`` mode (0.29's autoreset) behind
:class:`LegacyInfos`, which hands out ``final_info`` and ``final_observation`` as 0.29
did. ``python -m ballcatch_env.cleanrl SCRIPT [ARGS]`` runs a script inside it::

    python -m ballcatch_env.cleanrl ppo_continuous_action.py --env-id ballcatch_env:BallCatch-v0

:func:`native_vector_envs` builds the native vector env with the script's wrappers (their
vector versions) and episode statistics, behind :class:`LegacyInfos`; replacing the
script's ``envs = gym.vector.SyncVectorEnv(...)`` line with a call to it is the one edit
that variant takes.
"""

from __future__ import annotations

import argparse
import os
import runpy
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorWrapper
from gymnasium.wrappers import TransformObservation

__all__ = ["LegacyInfos", "gymnasium_029", "main", "native_vector_envs", "sub_env_info"]

ENV_ID = "ballcatch_env:BallCatch-v0"


def sub_env_info(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Sub-env ``i``'s entries of a gymnasium 1.x batched info dict (``_key`` masks honoured)."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info.get("_" + key)
        if mask is not None and not mask[i]:
            continue
        out[key] = sub_env_info(value, i) if isinstance(value, dict) else value[i]
    return out


class LegacyInfos(VectorWrapper):
    """A vector env whose step infos also carry gymnasium 0.29's final entries.

    On a step where sub-envs end, ``infos["final_info"]`` is an object array with, per
    sub-env, its last step's info dict (``None`` where it did not end), and
    ``infos["final_observation"]`` likewise its last observation; ``_final_info`` and
    ``_final_observation`` are the masks. Episode statistics of a vector
    ``RecordEpisodeStatistics`` (``infos["episode"]``) are put into those dicts too.
    The other keys stay as gymnasium 1.x gives them. ``SAME_STEP`` autoreset is 0.29's;
    under ``NEXT_STEP`` (what gymnasium's vector normalization wrappers need) the step
    after an episode's end is the reset, which the script then sees as one more step.

    Raises
    ------
    ValueError
        If ``env`` autoresets in neither ``SAME_STEP`` nor ``NEXT_STEP`` mode.
    """

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        super().__init__(env)
        self.mode = AutoresetMode(env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP))
        if self.mode not in (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP):
            raise ValueError(f"LegacyInfos needs autoreset_mode SAME_STEP or NEXT_STEP, got {self.mode!r}")

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, infos = self.env.step(actions)
        ended = np.logical_or(terminated, truncated)
        if ended.any():
            same_step = self.mode == AutoresetMode.SAME_STEP
            final_info = np.full(self.num_envs, None, dtype=object)
            final_obs = np.full(self.num_envs, None, dtype=object)
            last = infos.get("final_info", {}) if same_step else infos
            for i in np.flatnonzero(ended).tolist():
                sub = sub_env_info({k: v for k, v in last.items() if k not in _LEGACY_KEYS}, i)
                if "episode" in infos and infos["_episode"][i]:
                    sub["episode"] = sub_env_info(infos["episode"], i)
                final_info[i] = sub
                final_obs[i] = infos["final_obs"][i] if same_step else obs[i]
            infos = {**infos, "final_info": final_info, "_final_info": ended.copy(),
                     "final_observation": final_obs, "_final_observation": ended.copy()}
        return obs, reward, terminated, truncated, infos


_LEGACY_KEYS = frozenset({"final_info", "_final_info", "final_obs", "_final_obs"})


class _TransformObservation(TransformObservation):
    """gymnasium 1.x's ``TransformObservation`` with 0.29's signature (the space optional)."""

    def __init__(self, env: gym.Env, func: Callable[[Any], Any], observation_space: Any = None) -> None:
        super().__init__(env, func, observation_space)


def _sync_same_step(env_fns: Sequence[Callable[[], gym.Env]], **kwargs: Any) -> LegacyInfos:
    """``gym.vector.SyncVectorEnv`` as a 0.29 script expects it: same-step autoreset, 0.29 infos."""
    kwargs.setdefault("autoreset_mode", AutoresetMode.SAME_STEP)
    return LegacyInfos(SyncVectorEnv(env_fns, **kwargs))


@contextmanager
def gymnasium_029() -> Iterator[None]:
    """Within the block, ``gym.wrappers.TransformObservation`` and ``gym.vector.SyncVectorEnv``
    behave as a gymnasium 0.29 script needs (module docstring); restored afterwards."""
    import ballcatch_env  # noqa: F401 - registers BallCatch-v0

    gym.wrappers.TransformObservation, gym.vector.SyncVectorEnv = _TransformObservation, _sync_same_step
    try:
        yield
    finally:
        gym.wrappers.TransformObservation, gym.vector.SyncVectorEnv = TransformObservation, SyncVectorEnv


def native_vector_envs(num_envs: int, gamma: float = 0.99, env_id: str = ENV_ID, clip: float = 10.0,
                       **env_kwargs: Any) -> LegacyInfos:
    """The native vector env with the wrappers of CleanRL's ``make_env``, for its scripts.

    ``BallCatch-v0``'s ``vector_entry_point`` in ``NEXT_STEP`` mode (gymnasium's vector
    ``NormalizeObservation`` takes no other), wrapped (in the
    script's order, by gymnasium's vector wrappers) in ``RecordEpisodeStatistics``,
    ``ClipAction``, ``NormalizeObservation``, observation clipping to +-``clip``,
    ``NormalizeReward(gamma)`` and reward clipping, then :class:`LegacyInfos`, so the
    script's logging loop sees each episode's ``info["episode"]``.

    Parameters
    ----------
    num_envs : int
    gamma : float
        The script's discount factor (``args.gamma``), for the reward normalization.
    env_id : str
        A registered id whose ``vector_entry_point`` to use.
    clip : float
        Bound of the observation and reward clipping (the script's 10).
    **env_kwargs
        Fields of :class:`ballcatch_env.BallCatchConfig`.
    """
    from gymnasium.wrappers import vector as vw

    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.NEXT_STEP, **env_kwargs)
    envs = vw.RecordEpisodeStatistics(envs)
    envs = vw.ClipAction(envs)
    envs = vw.NormalizeObservation(envs)
    envs = vw.TransformObservation(envs, lambda obs: np.clip(obs, -clip, clip))
    envs = vw.NormalizeReward(envs, gamma=gamma)
    envs = vw.TransformReward(envs, lambda reward: np.clip(reward, -clip, clip))
    return LegacyInfos(envs)


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m ballcatch_env.cleanrl SCRIPT [ARGS]``: run a CleanRL script in :func:`gymnasium_029`."""
    parser = argparse.ArgumentParser(
        prog="python -m ballcatch_env.cleanrl",
        description="Run a CleanRL script written for gymnasium 0.29 on gymnasium 1.x, unchanged: "
                    "TransformObservation takes its space as optional, and SyncVectorEnv autoresets in "
                    "the same step and hands out final_info per sub-env, as in 0.29. Pass the env as "
                    f"--env-id {ENV_ID}.")
    parser.add_argument("script", help="path of the CleanRL script, e.g. ppo_continuous_action.py")
    parser.add_argument("args", nargs=argparse.REMAINDER, help="the script's own arguments")
    ns = parser.parse_args(argv)
    if not os.path.isfile(ns.script):
        parser.error(f"no script at {ns.script!r}")
    argv_saved = sys.argv
    sys.argv = [ns.script, *ns.args]
    try:
        with gymnasium_029():
            runpy.run_path(ns.script, run_name="__main__")
    finally:
        sys.argv = argv_saved


if __name__ == "__main__":
    main()
