"""The world in the envs: single == vector for every field, presets, randomization, the prior, bad values."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ballcatch_env  # noqa: F401  (registers the env)
from ballcatch_env import BallCatchConfig, BallCatchVectorEnv, kernels, linear_model
from ballcatch_env.world import RANDOMIZABLE, ROW, WORLD_DEFAULTS, WORLD_PRESETS

FIELDS = [
    {"position_noise_std": 0.02}, {"velocity_noise_std": 0.1}, {"attitude_noise_std": 0.01},
    {"obs_noise_std": 0.01, "position_noise_std": 0.02}, {"latency": 0.03}, {"ball_drag": 0.02},
    {"thrust_gain": 0.9}, {"actuator_tau": 0.03}, {"input_delay": 0.02}, {"quad_drag": 0.2},
    {"wind": (1.0, -0.5, 0.2), "quad_drag": 0.2, "ball_drag": 0.02},
    {"gust_std": 0.5, "gust_tau": 0.3, "ball_drag": 0.02},
    {"randomize": {"thrust_gain": (0.8, 1.2), "actuator_tau": (0.0, 0.05), "gust_std": (0.0, 1.0)}},
    {"randomize": {"latency": (0.0, 0.05), "input_delay": (0.005, 0.03), "wind_x": (-2.0, 2.0),
                   "wind_z": (0.0, 1.0)}, "ball_drag": 0.02, "quad_drag": 0.2, "actuator_tau": 0.02},
    {"world": "mocap"}, {"world": "onboard"},
]
ID = [",".join(f) for f in FIELDS]


def _episodes(env_fn, n_steps, seed, n):
    """Observations, rewards, flags and reset world infos of a vector env under fixed actions."""
    env = env_fn()
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(11)
    out = [obs.copy()]
    worlds = [{k: v for k, v in info["world"].items() if k[0] != "_"}]
    for _ in range(n_steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, (n, 3)))
        out += [obs.copy(), r.copy(), term.copy(), trunc.copy()]
        if "world" in info:
            worlds.append({k: v[info["_world"]] for k, v in info["world"].items() if k[0] != "_"})
    return out, worlds


@pytest.mark.parametrize("kwargs", FIELDS, ids=ID)
@pytest.mark.parametrize("dynamics", ["linear", "nonlinear"])
def test_vector_env_equals_single_envs(kwargs, dynamics):
    n, kw = 3, {"dynamics": dynamics, **kwargs}
    ref = _episodes(lambda: gym.make_vec("BallCatch-v0", num_envs=n, vectorization_mode="sync", **kw),
                    70, 4, n)
    got = _episodes(lambda: BallCatchVectorEnv(num_envs=n, **kw), 70, 4, n)
    for a, b in zip(ref[0], got[0]):
        np.testing.assert_array_equal(a, b)
    assert len(ref[1]) == len(got[1]) and len(got[1]) > 2  # episodes ended and restarted
    for wa, wb in zip(ref[1], got[1]):
        for key in wb:
            np.testing.assert_array_equal(wa[key], wb[key], err_msg=key)


@pytest.mark.skipif(not kernels.AVAILABLE, reason="needs numba")
@pytest.mark.parametrize("world", [
    {"world": "onboard", "actuator_tau": 0.02, "input_delay": 0.01, "quad_drag": 0.1,
     "wind": (0.5, 0.0, 0.0)},
    {"world": "mocap", "quad_drag": 0.1,
     "randomize": {"latency": (0.0, 0.04), "input_delay": (0.0, 0.03), "wind_y": (-1.0, 1.0)}},
], ids=["onboard", "randomized-latency-delay-wind"])
@pytest.mark.parametrize("dynamics", ["linear", "nonlinear"])
def test_compiled_equals_interpreted(dynamics, world):
    kw = {"dynamics": dynamics, **world}
    a = _episodes(lambda: BallCatchVectorEnv(num_envs=2, use_numba=True, **kw), 40, 9, 2)
    b = _episodes(lambda: BallCatchVectorEnv(num_envs=2, use_numba=False, **kw), 40, 9, 2)
    for x, y in zip(a[0], b[0]):
        np.testing.assert_array_equal(x, y)


def test_ideal_world_runs_the_ideal_path_and_world_ideal_is_the_default():
    assert BallCatchConfig(world="ideal") == BallCatchConfig()
    assert not BallCatchConfig().world_active
    env = gym.make("BallCatch-v0", world="ideal").unwrapped
    assert env._world is None
    _, info = env.reset(seed=0)
    assert "world" not in info
    assert all(BallCatchConfig(**{k: v}).world_active for k, v in
               [("ball_drag", 0.01), ("latency", 0.01), ("thrust_gain", 1.1), ("wind", (1, 0, 0))])


def test_presets_and_overrides():
    on = BallCatchConfig(world="onboard")
    for key, value in WORLD_PRESETS["onboard"].items():
        if key != "randomize":
            assert getattr(on, key) == value
    assert on.randomize_ranges == WORLD_PRESETS["onboard"]["randomize"]
    fixed = BallCatchConfig(world="onboard", ball_drag=0.03, latency=0.0)
    assert fixed.ball_drag == 0.03 and fixed.latency == 0.0
    assert fixed.randomize_ranges == {"thrust_gain": (0.9, 1.1)}  # the fixed field no longer drawn
    assert BallCatchConfig(world="onboard", randomize={}).randomize == ()
    assert on.replace(world="mocap") == BallCatchConfig(world="mocap")
    assert on.replace(dynamics="nonlinear").latency == 0.03
    assert BallCatchConfig(**on.to_dict()) == on


def test_model_is_the_nominal_prior():
    ideal = gym.make("BallCatch-v0").unwrapped.model
    for kw in ({"world": "onboard"}, {"thrust_gain": 0.8, "ball_drag": 0.05, "latency": 0.05}):
        for env in (gym.make("BallCatch-v0", **kw).unwrapped, BallCatchVectorEnv(num_envs=2, **kw)):
            m = env.model
            np.testing.assert_array_equal(m.A, ideal.A)
            np.testing.assert_array_equal(m.B, ideal.B)
            assert m.config == BallCatchConfig() and not m.config.world_active
    assert linear_model(BallCatchConfig(world="onboard")).config.world == "onboard"  # explicit use


def test_randomization_is_reproducible_by_seed_and_reported():
    env = gym.make("BallCatch-v0", world="onboard", randomize={"thrust_gain": (0.8, 1.2),
                                                              "ball_drag": (0.0, 0.04)})
    draws = []
    for seed in (0, 0, 1):
        _, info = env.reset(seed=seed)
        draws.append(info["world"])
    same = [all(np.array_equal(d[k], draws[0][k]) for k in d) for d in draws]
    assert same == [True, True, False]
    later = [env.reset()[1]["world"] for _ in range(200)]
    gains = np.array([w["thrust_gain"] for w in later])
    drags = np.array([w["ball_drag"] for w in later])
    assert 0.8 <= gains.min() < 0.85 and 1.15 < gains.max() <= 1.2
    assert 0.0 <= drags.min() < 0.005 and 0.035 < drags.max() <= 0.04
    assert later[0]["position_noise_std"] == 0.02
    np.testing.assert_array_equal(later[0]["wind"], [0.0, 0.0, 0.0])


@pytest.mark.parametrize("dynamics", ["linear", "nonlinear"])
def test_the_drawn_gain_is_the_one_that_acts(dynamics):
    env = gym.make("BallCatch-v0", dynamics=dynamics, randomize={"thrust_gain": (0.5, 1.5)})
    for seed in range(3):
        obs, info = env.reset(seed=seed, options={"p_z0": -1.5, "p_x0": 1.5, "v_bz": 5.0, "p_y0": 0.0})
        obs1, *_ = env.step(np.array([0.2, 0.0, 0.0], np.float32))  # f = 18 m/s^2
        assert obs1[5] - obs[5] == pytest.approx(0.05 * 18.0 * info["world"]["thrust_gain"], abs=2e-5)


def test_same_seed_same_world_rollout_and_different_seed_differs():
    def roll(seed):
        env = gym.make("BallCatch-v0", dynamics="nonlinear", world="onboard")
        obs, _ = env.reset(seed=seed)
        rng, out = np.random.default_rng(0), [obs]
        for _ in range(40):
            obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            out.append(np.append(obs, r))
            if term or trunc:
                out.append(env.reset()[0])
        return np.concatenate(out)
    np.testing.assert_array_equal(roll(5), roll(5))
    assert not np.array_equal(roll(5), roll(6))


@pytest.mark.parametrize("kwargs, match", [
    ({"position_noise_std": -0.1}, "position_noise_std"), ({"velocity_noise_std": -1}, "velocity_noise_std"),
    ({"attitude_noise_std": float("nan")}, "attitude_noise_std"), ({"latency": 0.015}, "latency"),
    ({"latency": -0.01}, "latency"), ({"input_delay": 0.005}, "input_delay"),
    ({"ball_drag": -0.02}, "ball_drag"), ({"thrust_gain": 0.0}, "thrust_gain"),
    ({"actuator_tau": -0.1}, "actuator_tau"), ({"quad_drag": -1.0}, "quad_drag"),
    ({"gust_std": -0.5}, "gust_std"), ({"gust_tau": 0.0}, "gust_tau"), ({"world": "moon"}, "world"),
    ({"randomize": {"wind": (0.0, 1.0)}}, "wind"),
    ({"randomize": {"thrust_gain": (1.2, 0.8)}}, "thrust_gain"),
    ({"randomize": {"ball_drag": (-0.1, 0.1)}}, "ball_drag"), ({"randomize": {"nope": (0, 1)}}, "nope"),
    ({"latency": 20.0}, "latency"), ({"randomize": {"latency": (-0.01, 0.02)}}, "latency"),
    ({"randomize": {"latency": (0.011, 0.019)}}, "latency"),
    ({"randomize": {"input_delay": (0.0, 20.0)}}, "input_delay"),
    ({"randomize": {"input_delay": (0.03, 0.01)}}, "input_delay"),
    ({"randomize": {"wind_y": (1.0, -1.0)}}, "wind_y"),
])
def test_bad_values_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BallCatchConfig(**kwargs)
    with pytest.raises(ValueError, match=match):
        BallCatchVectorEnv(num_envs=2, **kwargs)


@pytest.mark.parametrize("kwargs, match", [
    ({"wind": (1.0, 2.0)}, "wind"), ({"wind": "north"}, "wind"), ({"ball_drag": "0.1"}, "ball_drag"),
    ({"randomize": [0.1, 0.2]}, "randomize"), ({"randomize": {"ball_drag": (0.1,)}}, "ball_drag"),
    ({"thrust_gain": True}, "thrust_gain"),
])
def test_bad_types_name_the_field(kwargs, match):
    with pytest.raises(TypeError, match=match):
        BallCatchConfig(**kwargs)


def test_every_world_field_has_a_default_and_the_randomizable_ones_are_numbers():
    assert set(RANDOMIZABLE) <= set(ROW)
    assert all(isinstance(WORLD_DEFAULTS[k], float) for k in RANDOMIZABLE if not k.startswith("wind_"))


@pytest.mark.parametrize("vector", [False, True])
def test_latency_delay_and_wind_randomized_on_the_substep_grid_and_reported(vector):
    kw = {"dynamics": "nonlinear", "randomize": {"latency": (0.004, 0.052), "input_delay": (0.0, 0.02),
                                                 "wind_y": (-1.5, 0.5)}}
    env = BallCatchVectorEnv(num_envs=1, **kw) if vector else gym.make("BallCatch-v0", **kw)

    def draws(seed):
        out = [env.reset(seed=seed)[1]["world"]]
        out += [env.reset()[1]["world"] for _ in range(299)]
        return {k: np.array([np.ravel(w[k])[0] if k != "wind" else np.ravel(w[k])[1] for w in out])
                for k in ("latency", "input_delay", "wind")}
    a, b, c = draws(3), draws(3), draws(4)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        assert not np.array_equal(a[k], c[k]), k
    # Uniform among the multiples of h = 0.01 s inside the range: 0.01 .. 0.05 and 0 .. 0.02.
    lat_k, delay_k = np.round(a["latency"] / 0.01), np.round(a["input_delay"] / 0.01)
    np.testing.assert_array_equal(a["latency"], lat_k * 0.01)
    assert set(lat_k.tolist()) == {1, 2, 3, 4, 5} and set(delay_k.tolist()) == {0, 1, 2}
    assert -1.5 <= a["wind"].min() < -1.4 and 0.4 < a["wind"].max() <= 0.5


def test_a_drawn_latency_is_the_one_that_acts():
    """Each episode's observation is the state that episode's drawn latency old."""
    opts = {"p_z0": -1.5, "p_x0": 1.0, "v_bz": 4.0, "p_y0": 0.0}
    env = gym.make("BallCatch-v0", dynamics="nonlinear", randomize={"latency": (0.0, 0.04)})
    fine = gym.make("BallCatch-v0", dynamics="nonlinear", dt=0.01, plant_dt=0.01)
    act = np.array([0.3, 0.2, -0.1], np.float32)
    true = [fine.reset(options=opts)[0]] + [fine.step(act)[0] for _ in range(5 * 6)]
    seen = set()
    for seed in range(12):
        _, info = env.reset(seed=seed, options=opts)
        k = round(info["world"]["latency"] / 0.01)
        seen.add(k)
        for t in range(1, 7):
            obs = env.step(act)[0]
            np.testing.assert_allclose(obs, true[max(0, 5 * t - k)], atol=2e-5, err_msg=f"k={k} t={t}")
    assert len(seen) >= 3
