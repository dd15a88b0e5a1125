"""The nonlinear-plant catch planner (controllers.catch.nonlinear.planner)."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch_env import BallCatchEnv, linear_model, nonlinear_step, start_state
from benchmarks.speed.intercept_eval import run_cells
from controllers.catch.nonlinear.planner import NonlinearCatchPlanner

ENV = BallCatchEnv(dynamics="nonlinear", p_y0_range=(0.0, 0.0))
MODEL = ENV.model
CFG = MODEL.config


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 8))
    x[:, :3] = rng.uniform(-3, 3, (n, 3))
    x[:, 3:5] = rng.uniform(-5, 5, (n, 2))
    x[:, 5] = rng.uniform(-8, 4, n)
    x[:, 6:] = rng.uniform(-CFG.tilt_max, CFG.tilt_max, (n, 2))
    return x


def test_closed_loop_catches_within_eq15():
    cells = np.array([(-0.5, 0.3, 3.0), (2.0, 2.0, 6.0), (-2.0, 0.0, 3.0), (4.0, -2.0, 8.0)])
    rows, wall, _, bare = run_cells(cells)
    assert all(r["success"] and r["violations"] == 0 and r["fallbacks"] == 0 for r in rows)
    assert len(wall) == len(bare) > 0 and np.all(bare <= wall)


def test_inputs_stay_in_the_box_and_keep_eq15_for_one_step():
    planner = NonlinearCatchPlanner(MODEL)
    for x in _random_states(15):
        planner.reset()
        plan = planner.plan(x, 20)
        assert plan.status in ("catch", "closest")
        u = plan.u0
        assert np.all(u >= MODEL.u_min - 1e-12) and np.all(u <= MODEL.u_max + 1e-12)
        nxt = nonlinear_step(x[:, None], u[:, None], CFG.dt, CFG.plant_substeps, CFG.catch_radius)[0][:, 0]
        assert np.all(np.abs(nxt[6:]) <= CFG.tilt_max + 1e-9)


def test_one_step_prediction_matches_the_plant():
    """The plan's x(1) against the plant's RK4 step with u0.

    The plan holds the mid-step attitude for the whole step while the plant turns at the
    held rate: the acceleration's mean then differs by f (1 - cos(dtheta/2)) ~ f dtheta^2 / 8
    with dtheta <= 0.15 rad, i.e. about 0.1 m/s^2 at f = 30; over dt that is ~5e-3 m/s in v
    and ~1.3e-4 m in p. Where the attitude layer clips the planned direction to the box
    the difference is larger, so states are taken where the plan's first step is strong
    and unclipped (a catch from the paper's default start).
    """
    planner = NonlinearCatchPlanner(MODEL)
    x = start_state(-0.5, 0.3, 3.0)
    for _ in range(5):
        plan = planner.plan(x, 20)
        nxt = nonlinear_step(x[:, None], plan.u0[:, None], CFG.dt, CFG.plant_substeps,
                             CFG.catch_radius)[0][:, 0]
        np.testing.assert_allclose(plan.predicted[1, :3], nxt[:3], atol=2e-3)
        np.testing.assert_allclose(plan.predicted[1, 3:6], nxt[3:6], atol=6e-2)
        x = nxt


def test_fallback_on_an_infeasible_start():
    planner = NonlinearCatchPlanner(MODEL)
    x = start_state(-1.0, 0.0, 3.0)
    x[6] = 1.2  # tilted far beyond pi/6 + one step of rate: no admissible attitude
    plan = planner.plan(x, 20)
    assert plan.status == "fallback" and plan.catch_step is None
    assert plan.u0[0] == 0.0 and plan.u0[1] == -CFG.body_rate_max


def test_solver_exception_becomes_fallback(monkeypatch):
    planner = NonlinearCatchPlanner(MODEL)

    def boom(*args, **kwargs):
        raise RuntimeError("solver exploded")
    monkeypatch.setattr(planner, "_program", boom)
    plan = planner.plan(start_state(-0.5, 0.3, 3.0), 20)
    assert plan.status == "fallback"
    assert np.all(plan.u0 >= MODEL.u_min) and np.all(plan.u0 <= MODEL.u_max)


def test_determinism_and_reset():
    x = _random_states(1, seed=3)[0]
    a, b = NonlinearCatchPlanner(MODEL), NonlinearCatchPlanner(MODEL)
    pa, pb = a.plan(x, 25), b.plan(x, 25)
    np.testing.assert_array_equal(pa.u0, pb.u0)
    assert pa.catch_step == pb.catch_step
    a.reset()
    np.testing.assert_array_equal(a.plan(x, 25).u0, pa.u0)


def test_bad_input_raises():
    planner = NonlinearCatchPlanner(MODEL)
    with pytest.raises(ValueError, match="NaN"):
        planner.plan(np.full(8, np.nan), 10)
    with pytest.raises(ValueError, match="shape"):
        planner.plan(np.zeros(3), 10)
    with pytest.raises(ValueError, match="steps_left"):
        planner.plan(np.zeros(8), 0)
    with pytest.raises(TypeError):
        NonlinearCatchPlanner("model")
    with pytest.raises(ValueError, match="accept"):
        NonlinearCatchPlanner(linear_model(CFG), accept=-1.0)


def test_catch_speed_bound_is_honoured():
    """With catch_speed_max set, the closed loop's contact happens below it (plant roll-out)."""
    env = BallCatchEnv(dynamics="nonlinear", catch_speed_max=3.0)
    cfg = env.model.config
    planner = NonlinearCatchPlanner(env.model)
    x = start_state(-2.0, 0.0, 3.0)  # without the bound the planner meets the ball at ~8.6 m/s
    for step in range(cfg.max_episode_steps):
        u = planner.plan(x, cfg.max_episode_steps - step).u0
        nxt, _, hit, _, speed = nonlinear_step(x[:, None], u[:, None], cfg.dt, cfg.plant_substeps,
                                               cfg.catch_radius)
        if hit[0]:
            break
        x = nxt[:, 0]
    assert hit[0] and speed[0] <= 3.0


def test_pickles_and_plans_the_same():
    import pickle

    planner = NonlinearCatchPlanner(MODEL)
    x = start_state(-0.5, 0.3, 3.0)
    first = planner.plan(x, 30)
    clone = pickle.loads(pickle.dumps(planner))
    clone.reset()
    planner.reset()
    np.testing.assert_array_equal(clone.plan(x, 30).u0, first.u0)
