"""Tests of the rgb_array renderer (ballcatch_env.rendering): content, motion, tilt, trails."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ballcatch_env  # noqa: F401
from ballcatch_env import BallCatchConfig, _raster
from ballcatch_env.rendering import BALL_RGB, QUAD_RGB, Backdrop, Renderer

X0 = np.array([0.3, 0.0, -0.5, 0.0, 0.0, -3.0, 0.0, 0.0])
V_BZ = 3.0


def _frame(states, renderer=None, config=None):
    """Frame after reset to states[0] and one append per further state (dt = 0.05)."""
    r = renderer or Renderer(config or BallCatchConfig())
    r.reset(states[0])
    for k, x in enumerate(states[1:], start=1):
        r.append(x, 0.05 * k)
    return r.render({"v_bz": V_BZ}, 0.05 * (len(states) - 1))


def _pixels(frame, rgb, tol=12):
    return np.all(np.abs(frame.astype(int) - rgb.astype(int)) <= tol, axis=2)


def _centroid(mask):
    rows, cols = np.nonzero(mask)
    assert rows.size > 0
    return np.array([rows.mean(), cols.mean()])


def test_env_frame_shape_dtype_and_content():
    env = gym.make("BallCatch-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(3):
        env.step(env.action_space.sample())
        frames.append(env.render())
    env.close()
    for f in frames:
        assert f.shape == (480, 480, 3) and f.dtype == np.uint8 and f.flags.writeable
    assert _pixels(frames[-1], BALL_RGB).sum() > 20 and _pixels(frames[-1], QUAD_RGB).sum() > 5


def test_ball_and_quadrotor_pixels_move_with_the_state():
    r = Renderer(BallCatchConfig())
    base = _frame([X0], r)
    moved = X0.copy()
    moved[0] += 0.4  # quadrotor 0.4 m further along x, same view box
    shifted = _frame([moved], r)
    assert r.views_drawn == 1
    d_quad = _centroid(_pixels(shifted, QUAD_RGB)) - _centroid(_pixels(base, QUAD_RGB))
    d_ball = _centroid(_pixels(shifted, BALL_RGB)) - _centroid(_pixels(base, BALL_RGB))
    assert np.linalg.norm(d_quad) > 10 and np.linalg.norm(d_ball) < 1
    # the ball moves with time (it rises at 3 m/s): render a later frame of a level hover
    later = _frame([X0] + [X0] * 6, r)
    assert np.linalg.norm(_centroid(_pixels(later, BALL_RGB)) - _centroid(_pixels(base, BALL_RGB))) > 5


def test_trails_grow():
    states = [X0 + k * np.array([0.03, 0.02, 0.04, 0, 0, 0, 0, 0]) for k in range(9)]
    r = Renderer(BallCatchConfig())
    r.reset(states[0])
    ink = []
    for k, x in enumerate(states[1:], start=1):
        r.append(x, 0.05 * k)
        frame = r.render({"v_bz": V_BZ}, 0.05 * k)
        if k in (1, 4, 8):
            ink.append(np.any(frame != r._view.background, axis=2).sum())
    assert r.views_drawn == 1  # one view box: the drawn content alone grows
    assert ink[0] + 20 < ink[1] and ink[1] + 20 < ink[2]


def test_tilt_changes_the_drawn_quadrotor():
    r = Renderer(BallCatchConfig())
    level = _frame([X0], r)
    for i in (6, 7):
        tilted = X0.copy()
        tilted[i] = 0.5
        frame = _frame([tilted], r)
        changed = np.any(frame != level, axis=2)
        assert changed.sum() > 50
        # only around the quadrotor (and the title text): not the ball
        assert not changed[_pixels(level, BALL_RGB)].any()


def test_catch_radius_is_drawn_to_scale():
    small = _frame([X0], config=BallCatchConfig(catch_radius=0.1))
    large = _frame([X0], config=BallCatchConfig(catch_radius=0.3))
    ring = np.array([200, 90, 0])
    assert _pixels(large, ring, 40).sum() > 1.5 * _pixels(small, ring, 40).sum() > 0


def test_deterministic_and_independent_per_instance():
    states = [X0 + k * np.array([0.02, 0.01, 0.05, 0, 0, 0, 0.05, -0.03]) for k in range(8)]
    a, b = Renderer(BallCatchConfig()), Renderer(BallCatchConfig())
    first = _frame(states, a)
    other = _frame([X0 * 2], b)  # another renderer in between (a vector env's sub-env)
    assert np.array_equal(_frame(states, b), first) and not np.array_equal(other, first)
    assert np.array_equal(_frame(states, a), first)


def test_projection_matches_matplotlib():
    """A point scattered by matplotlib in the same axes lands where View.project puts it."""
    backdrop = Backdrop((480, 480))
    view = backdrop.view((0.5, -0.25, 0.0), 2.0)
    points = np.array([[1.0, 0.5, 1.2], [-1.0, -1.5, -1.5], [2.0, 1.0, 0.0]])
    for p in points:
        backdrop.ax.scatter(*p, s=9, color="red", depthshade=False)
    backdrop.fig.canvas.draw()
    img = np.asarray(backdrop.fig.canvas.buffer_rgba())[:, :, :3].astype(int)
    red = (img[:, :, 0] > 200) & (img[:, :, 1] < 80) & (img[:, :, 2] < 80)
    for (col, row) in view.project(points):
        near = red[int(row) - 6:int(row) + 7, int(col) - 6:int(col) + 7]
        rows, cols = np.nonzero(near)
        assert rows.size > 0
        assert abs(rows.mean() + int(row) - 6 + 0.5 - row) < 1.5
        assert abs(cols.mean() + int(col) - 6 + 0.5 - col) < 1.5


def test_view_box_follows_the_content_and_backgrounds_are_cached():
    r = Renderer(BallCatchConfig())
    far = X0.copy()
    far[0] = 6.0  # the quadrotor far outside the first box: a refit must hold it
    _frame([X0], r)
    _frame([X0, far], r)
    assert r.views_drawn == 2 and r._view.holds(np.array([[6.0, 0, -0.5]]))
    _frame([X0], r)  # the first box again: from the cache
    assert r.views_drawn == 2


def test_a_similar_episode_reuses_a_kept_view():
    r = Renderer(BallCatchConfig())
    _frame([X0], r)
    nearby = X0.copy()
    nearby[0] += 0.3  # another fitted box (its centre moves), but the first one holds it
    _frame([nearby], r)
    assert r.views_drawn == 1


def test_polyline_coverage_matches_its_length():
    img = np.full((40, 80, 3), 255, np.uint8)
    _raster.polyline(img, np.array([[10.0, 20.0], [60.0, 20.0]]), 1.0, np.zeros(3))
    ink = (255 - img[:, :, 0].astype(float)) / 255
    assert 48 < ink.sum() < 54  # a 50 px line of width 1 (plus round caps)
    assert ink[:, :8].sum() == 0 and ink[:, 63:].sum() == 0


def test_check_env_is_silent_with_rgb_array():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("BallCatch-v0", render_mode="rgb_array").unwrapped)


def test_bad_size_is_refused():
    with pytest.raises(ValueError, match="size"):
        Renderer(BallCatchConfig(), size=(10, 480))


def test_human_mode_shows_frames_in_a_window(monkeypatch):
    import matplotlib

    import ballcatch_env.rendering as rendering

    monkeypatch.setattr(rendering, "_has_display", lambda: True)
    if matplotlib.get_backend().lower() != "agg":
        pytest.skip("needs the headless Agg backend to stand in for a window")
    r = Renderer(BallCatchConfig(), human=True)
    r.reset(X0)
    assert r.render({"v_bz": V_BZ}, 0.0) is None
    shown = np.asarray(r._image.get_array())
    assert shown.shape == (480, 480, 3) and _pixels(shown, BALL_RGB).sum() > 20
    r.close()
    assert r._window is None
