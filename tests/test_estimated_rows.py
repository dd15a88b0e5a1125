"""Estimated's rows: each observation keeps its own filter (and its policy's row state), named
by the handles predict returns, whatever the batch's history, size, order and noise; and each
row is tightened by its own filter's std, so a row's actions do not depend on the rest of its
batch (the #23 aliasing class of bug: results that depend on chunking and worker count)."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch_env import BallCatchEnv, BallCatchVectorEnv
from controllers import BallStateEstimator, Estimated, InterceptMPC, MPCController

NOISY = {"position_noise_std": 0.05, "latency": 0.02}


def make(dynamics: str = "linear", policy=InterceptMPC) -> Estimated:
    env = BallCatchEnv(dynamics=dynamics, **NOISY)
    return Estimated(policy(env.model), BallStateEstimator(env.model, env.config))


def lockstep(ctrl, seeds, options=None, dynamics="linear", handles=True):
    """Episodes in lockstep, the finished ones dropped (as the benchmark does), the row
    handles passed back (``handles``); each episode's actions and success."""
    envs = [BallCatchEnv(dynamics=dynamics, **NOISY) for _ in seeds]
    obs = [env.reset(seed=s, options=options)[0] for env, s in zip(envs, seeds)]
    live = list(range(len(seeds)))
    actions = [[] for _ in seeds]
    success = [False] * len(seeds)
    state, start = None, True
    while live:
        act, out = ctrl.predict(np.array([obs[i] for i in live]), state=state, episode_start=start)
        start = False
        still = []
        for k, (i, a) in enumerate(zip(list(live), act)):
            actions[i].append(a)
            obs[i], _, term, trunc, info = envs[i].step(a)
            if term or trunc:
                success[i] = bool(info["is_success"])
                live.remove(i)
            else:
                still.append(k)
        state = out[still] if handles else None
    return [np.array(a) for a in actions], success


def test_the_issues_aliasing_history_then_reset_gives_a_fresh_wrappers_actions():
    """#23's reproduction, with the filter in front and position noise: after episode_start
    on one row and reset(), three episodes in lockstep equal a fresh wrapper's."""
    used = make()
    v = BallCatchVectorEnv(num_envs=2, **NOISY)
    obs, _ = v.reset(seed=3)
    used.predict(obs)
    used.predict(obs, episode_start=np.array([True, False]))
    used.reset()
    got, got_success = lockstep(used, [5, 6, 7])
    want, want_success = lockstep(make(), [5, 6, 7])
    assert got_success == want_success
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)


# Two episodes from the same start: their noisy observations stay within a few cm of each
# other, so rows matched by prediction can trade filters once the batch shrinks.
SAME_START = {"p_z0": 0.5, "p_x0": 0.5, "p_y0": 0.0, "v_bz": 4.0}


@pytest.mark.parametrize("dynamics", ["linear", "nonlinear"])
def test_each_episode_in_a_batch_acts_as_it_does_alone(dynamics):
    seeds = [11, 12, 13]
    together, ok_together = lockstep(make(dynamics), seeds, SAME_START, dynamics)
    for i, s in enumerate(seeds):
        alone, ok_alone = lockstep(make(dynamics), [s], SAME_START, dynamics)
        assert ok_alone == [ok_together[i]]
        np.testing.assert_array_equal(together[i], alone[0])


def test_mpc_rows_are_tightened_by_their_own_std():
    """mpc+kf on the nonlinear plant, where the rows' filter stds differ: a batch's actions are
    each row's alone."""
    seeds = [21, 22]
    opts = {"p_z0": -1.0, "p_x0": 0.5, "v_bz": 4.0}
    together, _ = lockstep(make("nonlinear", MPCController), seeds, opts, "nonlinear")
    for i, s in enumerate(seeds):
        alone, _ = lockstep(make("nonlinear", MPCController), [s], opts, "nonlinear")
        np.testing.assert_array_equal(together[i], alone[0])


def test_handles_name_the_rows_and_carry_the_policys_own():
    ctrl = make()
    v = BallCatchVectorEnv(num_envs=3, **NOISY)
    obs, _ = v.reset(seed=2)
    _, handles = ctrl.predict(obs, episode_start=True)
    assert handles.dtype == np.int64 and len(set(handles.tolist())) == 3
    filters = {int(h): r.estimator for h, r in zip(handles, ctrl._rows)}
    planners = {int(h): r.inner for h, r in zip(handles, ctrl._rows)}
    order = [2, 0]
    _, again = ctrl.predict(obs[order] + np.float32(0.4), state=handles[order])  # beyond jump_tol
    assert again.tolist() == handles[order].tolist()
    assert [r.estimator for r in ctrl._rows] == [filters[int(h)] for h in again]  # same filters
    assert [r.estimator.steps for r in ctrl._rows] == [2, 2]  # the handles keep the episodes
    assert [r.inner for r in ctrl._rows] == [planners[int(h)] for h in again]  # and the plans' rows
    assert [i.episode_step for i in ctrl.last_info] == [1, 1]
    _, restarted = ctrl.predict(obs[order], state=again, episode_start=np.array([False, True]))
    assert [r.estimator.steps for r in ctrl._rows] == [3, 1]
    assert restarted[0] == again[0] and restarted[1] not in handles
    assert [i.episode_step for i in ctrl.last_info] == [2, 0]
    single, one = ctrl.predict(obs[0], state=restarted[:1])
    assert single.shape == (3,) and one.shape == (1,)
    with pytest.raises(ValueError, match="twice"):
        ctrl.predict(obs[:2], state=np.array([restarted[0], restarted[0]]))
    with pytest.raises(ValueError, match="row handles"):
        ctrl.predict(obs[:2], state=np.array([0.5, 1.5]))


def test_row_uncertainty_takes_one_std_per_row():
    env = BallCatchEnv()
    c = InterceptMPC(env.model)
    x = np.zeros((2, 8))
    x[:, 2] = -1.0
    std = np.zeros((2, 8))
    std[1, :3] = 0.01
    c.set_state_uncertainty(std)
    c.predict(x, episode_start=True)
    got = [r.planner.tightening for r in c._rows]
    assert got[0] is None and got[1] is not None and got[1].radius == pytest.approx(2 * np.sqrt(3) * 0.01)
    c.set_state_uncertainty(std)
    with pytest.raises(ValueError, match="2 rows"):
        c.predict(x[:1])
    mpc = MPCController(env.model)
    mpc.set_state_uncertainty(std)
    with pytest.raises(ValueError, match="2 rows"):
        mpc.predict(x[:1])
    with pytest.raises(ValueError, match="std"):
        mpc.set_state_uncertainty(np.zeros((2, 3)))
