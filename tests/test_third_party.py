"""The README's "Use it from" recipes, as third-party code calls the env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest


def test_cleanrl_style_sync_vector_env_with_plant_options():
    """CleanRL's gymnasium-1.x scripts build envs by id (no prior import) inside SyncVectorEnv."""

    def make_env(idx):
        def thunk():
            env = gym.make("ballcatch_env:BallCatch-v0", dynamics="nonlinear",
                           constraint_mode="terminate")
            env = gym.wrappers.RecordEpisodeStatistics(env)
            return gym.wrappers.ClipAction(env)
        return thunk

    envs = gym.vector.SyncVectorEnv([make_env(i) for i in range(3)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    obs, _ = envs.reset(seed=1)
    assert obs.shape == (3, 8)
    episodes = 0
    for _ in range(40):
        obs, reward, term, trunc, info = envs.step(envs.action_space.sample())
        final = info.get("final_info", {})  # SAME_STEP: the ended episodes' info
        if "episode" in final:
            episodes += int(final["_episode"].sum())
    assert episodes >= 3
    assert envs.envs[0].unwrapped.config.constraint_mode == "terminate"


def test_sb3_make_vec_env_and_evaluate_policy_with_a_controller():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    import ballcatch_env  # noqa: F401
    import controllers

    venv = make_vec_env("BallCatch-v0", n_envs=2, seed=0, env_kwargs={"p_y0_range": (0.0, 0.0)})
    lqr = controllers.LQRController(venv.get_attr("model")[0])
    mean, std = evaluate_policy(lqr, venv, n_eval_episodes=4)
    assert np.isfinite(mean) and np.isfinite(std)


@pytest.mark.parametrize("mode", ["NextStep", "SameStep", "Disabled"])
def test_make_vec_vector_entry_point_in_each_mode(mode):
    envs = gym.make_vec("BallCatch-v0", num_envs=4, vectorization_mode="vector_entry_point",
                        autoreset_mode=mode, dynamics="nonlinear")
    assert envs.metadata["autoreset_mode"].value == mode
    envs.reset(seed=0)
    for _ in range(5):
        envs.step(np.zeros((4, 3), np.float32))
