"""The nonlinear plant's certified upper bound (controllers.catch.nonlinear.cone) and its thrust sets."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch_env import BallCatchConfig, BallCatchVectorEnv, nonlinear_step, start_state
from controllers import LQRController, MPCController
from controllers.catch.nonlinear.cone import ConeRelaxation, cone_catchable
from controllers.catch.nonlinear.planner import NonlinearCatchPlanner
from controllers.catch.nonlinear.thrust_set import box_normals, direction, set_rhs, support

CONFIG = BallCatchConfig(dynamics="nonlinear", p_y0_range=(0.0, 0.0))
T = CONFIG.tilt_max
F = CONFIG.thrust_max


def _box_samples(box, n=150):
    th, ph = np.meshgrid(np.linspace(box[0], box[1], n), np.linspace(box[2], box[3], n))
    return direction(th.ravel(), ph.ravel())


@pytest.mark.parametrize("seed", range(4))
def test_support_is_exact_on_random_boxes(seed):
    rng = np.random.default_rng(seed)
    for _ in range(10):
        box = (*np.sort(rng.uniform(-1.8, 1.8, 2)), *np.sort(rng.uniform(-1.8, 1.8, 2)))
        normals = rng.normal(size=(12, 3))
        sampled = (normals @ _box_samples(box).T).max(axis=1)
        h = support(normals, box)
        assert np.all(sampled <= h + 1e-12)     # valid: no direction beyond the support
        assert np.all(h - sampled < 5e-4)       # exact up to the sampling density


def test_symmetric_box_gives_the_hull_formulas():
    box = (-T, T, -T, T)
    n = box_normals(box)
    rhs = set_rhs(n, box, 0.0, F)
    np.testing.assert_allclose(rhs, [0, 0, F * np.sin(T), F * np.sin(T), 0, 0], atol=1e-12)
    # a_x <= tan(T) a_z and a_y <= tan(T) / cos(T) a_z, as facets through the origin
    np.testing.assert_allclose(-n[0, 0] / n[0, 2], 1 / np.tan(T))
    np.testing.assert_allclose(-n[4, 2] / n[4, 1], np.tan(T) / np.cos(T))
    # every extreme point of the set is reached: the corners lie on the facets
    corner = F * direction(T, -T)
    assert abs(n[0] @ corner) < 1e-9 and abs(n[2] @ corner - F * np.sin(T)) < 1e-9


def test_paper_preset_negative_thrust_is_covered():
    box = (-0.3, 0.2, -0.1, 0.4)
    n = np.random.default_rng(1).normal(size=(20, 3))
    rhs = set_rhs(n, box, -60.0, 30.0)
    d = _box_samples(box, 60)
    for f in (-60.0, -10.0, 0.0, 30.0):
        assert np.all(f * (n @ d.T) <= rhs[:, None] + 1e-9)


def test_provably_uncatchable_starts_are_reported():
    for rules in ("eq15", "free"):
        for pz, px, vb in [(1.0, 0.0, 0.0), (2.0, 0.5, -2.0), (0.5, 0.0, -1.0)]:
            r = cone_catchable(CONFIG, start_state(pz, px, vb), rules=rules)
            assert not r.catchable and r.bound == "upper" and r.earliest_catch_time is None


def test_start_within_radius_is_catchable():
    r = cone_catchable(CONFIG, start_state(0.05, 0.03, 1.0))
    assert r.catchable and r.earliest_catch_time == 0.0


def test_catchable_start_and_rules_nest():
    r = cone_catchable(CONFIG, start_state(-0.5, 0.3, 3.0))
    assert r.catchable and 0.0 < r.earliest_catch_time < CONFIG.episode_duration
    assert r.inputs.shape[1] == 3
    # eq. 15 only adds constraints: whatever it admits, "free" admits (and earlier or as early)
    free = cone_catchable(CONFIG, start_state(-0.5, 0.3, 3.0), rules="free")
    assert free.catchable and free.earliest_catch_time <= r.earliest_catch_time + 1e-9


def test_bad_input_raises():
    with pytest.raises(ValueError, match="rules"):
        cone_catchable(CONFIG, start_state(0, 0, 0), rules="nope")
    with pytest.raises(ValueError, match="NaN"):
        cone_catchable(CONFIG, np.full(8, np.nan))
    with pytest.raises(ValueError, match="shape"):
        cone_catchable(CONFIG, np.zeros(6))
    with pytest.raises(TypeError):
        ConeRelaxation({"dt": 0.05})


def _closed_loop(cells, act):
    """Run one episode per cell; returns (success, success within eq. 15, catch times)."""
    n = len(cells)
    env = BallCatchVectorEnv(num_envs=n, dynamics="nonlinear", p_y0_range=(0.0, 0.0))
    obs, _ = env.reset(seed=0, options={"p_z0": cells[:, 0], "p_x0": cells[:, 1],
                                        "v_bz": cells[:, 2]})
    live, ok, ok15 = np.ones(n, bool), np.zeros(n, bool), np.zeros(n, bool)
    t_hit = np.full(n, np.nan)
    for step in range(env.max_episode_steps):
        obs, _, term, trunc, info = env.step(act(obs, step, live, env.model))
        ended = live & (term | trunc)
        ok[ended] = info["is_success"][ended]
        ok15[ended] = ok[ended] & (info["constraint_violations"][ended] == 0)
        t_hit[ended & ok] = info["catch_time"][ended & ok]
        live &= ~ended
    return ok, ok15, t_hit


def _planner_act():
    planners = {}

    def act(obs, step, live, model):
        out = np.zeros((len(obs), 3), dtype=np.float32)
        for i in np.flatnonzero(live):
            p = planners.setdefault(i, NonlinearCatchPlanner(model))
            u = p.plan(obs[i].astype(float), model.config.max_episode_steps - step).u0
            out[i] = np.clip(model.to_normalized(u), -1, 1)
        return out
    return act


def _controller_act(cls):
    holder = {}

    def act(obs, step, live, model):
        ctrl = holder.setdefault("c", cls(model))
        return ctrl.predict(obs)[0]
    return act


GRID = np.array([(pz, px, vb) for pz in (-4.0, -1.0, 1.0) for px in (0.0, 1.5, 4.0)
                 for vb in (-1.0, 3.0, 8.0)])


@pytest.fixture(scope="module")
def bounds():
    return {rules: np.array([cone_catchable(CONFIG, start_state(*c), rules=rules).catchable
                             for c in GRID]) for rules in ("eq15", "free")}


@pytest.mark.parametrize("name", ["lqr", "mpc", "planner"])
def test_no_controller_beats_the_upper_bound(bounds, name):
    act = {"lqr": lambda: _controller_act(LQRController), "mpc": lambda: _controller_act(MPCController),
           "planner": _planner_act}[name]()
    ok, ok15, _ = _closed_loop(GRID, act)
    assert not np.any(ok15 & ~bounds["eq15"]), GRID[ok15 & ~bounds["eq15"]]
    assert not np.any(ok & ~bounds["free"]), GRID[ok & ~bounds["free"]]
    assert bounds["free"].sum() >= bounds["eq15"].sum() > 0
    if name == "planner":
        assert ok15.sum() >= 1


def test_the_plants_own_catch_lies_in_the_relaxation():
    """At the env's catch time, the relaxation's closest approach is within the radius."""
    cells = np.array([(-0.5, 0.3, 3.0), (-2.0, 2.0, 6.0), (2.0, 2.0, 6.0)])
    ok, ok15, t_hit = _closed_loop(cells, _planner_act())
    relax = ConeRelaxation(CONFIG, "eq15")
    assert ok15.all()
    for cell, t in zip(cells, t_hit):
        k = int(t // CONFIG.dt) + 1
        prog = relax.program(k)
        assert prog.set_start(start_state(*cell))
        res = prog.solve_catch(t - (k - 1) * CONFIG.dt)
        assert res.ok and res.distance <= CONFIG.catch_radius + 1e-6


@pytest.mark.parametrize("seed", range(3))
def test_relaxation_contains_random_plant_trajectories(seed):
    """Every point of the env's sub-step segments in the last step is a point of the relaxation.

    The relaxation is translation invariant in p, so moving the start by -q makes "q is a
    relaxed catch point at time tau" read "the relaxed closest approach at tau is 0"."""
    rng = np.random.default_rng(seed)
    cfg, k = CONFIG, 6
    relax = ConeRelaxation(cfg, "free")
    x0 = start_state(*rng.uniform(-1.0, 1.0, 2), rng.uniform(-3.0, 3.0))
    x0[3:5] = rng.uniform(-1.0, 1.0, 2)
    u = np.c_[rng.uniform(0, cfg.thrust_max, k), rng.uniform(-1, 1, (k, 2)) * cfg.body_rate_max]
    if seed == 0:  # full thrust straight up: the trajectory runs on the relaxation's boundary
        u = np.tile([cfg.thrust_max, 0.0, 0.0], (k, 1))
    h, n_sub = cfg.dt / cfg.plant_substeps, cfg.plant_substeps
    x = x0[:, None]
    for j in range(k - 1):
        x = nonlinear_step(x, u[j][:, None], cfg.dt, n_sub, cfg.catch_radius)[0]
    points = [x[:3, 0]]
    for _ in range(n_sub):  # the env's sub-steps of the last step, one at a time
        x = nonlinear_step(x, u[k - 1][:, None], h, 1, cfg.catch_radius)[0]
        points.append(x[:3, 0])
    prog = relax.program(k)
    for i in range(n_sub):
        for s in (0.0, 0.3, 0.5):
            q = (1 - s) * points[i] + s * points[i + 1]
            shifted = x0.copy()
            shifted[:3] -= q
            assert prog.set_start(shifted)
            res = prog.solve_catch((i + s) * h)
            assert res.ok and res.distance <= 1e-5, (i, s, res.distance)
            assert np.linalg.norm(q) > 1e-3  # a real test: q is not the ball itself
