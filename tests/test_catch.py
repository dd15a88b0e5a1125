"""The catch programs on the linear plant: against an independent LP formulation, by construction,
provably uncatchable starts, env rollouts of the returned inputs, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from ballcatch_env import BallCatchConfig, BallCatchEnv, linear_model, start_state
from controllers.catch.linear.program import RADIUS_MARGIN, CatchProgram, state_bounds
from controllers.catch.linear.scan import CatchScanner, linear_catchability, rollout
from controllers.qp.condensed import prediction_matrices

CONFIG = BallCatchConfig(p_y0_range=(0.0, 0.0))
MODEL = linear_model(CONFIG)


def lp_box_distance(model, x0, k, s, rules):
    """Independent test: condensed predictions, HiGHS LPs for the range of each axis of q.

    Without a speed cap the axes are decoupled (each has its own input and bounds), so the
    reachable set of q is exactly the box of the per-axis ranges; its distance from the
    origin decides the catch at (k, s).
    """
    Phi, Gamma = prediction_matrices(model.A, model.B, k)
    lo, hi, lo_k, hi_k = state_bounds(model, rules)
    rows, rhs = [], []
    for j in range(1, k + 1):
        low, high = (lo_k, hi_k) if j == k else (lo, hi)
        G, F = Gamma[8 * (j - 1):8 * j], Phi[8 * (j - 1):8 * j] @ x0
        for i in range(8):
            if np.isfinite(high[i]):
                rows.append(G[i]), rhs.append(high[i] - F[i])
            if np.isfinite(low[i]):
                rows.append(-G[i]), rhs.append(F[i] - low[i])
    C = np.hstack([np.eye(3), s * model.dt * np.eye(3), np.zeros((3, 2))])
    if k == 1:
        M, D = C @ x0, np.zeros((3, 3))
    else:
        M = C @ Phi[8 * (k - 2):8 * (k - 1)] @ x0
        D = np.hstack([C @ Gamma[8 * (k - 2):8 * (k - 1), :3 * (k - 1)], np.zeros((3, 3))])
    bounds = list(zip(np.tile(model.u_min, k), np.tile(model.u_max, k)))
    gap = np.zeros(3)
    for i in range(3):
        ends = []
        for sign in (1.0, -1.0):
            r = linprog(sign * D[i], A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
            if r.status == 2:
                return np.inf
            assert r.status == 0, r.message
            ends.append(M[i] + sign * r.fun)
        gap[i] = max(ends[0], -ends[1], 0.0)
    return float(np.linalg.norm(gap))


def random_starts(n, seed):
    rng = np.random.default_rng(seed)
    return [start_state(rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-2, 8), rng.uniform(-0.5, 0.5))
            for _ in range(n)]


@pytest.mark.parametrize("rules", ["eq15", "free"])
def test_slack_equals_independent_lp_distance(rules):
    """The SOCP's closest-mode slack is the LP box distance minus the plan radius, to 1e-6."""
    rng = np.random.default_rng(1 if rules == "eq15" else 2)
    r_plan = CONFIG.catch_radius - RADIUS_MARGIN
    checked = 0
    for x0 in random_starts(12, seed=3):
        k, s = int(rng.integers(1, 31)), float(rng.choice([0.25, 0.5, 1.0]))
        result = CatchProgram(MODEL, k, s, rules).solve(x0, "closest")
        d = lp_box_distance(MODEL, x0, k, s, rules)
        if not np.isfinite(d):
            assert result.infeasible
            continue
        assert result.ok
        assert result.t == pytest.approx(max(0.0, d - r_plan), abs=1e-6)
        checked += 1
    assert checked >= 8


def test_catch_mode_agrees_with_closest_mode():
    x0 = start_state(-1.5, 0.8, 4.0)
    for k in (3, 12, 25):
        program = CatchProgram(MODEL, k, 1.0, "eq15")
        closest, catch = program.solve(x0, "closest"), program.solve(x0, "catch")
        assert catch.ok == (closest.t <= 1e-7)


