"""Tests of the paper-figure CLI (benchmarks/figures.py) and its rollout helper."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.figures import FIGURES, main, parse_only, run
from benchmarks.figures.common import DEFAULT_CASE, make_env, rollout
from controllers import MPCController


class _ZeroInput:
    """Thrust off, no rotation: the quadrotor falls with the ball and never closes in."""

    def __init__(self, model):
        self.model = model

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.model.to_normalized(np.zeros(3)).astype(np.float32), state


def test_cli_writes_selected_pngs(tmp_path, capsys, assert_png):
    paths = run(["--only", "2,4,7", "--out", str(tmp_path), "--no-progress"])
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["fig2_terminal_set_px_pz.png", "fig4_lyapunov_decrease.png",
                     "fig7_mpc_vs_lqr_outside_xf.png"]
    assert sorted(p.name for p in paths) == names
    printed = capsys.readouterr().out.split()
    assert sorted(printed) == sorted(str(p) for p in paths)
    for path in paths:
        assert_png(path)


def test_rollout_marks_catch_in_default_case_for_mpc():
    env = make_env("physical")
    ro = rollout(env, MPCController(env.unwrapped.model), DEFAULT_CASE)
    assert ro.success
    assert ro.states.shape == (len(ro.inputs) + 1, 8)
    np.testing.assert_allclose(ro.states[0], [0.3, 0.0, -0.5, 0.0, 0.0, -3.0, 0.0, 0.0], atol=1e-6)
    # The catch happens within the last step and the interpolated state is on the sphere.
    assert ro.t[-2] <= ro.catch_time <= ro.t[-1]
    radius = env.unwrapped.config.catch_radius
    assert np.linalg.norm(ro.catch_state[:3]) == pytest.approx(radius, abs=1e-4)
    t, x = ro.until_catch()
    assert t[-1] == ro.catch_time and np.all(np.diff(t) > 0)
    np.testing.assert_array_equal(x[-1], ro.catch_state)
    # Physical preset: the applied thrust respects 0 <= f <= f_max.
    assert ro.inputs[:, 0].min() >= 0.0 and ro.inputs[:, 0].max() <= 30.0
    env.close()


def test_rollout_without_catch_and_determinism():
    env = make_env("physical")
    ro = rollout(env, _ZeroInput(env.unwrapped.model), DEFAULT_CASE)
    assert not ro.success and ro.catch_time is None and ro.catch_state is None
    assert len(ro.inputs) == env.unwrapped.config.max_episode_steps
    t, x = ro.until_catch()
    assert len(t) == len(ro.t)
    mpc = MPCController(env.unwrapped.model)
    a, b = rollout(env, mpc, DEFAULT_CASE), rollout(env, mpc, DEFAULT_CASE)
    np.testing.assert_array_equal(a.states, b.states)
    assert a.catch_time == b.catch_time
    env.close()


@pytest.mark.parametrize("bad", ["", "abc", "2,,3", "1", "13", "2,99", "2.5"])
def test_bad_only_raises_value_error_and_the_cli_says_one_line(bad, tmp_path, capsys):
    with pytest.raises(ValueError):
        parse_only(bad)
    with pytest.raises(ValueError):
        run(["--only", bad, "--out", str(tmp_path), "--no-progress"])
    assert main(["--only", bad, "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ballcatch-figures: error: ") and len(err.splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_only_99_from_the_command_line_has_no_traceback(tmp_path, python, subprocess_env):
    import subprocess

    proc = subprocess.run([python, "-m", "benchmarks.figures", "--only", "99", "--out", str(tmp_path)],
                          capture_output=True, text=True, env=subprocess_env)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "no figure 99" in proc.stderr


def test_parse_only_order_and_defaults():
    assert parse_only("7, 2,7") == [7, 2]
    assert parse_only(None) == sorted(FIGURES) == [*range(2, 13), 14]


def test_console_entry_returns_exit_status_zero(tmp_path):
    assert main(["--only", "4", "--out", str(tmp_path), "--no-progress"]) == 0
    assert (tmp_path / "fig4_lyapunov_decrease.png").is_file()
