"""Tests of Fig. 14 (benchmarks/figures/intercept.py): MPC vs InterceptMPC on both plants."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.figures import run
from benchmarks.figures.common import make_env, rollout
from benchmarks.figures.intercept import INTERCEPT_CASE, PLANTS, intercept_rollouts


class _FullPitchRate:
    """Full thrust and full pitch rate: tilts past pi/6 within a few steps (breaks eq. 15)."""

    def __init__(self, model):
        self.model = model

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.array([1.0, 1.0, 0.0], dtype=np.float32), state


@pytest.fixture(scope="module")
def runs():
    return intercept_rollouts("physical")


@pytest.mark.parametrize("plant", PLANTS)
def test_fig14_start_mpc_misses_and_intercept_catches_within_eq15(runs, plant):
    mpc, intercept = runs[plant]["MPC"], runs[plant]["InterceptMPC"]
    env = make_env("physical", dynamics=plant)
    config = env.unwrapped.config
    env.close()
    assert not mpc.success and mpc.catch_time is None
    assert len(mpc.inputs) == config.max_episode_steps  # missed: ran to truncation
    assert intercept.success and intercept.constraint_violations == 0
    assert intercept.catch_time <= config.episode_duration + 1e-9
    # eq. 15 along the recorded states, checked here and not only by the env's counter.
    x = intercept.states
    assert np.abs(x[:, 3:5]).max() <= config.v_max + 1e-6
    assert np.abs(x[:, 6:8]).max() <= config.tilt_max + 1e-6
    # The catch point is interpolated on the step's straight segment: exact for the Euler
    # plant, within ~1 mm for the RK4 plant, whose path bends within the step.
    tol = 1e-4 if plant == "linear" else 2e-3
    assert np.linalg.norm(intercept.catch_state[:3]) == pytest.approx(config.catch_radius, abs=tol)
    np.testing.assert_allclose(x[0, :3], [INTERCEPT_CASE["p_x0"], 0.0, INTERCEPT_CASE["p_z0"]], atol=1e-6)


def test_rollout_counts_eq15_violations():
    env = make_env("physical")
    ro = rollout(env, _FullPitchRate(env.unwrapped.model), INTERCEPT_CASE)
    env.close()
    assert np.abs(ro.states[:, 6]).max() > env.unwrapped.config.tilt_max
    assert ro.constraint_violations > 0


def test_fig14_from_the_cli_writes_its_png(tmp_path, assert_png):
    paths = run(["--only", "14", "--out", str(tmp_path), "--no-progress"])
    assert [p.name for p in paths] == ["fig14_intercept_vs_mpc.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig14_intercept_vs_mpc.png"]
    assert_png(paths[0])