def test_start_inside_radius_is_caught_at_once():
    r = linear_catchability(CONFIG, start_state(0.05, 0.02, 3.0))
    assert r.catchable and r.bound == "exact" and r.earliest_catch_time == 0.0


@pytest.mark.parametrize("rules", ["eq15", "free"])
@pytest.mark.parametrize("cell", [(1.0, 0.0, 0.0), (2.0, 0.5, -2.0), (0.5, -1.0, -1.0), (6.0, 0.0, 0.0)])
def test_above_a_falling_ball_is_uncatchable(cell, rules):
    """p_z0 > r with v_bz <= 0 under 0 <= f: relative vz starts >= 0 and only grows."""
    assert not linear_catchability(CONFIG, start_state(*cell), rules).catchable


def test_returned_inputs_catch_in_the_env():
    env = BallCatchEnv(p_y0_range=(0.0, 0.0))
    caught = 0
    for cell in [(-2.0, 0.0, 3.0), (-4.0, 2.0, 6.0), (-1.0, -1.5, 2.0), (3.0, 1.0, 8.0), (-6.0, 4.0, 10.0)]:
        r = linear_catchability(CONFIG, start_state(*cell), "eq15")
        if not r.catchable:
            continue
        obs, _ = env.reset(options=dict(zip(("p_z0", "p_x0", "v_bz"), cell)))
        steps = 0
        for u in r.inputs:
            obs, _, term, trunc, info = env.step(env.model.to_normalized(u).astype(np.float32))
            steps += 1
            if term or trunc:
                break
        assert info["is_success"] and steps == len(r.inputs)
        assert info["constraint_violations"] == 0
        assert info["catch_time"] == pytest.approx(r.earliest_catch_time, abs=1e-6)
        caught += 1
    assert caught >= 4


def test_more_segment_points_never_lose_a_catch():
    """{1/4, .., 1} is a subset of {1/8, .., 1}: every catch found with 4 points is found with 8."""
    for x0 in random_starts(25, seed=5):
        if linear_catchability(CONFIG, x0, "eq15", 4).catchable:
            assert linear_catchability(CONFIG, x0, "eq15", 8).catchable


def test_reach_box_never_prunes_a_feasible_pair():
    scanner = CatchScanner(MODEL, "eq15")
    for x0 in random_starts(6, seed=7):
        bound = scanner.distance_bound(x0)
        for pair in range(0, len(scanner.pairs), 7):
            t = scanner.program(pair).solve(x0, "closest").t
            assert bound[pair] <= CONFIG.catch_radius - RADIUS_MARGIN + t + 1e-6


def test_catch_speed_cap_is_honoured():
    capped = CONFIG.replace(catch_speed_max=2.0)
    model = linear_model(capped)
    found = 0
    for cell in [(-2.0, 0.0, 3.0), (-4.0, 1.0, 6.0), (-1.0, 0.5, 4.0)]:
        free_r = linear_catchability(CONFIG, start_state(*cell))
        r = linear_catchability(capped, start_state(*cell))
        if r.catchable:
            ro = rollout(model, start_state(*cell), r.inputs)
            assert ro.hit_step == len(r.inputs) and ro.catch_speed <= 2.0
            found += 1
        assert free_r.catchable or not r.catchable
    assert found >= 1
    slow = CONFIG.replace(catch_speed_max=0.01)
    assert not linear_catchability(slow, start_state(-2.0, 0.0, 3.0)).catchable


def test_bad_input():
    with pytest.raises(ValueError, match="rules"):
        linear_catchability(CONFIG, start_state(-1.0, 0.0, 3.0), "paper")
    with pytest.raises(ValueError, match="finite"):
        linear_catchability(CONFIG, np.full(8, np.nan))
    with pytest.raises(ValueError, match="k must"):
        CatchProgram(MODEL, 0, 1.0)
    with pytest.raises(ValueError, match="fraction"):
        CatchProgram(MODEL, 3, 1.5)
    with pytest.raises(ValueError, match="mode"):
        CatchProgram(MODEL, 3, 1.0).solve(np.zeros(8), "fast")
