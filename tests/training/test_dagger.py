"""DAgger from InterceptMPC: the tiny run improves the imitation loss and aggregates states."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ballcatch_env
from ballcatch_env import BallCatchConfig
from benchmarks.training import main
from benchmarks.training.dagger import DAggerConfig, rollout
from benchmarks.training.experts import ExpertSpec, Labeller
from controllers import InterceptMPC, PPOPolicy


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("dagger") / "run"
    assert main(["--algo", "dagger", "--expert", "intercept", "--dynamics", "linear", "--out", str(out),
                 "--seed", "3", "--set", "iterations=1", "--set", "episodes=8", "--set", "epochs=20",
                 "--set", "eval_episodes=8", "--set", "workers=1", "--set", "net_arch=[32, 32]"]) == 0
    return out


def test_tiny_run_improves_the_imitation_loss_and_aggregates(tiny_run):
    with open(tiny_run / "run.json", encoding="utf-8") as fh:
        run = json.load(fh)
    steps = run["imitation"]
    assert [s["iteration"] for s in steps] == [0, 1]
    for s in steps:
        assert s["loss_after_fit"] < 0.8 * s["loss_before_fit"]
    # Iteration 1's labels are added to iteration 0's: the data set only grows.
    assert steps[1]["labels"] > steps[0]["labels"] >= 8
    assert run["algo"] == "dagger" and run["timesteps"] == steps[1]["labels"]
    assert (tiny_run / "best_model.zip").is_file() and (tiny_run / "learning_curve.png").is_file()


def test_run_serves_with_ppo_policy_on_clock_observations_only(tiny_run):
    import gymnasium as gym

    policy = PPOPolicy.load(tiny_run)
    assert policy.observe_time and policy.dynamics == "linear"
    env = gym.make("BallCatch-v0", observe_time=True)
    obs, _ = env.reset(seed=0)
    a, _ = policy.predict(obs)
    assert a.shape == (3,) and np.all(np.abs(a) <= 1)
    assert policy.predict(np.stack([obs, obs]))[0].shape == (2, 3)
    with pytest.raises(ValueError, match="observe_time=True"):
        policy.predict(obs[:8])


def test_rollout_records_steps_left_exactly():
    config = BallCatchConfig()
    seen = []

    def act(obs, steps_left):
        seen.append((obs[:, 8].copy(), steps_left.copy()))
        return np.zeros((len(obs), 3), dtype=np.float32)

    states, left = rollout(config, act, 3, seed=0)
    assert states.shape[1] == 9 and len(states) == len(left)
    for clock, steps in seen:
        np.testing.assert_allclose(clock, steps * config.dt, atol=1e-6)
    assert left.max() == config.max_episode_steps and left.min() >= 1


def test_labels_are_the_planner_over_the_steps_left_on_any_worker_count():
    config = BallCatchConfig()
    env = ballcatch_env.BallCatchVectorEnv(num_envs=6)
    obs, _ = env.reset(seed=1)
    left = np.array([30, 20, 10, 5, 2, 1])
    spec = ExpertSpec("intercept", config, 0.0)
    with Labeller(spec, workers=1) as one, Labeller(spec, workers=2) as two:
        a1, a2 = one(obs, left), two(obs, left)
    np.testing.assert_array_equal(a1, a2)
    ref = InterceptMPC(env.model, selection="earliest")  # the DAgger expert's selection
    u = ref.label(obs, left)
    np.testing.assert_allclose(a1, np.clip(env.model.to_normalized(u), -1, 1))
    # The first step of a fresh episode: label() with the full episode equals predict().
    np.testing.assert_allclose(a1[0], ref.predict(obs[0], episode_start=True)[0], atol=1e-6)


def test_bad_settings_are_refused(tmp_path):
    with pytest.raises(ValueError, match="episodes"):
        DAggerConfig(episodes=0)
    with pytest.raises(ValueError, match="margin"):
        ExpertSpec("intercept", BallCatchConfig(), 0.7)
    with pytest.raises(ValueError):
        ExpertSpec("oracle", BallCatchConfig())
    with pytest.raises(SystemExit):
        main(["--algo", "dagger", "--out", str(tmp_path / "x"), "--set", "epochz=3"])


def test_a_run_continues_from_a_previous_runs_labels(tiny_run, tmp_path):
    """``dataset=``: the previous labels are the aggregate's start (no expert rollouts again);
    the new iteration adds the states the learner visits."""
    from benchmarks.training.dagger import load_dataset

    prev, left, labels = load_dataset(tiny_run / "dataset.npz")
    out = tmp_path / "more"
    assert main(["--algo", "dagger", "--expert", "intercept", "--dynamics", "linear", "--out", str(out),
                 "--seed", "3", "--set", "iterations=1", "--set", "episodes=4", "--set", "epochs=5",
                 "--set", "eval_episodes=4", "--set", "workers=1", "--set", "net_arch=[32, 32]",
                 "--set", "wide_fraction=1.0", "--set", f"dataset={tiny_run / 'dataset.npz'}"]) == 0
    steps = json.loads((out / "run.json").read_text())["imitation"]
    assert steps[0]["labels"] == len(prev) and steps[0]["expert_fallbacks"] == 0
    assert steps[1]["labels"] > len(prev)
    obs, _, new_labels = load_dataset(out / "dataset.npz")
    np.testing.assert_array_equal(obs[:len(prev)], prev.astype(np.float32))
    np.testing.assert_array_equal(new_labels[:len(prev)], labels.astype(np.float32))


def test_wide_fraction_and_dataset_are_checked(tmp_path):
    with pytest.raises(ValueError, match="wide_fraction"):
        DAggerConfig(wide_fraction=1.5)
    with pytest.raises(ValueError, match="dataset"):
        DAggerConfig(dataset=str(tmp_path / "none.npz"))
    from benchmarks.training.dagger import load_dataset

    np.savez(tmp_path / "bad.npz", observations=np.zeros((3, 8)), labels=np.zeros((3, 3)),
             steps_left=np.ones(3))
    with pytest.raises(ValueError, match="clock"):
        load_dataset(tmp_path / "bad.npz")
