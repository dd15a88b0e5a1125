"""The linear MPC: exactness against independent solves, X_f behaviour, fallbacks, interface."""

from __future__ import annotations

import clarabel
import gymnasium as gym
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import ballcatch_env  # noqa: F401
from ballcatch_env import BallCatchConfig, linear_model
from controllers import LQRController
from controllers.mpc import MPCController
from controllers.qp.backends import QPResult

PRESETS = ("physical", "paper")


@pytest.fixture(scope="module", params=PRESETS)
def setup(request):
    model = linear_model(BallCatchConfig(constraints=request.param))
    return model, MPCController(model)


def random_states(n, seed, scale=1.0):
    """States like the env's, some far enough that thrust, rate and tilt bounds bind."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 8))
    x[:, 0:3] = scale * rng.uniform(-4, 4, (n, 3))
    x[:, 3:5] = rng.uniform(-3, 3, (n, 2))
    x[:, 5] = rng.uniform(-8, 8, n)
    x[:, 6:8] = rng.uniform(-0.4, 0.4, (n, 2))
    x[:, 3:] *= scale
    return x


def sparse_reference_u0(model, mpc, x0):
    """Independent formulation: states kept as variables with equality dynamics, Clarabel at 1e-12.

    Returns None where the hard problem is infeasible.
    """
    N, n, m = mpc.horizon, 8, 3
    nz = N * (n + m)  # z = [u0..u_{N-1}, x1..xN]
    iu = lambda k: slice(k * m, (k + 1) * m)  # noqa: E731
    ix = lambda k: slice(N * m + (k - 1) * n, N * m + k * n)  # noqa: E731  (k = 1..N)
    Hm = np.zeros((nz, nz))
    for k in range(N):
        Hm[iu(k), iu(k)] = mpc.R
    for k in range(1, N):
        Hm[ix(k), ix(k)] = mpc.Q
    Hm[ix(N), ix(N)] = mpc.P
    Aeq, beq = [], []
    for k in range(N):
        row = np.zeros((n, nz))
        row[:, ix(k + 1)] = np.eye(n)
        row[:, iu(k)] = -model.B
        if k == 0:
            beq.append(model.A @ x0)
        else:
            row[:, ix(k)] = -model.A
            beq.append(np.zeros(n))
        Aeq.append(row)
    Ain, bin_ = [], []
    for k in range(N):
        for i in range(m):
            r = np.zeros(nz)
            r[iu(k).start + i] = 1
            Ain += [r, -r]
            bin_ += [model.u_max[i], -model.u_min[i]]
    for k in range(1, N + 1):
        for i in range(n):
            r = np.zeros(nz)
            r[ix(k).start + i] = 1
            if np.isfinite(model.x_max[i]):
                Ain.append(r)
                bin_.append(model.x_max[i])
            if np.isfinite(model.x_min[i]):
                Ain.append(-r)
                bin_.append(-model.x_min[i])
    if mpc.terminal_set is not None:
        T = mpc.terminal_set
        rows = np.zeros((T.H.shape[0], nz))
        rows[:, ix(N)] = T.H
        Ain += list(rows)
        bin_ += list(T.h)
    A = sp.csc_matrix(np.vstack([np.vstack(Aeq), np.array(Ain)]))
    b = np.concatenate([np.concatenate(beq), np.array(bin_)])
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-12
    s.max_iter = 400
    cones = [clarabel.ZeroConeT(N * n), clarabel.NonnegativeConeT(len(bin_))]
    solver = clarabel.DefaultSolver(sp.triu(sp.csc_matrix(Hm)).tocsc(), np.zeros(nz), A, b, cones, s)
    r = solver.solve()
    if r.status in (clarabel.SolverStatus.PrimalInfeasible, clarabel.SolverStatus.AlmostPrimalInfeasible):
        return None
    assert r.status == clarabel.SolverStatus.Solved, r.status
    return np.array(r.x)[:m]


def test_terminal_set_choice():
    phys = MPCController(linear_model(BallCatchConfig(constraints="physical")))
    paper = MPCController(linear_model(BallCatchConfig(constraints="paper")))
    assert phys.terminal_set is None  # X_f has no interior under f >= 0
    assert paper.terminal_set is not None and paper.terminal_set.has_interior()
    forced = MPCController(linear_model(BallCatchConfig(constraints="paper")), terminal=False)
    assert forced.terminal_set is None


def test_u0_matches_independent_sparse_solve(setup):
    model, mpc = setup
    mpc_noshort = MPCController(model, lqr_shortcut=False)
    # Under the paper set the terminal constraint makes far states infeasible: stay closer.
    X = random_states(40, seed=1, scale=1.0 if model.constraints == "physical" else 0.2)
    active = 0
    compared = 0
    for x in X:
        ref = sparse_reference_u0(model, mpc_noshort, x)
        u = mpc_noshort.control(x)
        info = mpc_noshort.last_info[0]
        if ref is None:
            assert info.softened or info.fallback
            continue
        assert not info.softened and not info.fallback
        np.testing.assert_allclose(u, np.clip(ref, model.u_min, model.u_max), atol=1e-4)
        compared += 1
        active += bool(np.any(np.isclose(u, model.u_min, atol=1e-6) | np.isclose(u, model.u_max, atol=1e-6)))
    assert compared >= 20
    assert active >= 5  # the comparison covered active input constraints


def test_daqp_backend_matches_clarabel(setup):
    model, mpc = setup
    fast = MPCController(model, solver="daqp")
    worst = 0.0
    for x in random_states(60, seed=2):
        u_c, u_d = mpc.control(x), fast.control(x)
        assert mpc.last_info[0].softened == fast.last_info[0].softened
        worst = max(worst, float(np.abs(u_c - u_d).max()))
    assert worst < 1e-4


def test_mpc_equals_lqr_inside_terminal_set():
    model = linear_model(BallCatchConfig(constraints="paper"))
    mpc = MPCController(model, lqr_shortcut=False)
    xs = mpc.terminal_set.sample(30, rng=np.random.default_rng(0))
    assert mpc.terminal_set.contains(xs).all()
    for x in xs:
        u = mpc.control(x)
        assert mpc.last_info[0].status != "lqr_shortcut"
        np.testing.assert_allclose(u, mpc.K @ x, atol=1e-4)
    short = MPCController(model)
    u = short.control(xs[0])
    assert short.last_info[0].lqr_shortcut
    np.testing.assert_array_equal(u, np.clip(short.K @ xs[0], model.u_min, model.u_max))
    np.testing.assert_allclose(u, short.K @ xs[0], atol=1e-12)


def test_infeasible_state_is_softened_with_admissible_input():
    model = linear_model()
    mpc = MPCController(model)
    x = np.zeros(8)
    x[3] = model.x_max[3] + 1.0  # vx beyond v_max: x(1) cannot return into the box
    x[2] = 1.0
    u = mpc.control(x)
    info = mpc.last_info[0]
    assert info.softened and not info.fallback and info.slack > 0.1
    assert np.all(u >= model.u_min) and np.all(u <= model.u_max)
    assert u[1] == pytest.approx(model.u_min[1])  # pitches back as hard as allowed


def test_solver_failure_falls_back_to_clipped_lqr(monkeypatch, caplog):
    model = linear_model()
    mpc = MPCController(model)

    def broken(q, b):
        return QPResult(z=None, status="NumericalError", iterations=3, solve_time=0.0, ok=False,
                        infeasible=False)

    monkeypatch.setattr(mpc._hard, "solve_vectors", broken)
    monkeypatch.setattr(mpc._soft, "solve_vectors", broken)
    x = random_states(1, seed=5)[0]
    u = mpc.control(x)
    assert mpc.last_info[0].fallback and mpc.last_info[0].status == "fallback"
    np.testing.assert_array_equal(u, LQRController(model).control(x))
    actions, _ = mpc.predict(random_states(3, seed=6))  # never raises into the loop
    assert actions.shape == (3, 3) and all(i.fallback for i in mpc.last_info)


def test_predict_interface_single_and_batched(setup):
    model, mpc = setup
    X = random_states(5, seed=3).astype(np.float32)
    batch, state = mpc.predict(X, state=None, episode_start=None, deterministic=True)
    assert batch.shape == (5, 3) and batch.dtype == np.float32 and state is None
    assert np.all(np.abs(batch) <= 1)
    for i in range(5):
        single, _ = mpc.predict(X[i])
        assert single.shape == (3,)
        np.testing.assert_array_equal(single, batch[i])
    np.testing.assert_allclose(model.to_physical(batch[0]), mpc.control(X[0]), atol=1e-5)


@pytest.mark.parametrize("bad", [np.full(8, np.nan), np.zeros(7), np.zeros((2, 10)), [np.inf] + [0] * 7])
def test_bad_observation_raises(bad):
    mpc = MPCController(linear_model())
    with pytest.raises(ValueError):
        mpc.predict(bad)
    with pytest.raises(ValueError):
        LQRController(linear_model()).predict(bad)


def test_bad_arguments_raise():
    model = linear_model()
    with pytest.raises(ValueError, match="horizon"):
        MPCController(model, horizon=0)
    with pytest.raises(ValueError, match="solver"):
        MPCController(model, solver="gurobi")
    with pytest.raises(ValueError, match="Q"):
        MPCController(model, Q=np.eye(3))
    with pytest.raises(ValueError, match="P"):
        MPCController(model, P=-np.eye(8))
    with pytest.raises(ValueError, match="terminal_soft_weight"):
        MPCController(model, terminal_soft_weight=0.0)
    with pytest.raises(TypeError, match="LinearModel"):
        MPCController("model")


@pytest.mark.parametrize("dynamics", ["linear", "nonlinear"])
def test_closed_loop_inputs_within_bounds_and_evaluate_policy(dynamics):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("BallCatch-v0", dynamics=dynamics))
    model = env.unwrapped.model
    for ctrl in (MPCController(model), LQRController(model)):
        obs, _ = env.reset(seed=0)
        for _ in range(30):
            a, _ = ctrl.predict(obs)
            u = ctrl.control(obs)
            assert np.all(u >= model.u_min - 1e-12) and np.all(u <= model.u_max + 1e-12)
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                obs, _ = env.reset()
        rewards, lengths = evaluate_policy(ctrl, env, n_eval_episodes=5, return_episode_rewards=True)
        assert len(rewards) == 5 and all(np.isfinite(rewards))


def test_mpc_catches_the_paper_default_case():
    env = gym.make("BallCatch-v0")
    mpc = MPCController(env.unwrapped.model)
    obs, _ = env.reset(seed=0, options={"p_z0": -0.5, "p_x0": 0.3, "v_bz": 3.0, "p_y0": 0.0})
    for _ in range(30):
        obs, _, term, trunc, info = env.step(mpc.predict(obs)[0])
        if term or trunc:
            break
    assert info["is_success"]


@settings(max_examples=40, deadline=None)
@given(x=st.lists(st.floats(-30, 30, allow_nan=False), min_size=8, max_size=8),
       preset=st.sampled_from(PRESETS))
def test_any_finite_state_gives_finite_admissible_input(x, preset):
    mpc = _cached_mpc(preset)
    u = mpc.control(np.array(x))
    assert np.all(np.isfinite(u))
    assert np.all(u >= mpc.model.u_min) and np.all(u <= mpc.model.u_max)


def test_shortcut_input_is_admissible_on_the_flat_physical_terminal_set():
    """Regression (found by hypothesis): K x on the physical X_f was -1e-17 in f."""
    mpc = _cached_mpc("physical")
    x = np.array([0.125, 0, 0, 0, 0, 0, 0, 0.0])
    u = mpc.control(x)
    assert mpc.last_info[0].lqr_shortcut
    assert np.all(u >= mpc.model.u_min) and np.all(u <= mpc.model.u_max)


_CACHE: dict = {}


def _cached_mpc(preset):
    if preset not in _CACHE:
        _CACHE[preset] = MPCController(linear_model(BallCatchConfig(constraints=preset)))
    return _CACHE[preset]


def test_mpc_closed_loop_respects_state_constraints():
    """From the env's starts the hard problem stays feasible: no eq. 15 violation counted."""
    env = gym.make("BallCatch-v0")
    mpc = MPCController(env.unwrapped.model, solver="daqp")
    total = softened = 0
    for i in range(15):
        obs, _ = env.reset(seed=100 + i)
        while True:
            obs, _, term, trunc, info = env.step(mpc.predict(obs)[0])
            softened += mpc.last_info[0].softened
            if term or trunc:
                break
        total += info["constraint_violations"]
    assert softened == 0 and total == 0


