"""The BallCatch-v0 environment: API conformance, physics and bad input."""

from __future__ import annotations

import math
import multiprocessing as mp
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ballcatch_env
from ballcatch_env import BallCatchConfig, BallCatchEnv, linear_model


def make(**kw):
    return gym.make("BallCatch-v0", **kw)


def rollout(env, seed, n_steps=60, action_seed=123):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [obs]
    for _ in range(n_steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        out.append(np.append(obs, [r, term, trunc]))
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return out


@pytest.mark.parametrize("kwargs", [{}, {"dynamics": "nonlinear"}, {"constraints": "paper"},
                                    {"obs_noise_std": 0.01}])
def test_gymnasium_check_env_no_warning(kwargs):
    from gymnasium.utils.env_checker import check_env

    env = make(**kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_sb3_check_env_no_warning():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(BallCatchEnv(), warn=True)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("dynamics", ["linear", "nonlinear"])
def test_same_seed_same_rollout(dynamics):
    a = rollout(make(dynamics=dynamics, obs_noise_std=0.02), seed=7)
    b = rollout(make(dynamics=dynamics, obs_noise_std=0.02), seed=7)
    c = rollout(make(dynamics=dynamics, obs_noise_std=0.02), seed=8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


def test_reset_info_and_v_bz_sign():
    env = make()
    obs, info = env.reset(seed=0, options={"p_z0": -0.5, "p_x0": 0.3, "v_bz": 3.0, "p_y0": 0.0})
    np.testing.assert_array_equal(obs, np.array([0.3, 0, -0.5, 0, 0, -3.0, 0, 0], np.float32))
    assert info == {"p_z0": -0.5, "p_x0": 0.3, "v_bz": 3.0, "p_y0": 0.0}
    # The ball moves up at 3 m/s, the quadrotor at rest: relative vz = -3, pz decreases.
    obs, *_ = env.step(np.array([-1, 0, 0], np.float32))  # f = 0 (physical preset)
    assert obs[2] == pytest.approx(-0.5 - 3.0 * 0.05, abs=1e-6)


def test_pinned_values_may_leave_sampling_range_and_partial_pinning():
    env = make()
    obs, info = env.reset(seed=3, options={"p_x0": 8.0, "v_bz": -10.0})
    assert obs[0] == 8.0 and obs[5] == 10.0
    c = BallCatchConfig()
    assert c.p_z0_range[0] <= info["p_z0"] <= c.p_z0_range[1]
    # Pinning one value leaves the other draws unchanged.
    _, free = env.reset(seed=3)
    assert free["p_z0"] == info["p_z0"] and free["p_y0"] == info["p_y0"]


def test_linear_plant_equals_A_x_plus_B_u_exactly():
    env = BallCatchEnv(p_z0_range=(-3, 3), p_x0_range=(-3, 3))
    model = env.model
    rng = np.random.default_rng(0)
    env.reset(seed=1)
    for _ in range(20):
        x = np.array(env._x)
        a = rng.uniform(-1, 1, 3)
        u = model.to_physical(a)
        env.step(a.astype(np.float64))
        expected = [sum(model.A[i, j] * x[j] for j in range(8)) + sum(model.B[i, j] * u[j] for j in range(3))
                    for i in range(8)]
        assert np.array(env._x).tolist() == expected
        np.testing.assert_allclose(env._x, model.A @ x + model.B @ u, rtol=1e-14, atol=1e-14)


def test_nonlinear_free_fall_keeps_relative_velocity():
    env = make(dynamics="nonlinear")
    obs0, _ = env.reset(seed=0, options={"p_z0": 1.0, "p_x0": 1.0, "v_bz": 2.0, "p_y0": 0.5})
    off = np.array([-1.0, 0.0, 0.0], np.float32)  # f = 0, no rotation
    for _ in range(10):
        obs, *_ = env.step(off)
    np.testing.assert_allclose(obs[3:], obs0[3:], atol=1e-12)
    np.testing.assert_allclose(obs[:3], obs0[:3] + 10 * 0.05 * obs0[3:6], atol=1e-5)


def test_nonlinear_hover_thrust_matches_linear_model_at_small_tilt():
    """Near hover (f = g) and small tilt the nonlinear plant agrees with the linear model."""
    lin, nl = BallCatchEnv(), BallCatchEnv(dynamics="nonlinear")
    for env in (lin, nl):
        env.reset(seed=0, options={"p_z0": 0.5, "p_x0": 0.5, "v_bz": 0.0, "p_y0": 0.0})
        env._x[6] = 0.01
    a = lin.model.to_normalized(np.array([9.81, 0.0, 0.0]))
    lin.step(a)
    nl.step(a)
    # vx grows by about dt g theta in both; vz by dt f.
    np.testing.assert_allclose(nl._x[3], lin._x[3], rtol=1e-3)
    np.testing.assert_allclose(nl._x[5], lin._x[5], rtol=1e-3)


@pytest.mark.parametrize("dynamics", ["linear", "nonlinear"])
def test_pass_through_between_samples_is_a_catch(dynamics):
    env = make(dynamics=dynamics)
    # pz = 0.2 m above ... moving at -8 m/s: 0.4 m per step, through the sphere.
    env.reset(seed=0, options={"p_z0": 0.2, "p_x0": 0.03, "v_bz": 8.0, "p_y0": 0.0})
    obs, r, term, trunc, info = env.step(np.array([-1, 0, 0], np.float32))
    assert abs(obs[2]) > 0.1 and np.linalg.norm(obs[:3]) > 0.1  # both samples outside
    assert term and not trunc and info["is_success"]
    assert info["distance"] == pytest.approx(0.03, abs=1e-6)
    assert info["catch_speed"] == pytest.approx(8.0, rel=1e-6)
    # First contact when pz = sqrt(0.1^2 - 0.03^2) on the way down.
    t_contact = (0.2 - math.sqrt(0.01 - 0.03**2)) / 8.0
    assert info["catch_time"] == pytest.approx(t_contact, abs=1e-4)
    assert r > 0


def test_no_catch_when_segment_misses():
    env = make()
    env.reset(seed=0, options={"p_z0": 0.2, "p_x0": 0.15, "v_bz": 8.0, "p_y0": 0.0})
    _, _, term, _, info = env.step(np.array([-1, 0, 0], np.float32))
    assert not term and not info["is_success"] and info["distance"] == pytest.approx(0.15)
    assert "catch_speed" not in info


def test_time_limit_truncates_and_failure_bound_terminates():
    env = make()
    env.reset(seed=0, options={"p_z0": 5.0, "p_x0": 5.0, "v_bz": 0.0, "p_y0": 0.0})
    steps = 0
    while True:
        steps += 1
        _, _, term, trunc, info = env.step(np.array([-1, 0, 0], np.float32))
        if term or trunc:
            break
    assert trunc and not term and steps == 30
    env.reset(seed=0, options={"p_z0": 19.9, "p_x0": 0.0, "v_bz": -10.0, "p_y0": 0.0})
    _, r, term, trunc, info = env.step(np.array([1, 0, 0], np.float32))
    assert term and not info["is_success"] and info["out_of_bounds"] and r < -9


def test_constraint_violations_counted():
    env = make()
    env.reset(seed=0, options={"p_z0": 5.0, "p_x0": 5.0, "v_bz": 0.0, "p_y0": 0.0})
    counts = []
    for _ in range(12):  # pitch at 3 rad/s: 0.45 rad after 3 steps, 0.6 > pi/6 after 4
        _, _, _, _, info = env.step(np.array([0, 1, 0], np.float32))
        counts.append(info["constraint_violations"])
    assert counts[2] == 0 and counts[3] == 1 and counts[-1] > 1 and info["constraint_violation"]


def test_action_clipping_and_types():
    env = make()
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.array([5, -5, 5], np.float32))
    assert type(r) is float and type(term) is bool and type(trunc) is bool
    assert obs.dtype == np.float32 and obs.shape == (8,)
    x = np.array(env.unwrapped._x)
    env2 = make()
    env2.reset(seed=0)
    env2.step([1.0, -1.0, 1.0])  # lists are accepted
    np.testing.assert_array_equal(np.array(env2.unwrapped._x), x)


@pytest.mark.parametrize("bad", [np.array([np.nan, 0, 0]), np.array([0, np.inf, 0]),
                                 np.zeros(2), np.zeros((1, 3)), "abc", [0, 0, None]])
def test_bad_action_raises_value_error(bad):
    env = BallCatchEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError):
        BallCatchEnv().step(np.zeros(3))


@pytest.mark.parametrize("options, exc, match", [
    ({"p_q0": 1.0}, ValueError, "p_q0"),
    ({"p_z0": float("nan")}, ValueError, "p_z0"),
    ({"v_bz": 1e3}, ValueError, "v_bz"),
    ({"p_x0": "1"}, TypeError, "p_x0"),
])
def test_bad_reset_options(options, exc, match):
    with pytest.raises(exc, match=match):
        BallCatchEnv().reset(seed=0, options=options)


@pytest.mark.parametrize("kwargs, match", [
    ({"dt": 0.0}, "dt"), ({"dt": -1.0}, "dt"), ({"thrust_max": float("nan")}, "thrust_max"),
    ({"constraints": "loose"}, "constraints"), ({"dynamics": "quantum"}, "dynamics"),
    ({"p_z0_range": (1.0, -1.0)}, "p_z0_range"), ({"obs_noise_std": -0.1}, "obs_noise_std"),
    ({"catch_radius": 0}, "catch_radius"), ({"tilt_max": 2.0}, "tilt_max"),
    ({"v_bz_range": (0.0, 100.0)}, "v_bz_range"),
])
def test_bad_config_raises_naming_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_bad_config_types_and_unknown_kwarg():
    with pytest.raises(TypeError, match="dt"):
        BallCatchConfig(dt="0.05")
    with pytest.raises(TypeError):
        make(not_a_field=1)
    with pytest.raises(ValueError, match="render_mode"):
        BallCatchEnv(render_mode="ascii")


def test_kwargs_map_to_config_and_model():
    env = make(dt=0.02, thrust_max=20.0, constraints="paper", max_episode_steps=None)
    u = env.unwrapped
    assert u.config.dt == 0.02 and u.model.dt == 0.02
    np.testing.assert_array_equal(u.model.u_min, [-40.0, -3.0, -3.0])
    assert u.model.A[0, 3] == 0.02 and u.config.max_episode_steps == 75


def test_action_map_round_trip():
    m = linear_model()
    a = np.random.default_rng(0).uniform(-1, 1, (50, 3))
    np.testing.assert_allclose(m.to_normalized(m.to_physical(a)), a, atol=1e-12)
    np.testing.assert_array_equal(m.to_physical(-np.ones(3)), m.u_min)
    np.testing.assert_array_equal(m.to_physical(np.ones(3)), m.u_max)
    assert "LinearModel" in repr(m) and "theta" in repr(m)


def test_model_is_linear_whatever_the_plant():
    a = make(dynamics="nonlinear").unwrapped.model
    b = make().unwrapped.model
    np.testing.assert_array_equal(a.A, b.A)
    np.testing.assert_array_equal(a.B, b.B)


def test_pickle_round_trip():
    env = BallCatchEnv(dynamics="nonlinear")
    env.reset(seed=4)
    env.step(np.zeros(3, np.float32))
    clone = pickle.loads(pickle.dumps(env))
    a = np.array([0.3, 0.2, -0.1], np.float32)
    np.testing.assert_array_equal(env.step(a)[0], clone.step(a)[0])
    vec = ballcatch_env.BallCatchVectorEnv(num_envs=3)
    vec.reset(seed=0)
    clone = pickle.loads(pickle.dumps(vec))
    acts = np.zeros((3, 3), np.float32)
    np.testing.assert_array_equal(vec.step(acts)[0], clone.step(acts)[0])


def _make_in_child(queue):
    import gymnasium as gym  # noqa: F811  (fresh interpreter: nothing imported yet)

    env = gym.make("ballcatch_env:BallCatch-v0", dynamics="nonlinear")
    obs, _ = env.reset(seed=0)
    queue.put(obs.tolist())


def test_make_by_module_prefix_in_spawned_process():
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_make_in_child, args=(q,))
    p.start()
    obs = q.get(timeout=120)
    p.join(timeout=60)
    assert p.exitcode == 0
    ref, _ = make(dynamics="nonlinear").reset(seed=0)
    assert obs == ref.tolist()


