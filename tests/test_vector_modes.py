"""The native vector env against gymnasium's SyncVectorEnv: every rule mode, autoreset mode, plant."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import ballcatch_env  # noqa: F401  (registers the env)
from ballcatch_env import BallCatchEnv, BallCatchVectorEnv

N = 5
RULES = [{"constraint_mode": "terminate"}, {"constraint_mode": "penalize", "constraint_penalty": 2.0},
         {"catch_speed_max": 2.5}]
PLANTS = [{}, {"dynamics": "nonlinear"}]


def _compare(ref, got, path="info"):
    """Every key of ``ref`` (a SyncVectorEnv info) agrees with ``got`` where its mask is set."""
    for key, value in ref.items():
        if key.startswith("_"):
            continue
        mask = ref["_" + key]
        np.testing.assert_array_equal(got.get("_" + key, np.zeros(N, bool)), mask, err_msg=path + key)
        if isinstance(value, dict):
            _compare(value, got[key], path + key + ".")
        elif key == "final_obs":
            for i in np.flatnonzero(mask):
                np.testing.assert_array_equal(got[key][i], value[i], err_msg=path + key)
        elif mask.any():
            np.testing.assert_array_equal(np.asarray(got[key])[mask], np.asarray(value)[mask],
                                          err_msg=path + key)
    for key in got:  # nothing the reference lacks, beyond all-False masks
        if key.startswith("_") and key not in ref:
            assert not np.any(got[key]), path + key


def _policy(obs, rng):
    a = np.stack([0.2 * obs[:, 2] + 0.1 * obs[:, 5] - 0.3, -0.8 * obs[:, 0], 0.8 * obs[:, 1]], axis=1)
    return np.clip(a + 0.5 * rng.standard_normal(a.shape), -1, 1).astype(np.float32)


def _run_pair(kwargs, mode, use_numba, steps=70):
    ref = SyncVectorEnv([lambda: gym.make("BallCatch-v0", **kwargs) for _ in range(N)],
                        autoreset_mode=mode)
    vec = BallCatchVectorEnv(num_envs=N, max_episode_steps=30, autoreset_mode=mode,
                             use_numba=use_numba, **kwargs)
    close = {"p_x0": 0.0, "p_y0": 0.0, "p_z0": 0.3}
    o_ref, i_ref = ref.reset(seed=7, options=dict(close))
    o_vec, i_vec = vec.reset(seed=7, options=dict(close))
    np.testing.assert_array_equal(o_vec, o_ref)
    _compare(i_ref, i_vec)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(steps):
        a = _policy(o_ref.astype(np.float64), rng)
        o_ref, r_ref, te_ref, tr_ref, i_ref = ref.step(a)
        o_vec, r_vec, te_vec, tr_vec, i_vec = vec.step(a)
        for got, want in ((o_vec, o_ref), (r_vec, r_ref), (te_vec, te_ref), (tr_vec, tr_ref)):
            np.testing.assert_array_equal(got, want)
        _compare(i_ref, i_vec)
        done = te_ref | tr_ref
        ended += int(done.sum())
        if mode == AutoresetMode.DISABLED and done.any():
            opts = {"reset_mask": done.copy()}
            o_ref, i_ref = ref.reset(options=dict(opts))
            o_vec, i_vec = vec.reset(options=dict(opts))
            np.testing.assert_array_equal(o_vec, o_ref)
            _compare(i_ref, i_vec)
    assert ended > N  # episodes ended and restarted
    return vec


@pytest.mark.parametrize("mode", list(AutoresetMode))
@pytest.mark.parametrize("plant", PLANTS, ids=["linear", "nonlinear"])
def test_autoreset_modes_match_sync_vector_env(mode, plant):
    _run_pair({**plant, "obs_noise_std": 0.02}, mode, use_numba=None)


@pytest.mark.parametrize("rule", RULES, ids=["terminate", "penalize", "catch_speed_max"])
@pytest.mark.parametrize("plant", PLANTS, ids=["linear", "nonlinear"])
@pytest.mark.parametrize("use_numba", [True, False] if ballcatch_env.kernels.AVAILABLE else [False])
def test_every_rule_mode_matches_single_envs(rule, plant, use_numba):
    _run_pair({**rule, **plant}, AutoresetMode.NEXT_STEP, use_numba, steps=40)


def test_autoreset_mode_by_string_and_through_make_vec():
    vec = gym.make_vec("BallCatch-v0", num_envs=3, vectorization_mode="vector_entry_point",
                       autoreset_mode="SameStep")
    assert vec.unwrapped.autoreset_mode == AutoresetMode.SAME_STEP
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="autoreset_mode"):
        BallCatchVectorEnv(num_envs=2, autoreset_mode="sometimes")


def test_disabled_mode_refuses_to_step_an_ended_sub_env():
    vec = BallCatchVectorEnv(num_envs=2, autoreset_mode="Disabled")
    vec.reset(seed=0, options={"p_z0": 0.05, "p_x0": 0.0, "p_y0": 0.0})  # caught at once
    _, _, term, _, _ = vec.step(np.zeros((2, 3), np.float32))
    assert term.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        vec.step(np.zeros((2, 3), np.float32))
    with pytest.raises(TypeError, match="reset_mask"):
        vec.reset(options={"reset_mask": [True, False]})
    vec.reset(options={"reset_mask": np.array([True, True])})
    vec.step(np.zeros((2, 3), np.float32))


def test_nan_action_of_a_sub_env_about_to_restart_is_ignored():
    vec = BallCatchVectorEnv(num_envs=3)
    vec.reset(seed=0, options={"p_z0": np.array([0.05, 3.0, 3.0]), "p_x0": 0.0, "p_y0": 0.0})
    _, _, term, _, _ = vec.step(np.zeros((3, 3), np.float32))
    assert term.tolist() == [True, False, False]
    a = np.zeros((3, 3), np.float32)
    a[0] = np.nan  # sub-env 0 restarts this step; NEXT_STEP ignores its action
    vec.step(a)
    a[0], a[1] = 0.0, np.nan
    state = vec._x.copy()
    with pytest.raises(ValueError, match="sub-env 1"):
        vec.step(a)
    np.testing.assert_array_equal(vec._x, state)  # nothing moved


def test_vector_rgb_array_frames_and_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers.vector import RecordVideo

    vec = gym.make_vec("BallCatch-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       render_mode="rgb_array")
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].shape == (480, 480, 3) and frames[0].dtype == np.uint8
    single = BallCatchEnv(render_mode="rgb_array")
    single.reset(seed=0)
    np.testing.assert_array_equal(frames[0], single.render())
    rec = RecordVideo(vec, str(tmp_path / "videos"), episode_trigger=lambda e: e == 0, video_length=6,
                      disable_logger=True)
    rec.reset(seed=0)
    for _ in range(8):
        rec.step(np.zeros((2, 3), np.float32))
    rec.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000
