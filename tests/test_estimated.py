"""Estimated(policy): shapes, dtypes, episode_start, rows, the uncertainty hook; MPC tightening."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ballcatch_env import BallCatchConfig, BallCatchVectorEnv, linear_model
from benchmarks.episodes import run_episodes
from controllers import BallStateEstimator, Estimated, InterceptMPC, LQRController, MPCController


class Recorder:
    """A policy that returns fixed actions and records what it was given."""

    def __init__(self, model):
        self.model = model
        self.calls = []
        self.stds = []
        self.last_info = ["info"]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls.append((np.array(observation), episode_start))
        n = len(observation) if np.ndim(observation) == 2 else None
        a = np.full((n, 3) if n else (3,), 0.25, dtype=np.float32)
        return a, state

    def set_state_uncertainty(self, std):
        self.stds.append(None if std is None else np.array(std))


@pytest.fixture
def model():
    return linear_model(BallCatchConfig())


def test_ideal_world_actions_equal_the_bare_controllers(model):
    lqr = LQRController(model)
    wrapped = Estimated(LQRController(model))
    env = BallCatchVectorEnv(num_envs=4)
    obs, _ = env.reset(seed=3)
    for t in range(10):
        a_bare, _ = lqr.predict(obs)
        a_kf, _ = wrapped.predict(obs, episode_start=t == 0)
        assert a_kf.dtype == a_bare.dtype == np.float32 and a_kf.shape == (4, 3)
        assert np.array_equal(a_kf, a_bare)
        obs, *_ = env.step(a_bare)
    single, _ = Estimated(LQRController(model)).predict(obs[0])
    assert single.shape == (3,) and np.array_equal(single, lqr.predict(obs[0])[0])


def test_benchmark_episodes_equal_in_the_ideal_world(model):
    env = BallCatchVectorEnv(num_envs=6)
    opts = {"p_z0": np.linspace(-1, 1, 6), "p_x0": 0.5, "v_bz": 4.0}
    bare = run_episodes(env, InterceptMPC(model), seed=0, options=opts)
    kf = run_episodes(env, Estimated(InterceptMPC(model)), seed=0, options=opts)
    assert np.array_equal(bare.success, kf.success) and np.array_equal(bare.steps, kf.steps)
    assert np.array_equal(bare.catch_speed, kf.catch_speed, equal_nan=True)


def test_policy_sees_the_observation_dtype_and_shape(model):
    rec = Recorder(model)
    wrapped = Estimated(rec)
    x = np.zeros((2, 8), dtype=np.float32)
    a, _ = wrapped.predict(x, episode_start=True)
    assert rec.calls[-1][0].dtype == np.float32 and rec.calls[-1][0].shape == (2, 8)
    assert a.shape == (2, 3) and a.dtype == np.float32
    wrapped.predict(np.zeros(8, dtype=np.float64), episode_start=True)
    assert rec.calls[-1][0].dtype == np.float64 and rec.calls[-1][0].shape == (8,)
    assert rec.calls[-1][1] is True
    wrapped.predict([0.0] * 8, episode_start=True)  # a list: float64
    assert rec.calls[-1][0].dtype == np.float64
    assert wrapped.last_info == ["info"]


def test_episode_start_restarts_only_the_marked_rows(model):
    wrapped = Estimated(Recorder(model), BallStateEstimator(model, noise_std=0.01))
    x = np.zeros((3, 8))
    wrapped.predict(x, episode_start=True)
    wrapped.predict(x)
    assert [r.estimator.steps for r in wrapped._rows] == [2, 2, 2]
    wrapped.predict(x, episode_start=np.array([False, True, False]))
    assert [r.estimator.steps for r in wrapped._rows] == [3, 1, 3]
    assert list(wrapped.policy.calls[-1][1]) == [False, True, False]  # passed on to the policy
    with pytest.raises(ValueError, match="episode_start"):
        wrapped.predict(x, episode_start=[True, False])


def test_a_jump_without_episode_start_starts_a_new_episode(model):
    wrapped = Estimated(Recorder(model), BallStateEstimator(model, noise_std=0.01))
    x = np.zeros((2, 8))
    wrapped.predict(x)
    far = x.copy()
    far[1, 0] = 3.0
    wrapped.predict(far)
    assert [r.estimator.steps for r in wrapped._rows] == [2, 1]
    assert list(wrapped.policy.calls[-1][1]) == [False, True]


def test_a_shrinking_batch_keeps_each_rows_filter(model):
    wrapped = Estimated(Recorder(model), BallStateEstimator(model, noise_std=0.01))
    x = np.zeros((3, 8))
    x[:, 0] = [-2.0, 0.0, 2.0]
    wrapped.predict(x, episode_start=True)
    rows = list(wrapped._rows)
    wrapped.predict(x[[0, 2]])  # the middle episode ended
    assert wrapped._rows == [rows[0], rows[2]] and [r.estimator.steps for r in wrapped._rows] == [2, 2]


def test_the_filters_std_reaches_set_state_uncertainty(model):
    rec = Recorder(model)
    noise = np.array([0.02] * 3 + [0.05] * 3 + [0.01] * 2)
    wrapped = Estimated(rec, BallStateEstimator(model, noise_std=noise))
    wrapped.predict(np.zeros((2, 8)), episode_start=True)
    assert np.allclose(rec.stds[-1], noise)  # the first estimate is the measurement
    wrapped.predict(np.zeros((2, 8)))
    assert (rec.stds[-1] < noise).all() and (rec.stds[-1] > 0).all()


def test_estimated_needs_a_policy_with_predict_and_a_model():
    with pytest.raises(TypeError, match="predict"):
        Estimated(object())

    class NoModel:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros(3), None

    with pytest.raises(TypeError, match="estimator="):
        Estimated(NoModel())
    with pytest.raises(TypeError, match="BallStateEstimator"):
        Estimated(NoModel(), estimator="kf")
    with pytest.raises(ValueError, match="jump_tol"):
        Estimated(LQRController(linear_model(BallCatchConfig())), jump_tol=0)


# ------------------------------------------------------------------ MPC tightening
STATE = np.array([0.5, 0.0, -1.0, 5.9, 0.0, -3.0, 0.51, 0.0])


def test_mpc_without_uncertainty_is_exactly_the_untightened_one(model):
    plain = MPCController(model)
    tight = MPCController(model)
    u_plain = plain.control(STATE)
    for std in (None, np.zeros(8)):
        tight.set_state_uncertainty(std)
        assert np.array_equal(tight.control(STATE), u_plain)
        untimed = [dataclasses.replace(i, solve_time=0.0) for i in (tight.last_info[0], plain.last_info[0])]
        assert untimed[0] == untimed[1]


def test_mpc_tightening_keeps_k_stds_off_the_bounds(model):
    std = np.array([0.0, 0.0, 0.0, 0.05, 0.05, 0.0, 0.005, 0.005])
    x0 = np.array([-3.0, 0.0, 1.0, 4.0, 0.0, 0.0, 0.5, 0.0])  # the plain MPC's x(1) rides the tilt bound
    bound = model.x_max[6]
    plain = model.step(x0, MPCController(model).control(x0))
    assert plain[6] > bound - 1e-6
    mpc = MPCController(model, tightening=2.0)
    mpc.set_state_uncertainty(std)
    x1 = model.step(x0, mpc.control(x0))
    assert not mpc.last_info[0].softened
    assert bound - 2 * std[6] - 1e-3 < x1[6] <= bound - 2 * std[6] + 1e-7
    assert mpc.state_std is not None and np.array_equal(mpc.state_std, std)
    untight = MPCController(model, tightening=0.0)
    untight.set_state_uncertainty(std)
    assert np.array_equal(untight.control(x0), MPCController(model).control(x0))


def test_mpc_tightening_refuses_bad_values(model):
    with pytest.raises(ValueError, match="tightening"):
        MPCController(model, tightening=-1.0)
    mpc = MPCController(model)
    with pytest.raises(ValueError, match="std"):
        mpc.set_state_uncertainty(np.ones(3))
    with pytest.raises(ValueError, match="std"):
        mpc.set_state_uncertainty(-np.ones(8))