def test_daqp_matches_clarabel_along_paper_closed_loops():
    """Regression: a warm-started daqp.Model returned infeasible 'optima' on these states.

    Along Clarabel closed loops from far starts of the paper grid (where the terminal
    constraint makes many steps infeasible), both backends agree on feasibility and u(0).
    """
    env = gym.make("BallCatch-v0", constraints="paper")
    model = env.unwrapped.model
    clar, fast = MPCController(model), MPCController(model, solver="daqp")
    steps = softened = 0
    worst = {False: 0.0, True: 0.0}
    for k, (pz, px, vb) in enumerate([(-8, -4, -2), (-8, -2, -2), (-6, -4, -2), (-4, -4, -2),
                                      (2, 6, 4), (-2, 3, 6), (6, -6, 10), (0, 8, 0),
                                      (-1, 1, 3), (0.5, -0.5, 2), (-2, 0.5, 4), (-0.5, 0.3, 3)]):
        obs, _ = env.reset(seed=k, options={"p_z0": pz, "p_x0": px, "v_bz": vb})
        while True:
            u_c, u_d = clar.control(obs), fast.control(obs)
            assert clar.last_info[0].softened == fast.last_info[0].softened
            soft = clar.last_info[0].softened
            softened += soft
            worst[soft] = max(worst[soft], float(np.abs(u_c - u_d).max()))
            steps += 1
            obs, _, term, trunc, _ = env.step(np.clip(model.to_normalized(u_c), -1, 1).astype(np.float32))
            if term or trunc:
                break
    assert softened > 20 and steps - softened > 20  # both kinds of step were compared
    assert worst[False] < 1e-4  # the hard QP: exact
    assert worst[True] < 1e-3  # softened: the 1e4 slack penalty dominates the objective


def test_softened_terminal_set_yields_before_the_state_constraints():
    """Outside X_N the softened problem drops X_f, not the tilt/speed limits (eq. 15)."""
    env = gym.make("BallCatch-v0", constraints="paper")
    model = env.unwrapped.model
    obs, _ = env.reset(seed=0, options={"p_z0": -4.0, "p_x0": -4.0, "v_bz": 2.0})
    results = {}
    for tw in (10.0, 1e4):
        mpc = MPCController(model, terminal_soft_weight=tw)
        obs, _ = env.reset(seed=0, options={"p_z0": -4.0, "p_x0": -4.0, "v_bz": 2.0})
        softened = 0
        while True:
            obs, _, term, trunc, info = env.step(mpc.predict(obs)[0])
            softened += mpc.last_info[0].softened
            if term or trunc:
                break
        results[tw] = (softened, info["constraint_violations"])
    assert results[10.0][0] > 0 and results[10.0][1] == 0
    assert results[1e4][1] > 0  # a terminal slack priced like eq. 15 breaks eq. 15
