"""Bad and extreme inputs of the LQR and MPC controllers: clear errors, bounded work (issue #10)."""

from __future__ import annotations

import numpy as np
import pytest

import controllers.sets.set_cache as set_cache
from ballcatch_env import BallCatchConfig, linear_model
from controllers import LQRController, MPCController, Polytope, terminal_set
from controllers.base import model_observation_limit
from controllers.mpc import MAX_HORIZON
from controllers.sets.xf_shortcuts import terminal_set_is_flat, terminal_set_within

PHYSICAL = linear_model(BallCatchConfig())
PAPER = linear_model(BallCatchConfig(constraints="paper"))


@pytest.fixture(scope="module")
def lqr():
    return LQRController(PHYSICAL)


@pytest.fixture(scope="module")
def mpc():
    return MPCController(PHYSICAL)


# ------------------------------------------------------------------ horizon
def test_horizon_beyond_the_limit_is_refused_before_any_work():
    with pytest.raises(ValueError, match=f"horizon.*MAX_HORIZON = {MAX_HORIZON}"):
        MPCController(PHYSICAL, horizon=MAX_HORIZON + 1)
    with pytest.raises(ValueError, match="horizon"):
        MPCController(PHYSICAL, horizon=1000)
    assert MPCController(PHYSICAL, horizon=MAX_HORIZON, lqr_shortcut=False).horizon == MAX_HORIZON


# ------------------------------------------------------------------ lazy X_f
def test_expensive_shortcut_set_turns_the_shortcut_off(monkeypatch):
    import controllers.mpc as mpc_module

    set_cache.clear_admissible_sets()
    slow = MPCController(PHYSICAL, R=1e5 * np.eye(3))  # X_f took 24 s here, then 33 s at the first solve
    assert slow.terminal_set is None and slow._shortcut_set is None
    assert not set_cache.cached_admissible_sets()  # no X_f: 0 <= f proved it flat by one LP
    slow.predict(np.zeros(8))
    assert not slow.last_info[0].lqr_shortcut and not set_cache.cached_admissible_sets()
    monkeypatch.setattr(mpc_module, "EAGER_XF_LPS", 10)  # the paper weights' X_f needs 84 LPs
    mpc, ref = MPCController(PHYSICAL), MPCController(PHYSICAL, lqr_shortcut=False)
    monkeypatch.setattr(mpc_module, "EAGER_XF_LPS", 256)
    fast = MPCController(PHYSICAL)
    x = np.array([0.05, -0.02, 0.0, 0.1, 0.0, 0.0, 0.02, 0.0])
    for ctrl in (mpc, ref, fast):
        ctrl.predict(x)
    assert not mpc.last_info[0].lqr_shortcut
    np.testing.assert_allclose(mpc.predict(x)[0], ref.predict(x)[0], atol=0)
    np.testing.assert_allclose(mpc.predict(x)[0], fast.predict(x)[0], atol=1e-4)


def test_cheap_shortcut_set_is_built_at_construction_and_identical():
    set_cache.clear_admissible_sets()
    mpc = MPCController(PHYSICAL)
    assert mpc._xf is not None and len(set_cache.cached_admissible_sets()) == 1
    set_cache.clear_admissible_sets()
    assert terminal_set_within(PHYSICAL, mpc.K, 10) is None and not set_cache.cached_admissible_sets()
    xf = terminal_set(PHYSICAL, mpc.K)
    np.testing.assert_array_equal(mpc._xf.H, xf.H)
    np.testing.assert_array_equal(mpc._xf.h, xf.h)
    assert mpc._xf.k_star == xf.k_star


@pytest.mark.parametrize("model, R, flat", [
    (PHYSICAL, None, True),           # 0 <= f: X_f is the flat pz = vz = 0 slice
    (PHYSICAL, 1e-3 * np.eye(3), False),  # the same bound, but X_f has an interior
    (PAPER, None, False),             # the origin strictly inside every bound
])
def test_flat_proof_agrees_with_the_computed_terminal_set(model, R, flat):
    lqr = LQRController(model, R=R)
    assert terminal_set_is_flat(model, lqr.K) is flat
    assert terminal_set(model, lqr.K).has_interior() is (not flat)


def test_auto_terminal_choice_is_unchanged():
    assert MPCController(PHYSICAL).terminal_set is None
    paper = MPCController(PAPER)
    xf = terminal_set(PAPER, paper.K)
    assert paper.terminal_set is not None and paper.terminal_set.n_constraints == xf.n_constraints
    assert MPCController(PHYSICAL, R=1e-3 * np.eye(3)).terminal_set.has_interior()


# ------------------------------------------------------------------ observations
@pytest.mark.parametrize("name", ["lqr", "mpc"])
def test_huge_finite_observations_are_refused(name, request):
    ctl = request.getfixturevalue(name)
    limit = model_observation_limit(ctl.model)
    for bad in (np.full(8, 1e308), np.r_[np.zeros(7), -2 * limit]):
        with pytest.raises(ValueError, match="observation limit"):
            ctl.predict(bad)
        with pytest.raises(ValueError, match="observation limit"):
            ctl.predict(np.vstack([np.zeros(8), bad]))
    with pytest.raises(ValueError, match="NaN or inf"):
        ctl.predict(np.r_[np.zeros(7), np.inf])
    edge = np.full(8, limit)
    for x in (edge, -edge):
        action, _ = ctl.predict(x)
        assert np.isfinite(action).all() and np.all(np.abs(action) <= 1)


# ------------------------------------------------------------------ weights
@pytest.mark.parametrize("Q, R, match", [
    (np.zeros((8, 8)), None, "detectable"),
    (np.diag([0, 0, 0, 1, 1, 1, 1, 1.0]), None, "detectable"),  # positions unweighted
    (np.triu(np.ones((8, 8))), None, "symmetric"),
    (-np.eye(8), None, "positive semidefinite"),
    (np.eye(7), None, r"shape \(8, 8\)"),
    (np.full((8, 8), np.nan), None, "finite"),
    (None, np.zeros((3, 3)), "positive definite"),
    (None, np.diag([1.0, 1.0, -1.0]), "positive definite"),
])
@pytest.mark.parametrize("cls", [LQRController, MPCController])
def test_bad_weights_get_a_clear_error(cls, Q, R, match):
    with pytest.raises(ValueError, match=match):
        cls(PHYSICAL, Q=Q, R=R)


def test_position_only_weights_are_accepted():
    lqr = LQRController(PHYSICAL, Q=np.diag([100, 100, 100, 0, 0, 0, 0, 0.0]))
    assert np.max(np.abs(np.linalg.eigvals(lqr.A_K))) < 1


# ------------------------------------------------------------------ terminal
@pytest.mark.parametrize("terminal, exc", [
    (np.array([1.0, 2.0]), TypeError),
    (np.eye(8), TypeError),
    ([True], TypeError),
    (1, TypeError),
    ("yes", ValueError),
])
def test_bad_terminal_names_the_allowed_values(terminal, exc):
    with pytest.raises(exc, match="terminal must be 'auto', True, False or a"):
        MPCController(PAPER, terminal=terminal)
    with pytest.raises(ValueError, match="terminal polytope must live in R.8"):
        MPCController(PAPER, terminal=Polytope(np.eye(3), np.ones(3)))


def test_numpy_bools_are_terminal_flags():
    assert MPCController(PHYSICAL, terminal=np.False_).terminal_set is None
    forced = MPCController(PAPER, terminal=np.True_)
    assert forced.terminal_set is not None and forced.terminal_set.has_interior()