def test_rgb_array_render():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] >= 100 and frame.std() > 0  # something is drawn
    env.close()


def test_human_render_headless_does_not_break(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = make(render_mode="human")
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    assert env.render() is None
    env.close()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1),
       actions=st.lists(st.lists(st.floats(-1, 1, width=32), min_size=3, max_size=3),
                        min_size=1, max_size=40),
       dynamics=st.sampled_from(["linear", "nonlinear"]),
       constraints=st.sampled_from(["physical", "paper"]))
def test_observations_stay_finite_and_in_space(seed, actions, dynamics, constraints):
    env = BallCatchEnv(dynamics=dynamics, constraints=constraints)
    obs, _ = env.reset(seed=seed)
    for a in actions:
        obs, r, term, trunc, info = env.step(np.array(a, np.float32))
        assert np.all(np.isfinite(obs)) and math.isfinite(r)
        assert env.observation_space.contains(obs)
        if term or trunc:
            obs, _ = env.reset()


def test_extreme_actions_keep_observation_in_space():
    """Full thrust away from the ball until the failure bound: the last obs is still in the space."""
    for constraints in ("physical", "paper"):
        for dyn in ("linear", "nonlinear"):
            env = BallCatchEnv(constraints=constraints, dynamics=dyn, episode_duration=20.0)
            obs, _ = env.reset(seed=0, options={"p_z0": 1.0, "v_bz": -5.0})
            term = False
            while not term:
                obs, _, term, trunc, info = env.step(np.array([1, 1, 1], np.float32))
                assert env.observation_space.contains(obs)
                assert not trunc
            assert info["out_of_bounds"]


@pytest.mark.parametrize("direct", [True, False])
def test_env_truncates_at_its_own_duration(direct):
    env = BallCatchEnv(dt=0.02) if direct else make(dt=0.02, max_episode_steps=75)
    env.reset(seed=0, options={"p_z0": 5.0, "p_x0": 5.0, "v_bz": 0.0, "p_y0": 0.0})
    steps = 0
    while True:
        steps += 1
        *_, term, trunc, _ = env.step(np.array([-1, 0, 0], np.float32))
        if term or trunc:
            break
    assert trunc and not term and steps == 75  # 1.5 s at dt = 0.02 s
