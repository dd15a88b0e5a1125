"""Bad inputs to the newer parts (the safety filter, the robustness sweep, training options) that
gave a NaN action, a silently dropped level or a crash deep inside: each now a clear error or the
promised behaviour (docs/reliability.md, "Bad input")."""

from __future__ import annotations

import re

import numpy as np
import pytest

from ballcatch_env import BallCatchEnv
from benchmarks.success_map.robustness import parse_sweep
from controllers import SafetyFilter


class _Fixed:
    """A policy that returns the same actions whatever it sees."""

    def __init__(self, actions):
        self.actions = actions

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.actions, state


@pytest.mark.parametrize("actions, says", [
    (np.array([np.nan, 0.0, 0.0]), "non-finite"),  # was: a NaN action out, counted as a solver failure
    (np.array([np.inf, 0.0, 0.0]), "non-finite"),  # was: clipped to full thrust without a word
    (np.zeros(2), "shape (2,)"),                   # was: numpy's "cannot reshape array of size 2"
    ("x", "not numbers"),
])
def test_the_safety_filter_refuses_actions_a_policy_should_not_give(actions, says):
    env = BallCatchEnv()
    obs, _ = env.reset(seed=0)
    f = SafetyFilter(_Fixed(actions), env.unwrapped.model)
    with pytest.raises(ValueError, match=re.escape(says)) as info:
        f.predict(obs)
    assert "policy _Fixed" in str(info.value)
    assert f.failures == 0  # the solver did not fail: the policy did


def test_the_safety_filter_still_passes_finite_actions():
    env = BallCatchEnv()
    obs, _ = env.reset(seed=0)
    f = SafetyFilter(_Fixed(np.zeros(3)), env.unwrapped.model)
    action, _ = f.predict(obs)
    assert action.shape == (3,) and np.isfinite(action).all()


@pytest.mark.parametrize("spec", ["obs_noise_std=0:0.2:1", "obs_noise_std=0.2:0.2:2"])
def test_a_sweep_range_that_would_drop_its_end_is_refused(spec):
    """``A:B:1`` with A < B swept A alone, B dropped without a word."""
    with pytest.raises(ValueError, match="need A < B"):
        parse_sweep(spec)
    assert parse_sweep("obs_noise_std=0.1:0.1:1").levels == (0.1,)
    assert parse_sweep("obs_noise_std=0:0.2:3").levels == (0.0, 0.1, 0.2)


def test_training_with_subprocess_envs_runs(tmp_path):
    """``vec_env: subproc`` (a documented choice) crashed: the worker processes did not know the
    env id (gymnasium's NameNotFound inside SB3's worker, then ConnectionResetError)."""
    pytest.importorskip("stable_baselines3")
    from benchmarks.training import train

    tiny = {"n_envs": 2, "n_steps": 256, "batch_size": 128, "n_epochs": 1, "eval_freq": 512,
            "eval_episodes": 2, "policy_kwargs": {"net_arch": [8]}, "vec_env": "subproc"}
    out = train("linear", 512, seed=0, out=tmp_path / "run", overrides=tiny, progress_bar=False)
    assert (out / "model.zip").is_file() and (out / "run.json").is_file()


def test_the_cleanrl_runner_names_a_missing_script(tmp_path, capsys):
    """A missing SCRIPT gave runpy's FileNotFoundError traceback."""
    from ballcatch_env.cleanrl import main

    with pytest.raises(SystemExit) as info:
        main([str(tmp_path / "ppo_continuous_action.py"), "--total-timesteps", "8"])
    assert info.value.code == 2
    assert "no script at" in capsys.readouterr().err
