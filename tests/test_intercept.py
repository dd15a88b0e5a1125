"""InterceptMPC: the linear-plant catch guarantee, constraints along closed loops, the one-step
prediction, fallbacks, the predict interface, pickling, determinism, episode tracking."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from ballcatch_env import BallCatchConfig, BallCatchEnv, linear_model, start_state
from controllers import InterceptMPC, MPCController
from controllers.catch.linear.planner import LinearCatchPlanner

ENV_KW = {"p_y0_range": (0.0, 0.0)}
CELLS = [(-2.0, 0.0, 3.0), (-4.0, 2.0, 6.0), (-1.0, -1.5, 2.0), (3.0, 1.0, 8.0), (-6.0, 4.0, 10.0),
         (2.0, 2.0, 0.0), (-3.0, -3.0, 4.0), (0.0, 1.0, 5.0)]


@pytest.fixture(scope="module")
def env():
    return BallCatchEnv(**ENV_KW)


@pytest.fixture(scope="module")
def ctrl(env):
    return InterceptMPC(env.model)


def episode(env, ctrl, cell):
    """Run one episode; returns (final info, per-step last_info records, observations)."""
    obs, _ = env.reset(seed=0, options=dict(zip(("p_z0", "p_x0", "v_bz"), cell)))
    ctrl.reset()
    records, observations = [], [obs]
    while True:
        action, _ = ctrl.predict(obs)
        assert action.dtype == np.float32 and action.shape == (3,) and np.all(np.abs(action) <= 1)
        records.append(ctrl.last_info[0])
        obs, _, term, trunc, info = env.step(action)
        observations.append(obs)
        if term or trunc:
            return info, records, observations


def test_a_catch_planned_on_the_first_step_happens(env, ctrl):
    planned = 0
    for cell in CELLS:
        info, records, _ = episode(env, ctrl, cell)
        if records[0].status == "catch":
            planned += 1
            assert info["is_success"] and info["constraint_violations"] == 0, cell
            assert all(r.status == "catch" for r in records)
        else:
            assert not info["is_success"]
        assert [r.episode_step for r in records] == list(range(len(records)))
    assert planned >= 5


def test_constraints_hold_along_closed_loops(env, ctrl):
    """Catching or not, the closed loop keeps eq. 15 and the inputs stay in the box."""
    model = env.model
    for cell in CELLS + [(8.0, 8.0, -2.0), (-8.0, -8.0, 10.0)]:
        info, records, observations = episode(env, ctrl, cell)
        x = np.array(observations)
        assert not np.any(model.state_violation(x, tol=1e-5)), cell
        assert not any(r.fallback for r in records)


def test_one_step_prediction_equals_the_linear_plant(env):
    model = env.model
    planner = LinearCatchPlanner(model)
    for cell in CELLS[:4]:
        obs, _ = env.reset(options=dict(zip(("p_z0", "p_x0", "v_bz"), cell)))
        for _ in range(5):
            plan = planner.plan(obs, 30)
            obs, _, term, trunc, _ = env.step(model.to_normalized(plan.u0).astype(np.float32))
            np.testing.assert_allclose(plan.predicted[1], obs, rtol=1e-6, atol=1e-5)
            np.testing.assert_allclose(model.step(plan.predicted[0], plan.u0), plan.predicted[1], atol=1e-8)
            if term or trunc:
                break
        planner.reset()


def test_fallback_on_an_infeasible_start(env):
    ctrl = InterceptMPC(env.model)
    x = start_state(-1.0, 0.0, 3.0)
    x[3] = 9.0  # |v_x| > v_max: no plan can bring x(1) back inside eq. 15
    action, _ = ctrl.predict(x.astype(np.float32))
    info = ctrl.last_info[0]
    assert info.status == "fallback" and info.fallback and ctrl.fallbacks == 1
    assert action.shape == (3,) and np.all(np.abs(action) <= 1)


def test_predict_shapes_and_bad_observations(env):
    ctrl = InterceptMPC(env.model)
    batch = np.array([start_state(*c) for c in CELLS[:3]], dtype=np.float32)
    actions, state = ctrl.predict(batch, episode_start=np.ones(3, bool))
    assert actions.shape == (3, 3) and actions.dtype == np.float32
    assert state.dtype == np.int64 and state.shape == (3,) and len(set(state.tolist())) == 3
    assert len(ctrl.last_info) == 3
    for bad in (np.full(8, np.nan), np.zeros(7), np.zeros((2, 10)), "x"):
        with pytest.raises(ValueError):
            ctrl.predict(bad)
    with pytest.raises(ValueError, match="episode_start"):
        ctrl.predict(batch, episode_start=np.ones(2, bool))
    with pytest.raises(ValueError, match="rules"):
        InterceptMPC(env.model, rules="paper")
    with pytest.raises(TypeError):
        InterceptMPC("model")


def test_pickling_and_determinism(env):
    a = InterceptMPC(env.model)
    b = pickle.loads(pickle.dumps(a))
    x = start_state(-2.0, 0.5, 3.0)
    for _ in range(4):
        ua, _ = a.predict(x)
        ub, _ = b.predict(x)
        np.testing.assert_array_equal(ua, ub)
        x = env.model.step(x, env.model.to_physical(ua))


def test_episode_tracking_in_a_shrinking_batch(env):
    """Rows matched by their predictions when the batch drops finished episodes; jumps start anew."""
    ctrl = InterceptMPC(env.model)
    xs = np.array([start_state(*c) for c in CELLS[:4]])
    for t in range(3):
        u = env.model.to_physical(ctrl.predict(xs, episode_start=np.full(len(xs), t == 0))[0])
        assert [r.episode_step for r in ctrl.last_info] == [t] * len(xs)
        xs = env.model.step(xs, u)
    xs = xs[[0, 2, 3]]
    ctrl.predict(xs)
    assert [r.episode_step for r in ctrl.last_info] == [3, 3, 3]
    ctrl.predict(start_state(*CELLS[5]))  # a new start without episode_start: a jump
    assert ctrl.last_info[0].episode_step == 0
    ctrl.reset()
    ctrl.predict(start_state(*CELLS[0]))
    assert ctrl.last_info[0].episode_step == 0


def test_time_left_is_the_episode_s(env):
    """A catch feasible only over a long horizon is planned: the plan uses the time left."""
    config = BallCatchConfig(**ENV_KW)
    ctrl = InterceptMPC(linear_model(config))
    ctrl.predict(start_state(-6.0, 4.0, 10.0))
    assert ctrl.last_info[0].steps_left == config.max_episode_steps
    assert ctrl.last_info[0].catch_step > 8  # beyond the paper MPC's 0.4 s horizon


def test_mpc_reset_clears_the_daqp_warm_start(env):
    mpc = MPCController(env.model, solver="daqp", lqr_shortcut=False)
    mpc.control(start_state(-2.0, 0.5, 3.0))
    assert mpc._hard._start is not None
    mpc.reset()
    assert mpc._hard._start is None


def test_catch_speed_cap_is_honoured_in_closed_loop():
    env = BallCatchEnv(**ENV_KW, catch_speed_max=2.5)
    ctrl = InterceptMPC(env.model)
    caught = 0
    for cell in CELLS:
        info, records, _ = episode(env, ctrl, cell)
        if info["is_success"]:
            caught += 1
            assert info["catch_speed"] <= 2.5
    assert caught >= 3


def test_nonlinear_plant_gets_the_nonlinear_planner():
    from controllers.catch.nonlinear.planner import NonlinearCatchPlanner

    ctrl = InterceptMPC(linear_model(BallCatchConfig(dynamics="nonlinear")))
    assert isinstance(ctrl._new_planner(), NonlinearCatchPlanner)
