"""Tests of controllers.sets.polytope and controllers.sets (X_f, X_N, eq. 18 and 20)."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from state_samplers import random_states, state_grid

from ballcatch_env import BallCatchConfig, linear_model
from controllers.lqr import LQRController
from controllers.sets import (
    MaximalAdmissibleSetError,
    TerminalSet,
    admissible_constraints,
    controllability_rank,
    feasible_set_lifted,
    feasible_set_samples,
    lyapunov_decrease,
    maximal_admissible_set,
    terminal_set,
)
from controllers.sets.polytope import Polytope, convex_hull_2d

PX, PZ, VZ = 0, 2, 5


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def paper():
    model = linear_model(BallCatchConfig(constraints="paper"))
    lqr = LQRController(model)
    xf = terminal_set(model, lqr.K)
    return model, lqr, xf


@pytest.fixture(scope="module")
def physical():
    model = linear_model(BallCatchConfig(constraints="physical"))
    lqr = LQRController(model)
    xf = terminal_set(model, lqr.K)
    return model, lqr, xf


@pytest.fixture(scope="module")
def paper_samples(paper):
    return paper[2].sample(1500, rng=0)


def polygon_area(V: np.ndarray) -> float:
    x, y = V[:, 0], V[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def in_polygon(V: np.ndarray, pts: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """Points inside the CCW convex polygon V (independent of Polytope)."""
    pts = np.atleast_2d(pts)
    ok = np.ones(len(pts), dtype=bool)
    for k in range(len(V)):
        a, b = V[k], V[(k + 1) % len(V)]
        cross = (b[0] - a[0]) * (pts[:, 1] - a[1]) - (b[1] - a[1]) * (pts[:, 0] - a[0])
        ok &= cross >= -tol * max(1.0, np.hypot(*(b - a)))
    return ok


def rollout_admissible(model, K, x0: np.ndarray, steps: int = 100, tol: float = 1e-7) -> np.ndarray:
    """Whether the closed loop x+ = (A + BK) x keeps the state and input boxes, per x0.

    100 steps is ample: a state outside the maximal admissible set violates a constraint
    by step k* (< 20 here), and the closed loop contracts by ~0.8 per step.
    """
    A_K = model.A + model.B @ K
    x = np.atleast_2d(x0).copy()
    ok = np.ones(len(x), dtype=bool)
    for _ in range(steps):
        u = x @ K.T
        ok &= np.all((x >= model.x_min - tol) & (x <= model.x_max + tol), axis=1)
        ok &= np.all((u >= model.u_min - tol) & (u <= model.u_max + tol), axis=1)
        x = x @ A_K.T
    return ok


# ---------------------------------------------------------------------- LQR facts
@pytest.mark.parametrize("preset", ["paper", "physical"])
def test_dare_residual_and_gain(preset):
    model = linear_model(BallCatchConfig(constraints=preset))
    lqr = LQRController(model)
    A, B, P, Q, R, K = model.A, model.B, lqr.P, lqr.Q, lqr.R, lqr.K
    S = B.T @ P @ B + R
    residual = A.T @ P @ A - P - A.T @ P @ B @ np.linalg.solve(S, B.T @ P @ A) + Q
    assert np.abs(residual).max() <= 1e-9 * np.abs(P).max()
    np.testing.assert_allclose(K, -np.linalg.solve(S, B.T @ P @ A), atol=1e-10)
    # Closed-loop Lyapunov form of the DARE (eq. 14a-b).
    A_K = A + B @ K
    lyap = A_K.T @ P @ A_K + Q + K.T @ R @ K - P
    assert np.abs(lyap).max() <= 1e-9 * np.abs(P).max()
    assert np.max(np.abs(np.linalg.eigvals(A_K))) < 1


def test_controllability_rank():
    model = linear_model(BallCatchConfig(constraints="paper"))
    assert controllability_rank(model.A, model.B) == 8
    # Dropping the thrust column loses the (pz, vz) pair.
    assert controllability_rank(model.A, model.B[:, 1:]) == 6
    assert controllability_rank(np.eye(3), np.array([[1.0], [0.0], [0.0]])) == 1
    with pytest.raises(ValueError, match="square"):
        controllability_rank(np.zeros((2, 3)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="B"):
        controllability_rank(np.eye(3), np.zeros((2, 1)))


def test_admissible_constraints_match_boxes(paper):
    model, lqr, _ = paper
    F, g = admissible_constraints(model, lqr.K)
    # vx, vy, theta, phi two-sided (8 rows) and the three inputs two-sided (6 rows).
    assert F.shape == (14, 8) and g.shape == (14,)
    X = np.random.default_rng(3).normal(scale=[1, 1, 1, 6, 6, 10, 0.6, 0.6], size=(5000, 8))
    U = X @ lqr.K.T
    direct = (np.all((X >= model.x_min) & (X <= model.x_max), axis=1)
              & np.all((U >= model.u_min) & (U <= model.u_max), axis=1))
    assert 0 < direct.sum() < len(X)
    np.testing.assert_array_equal(np.all(X @ F.T <= g, axis=1), direct)
    # The controller object works as K too.
    F2, g2 = admissible_constraints(model, lqr)
    np.testing.assert_array_equal(F, F2)
    with pytest.raises(ValueError, match="K"):
        admissible_constraints(model, np.zeros((8, 3)))
    with pytest.raises(TypeError, match="LinearModel"):
        admissible_constraints("model", lqr.K)


# ---------------------------------------------------------------------- Algorithm 1, small cases
def test_maximal_admissible_set_shift_includes_t0():
    # x+ = (x2, 0) with |x1| <= 1: t = 0 gives |x1| <= 1, t = 1 gives |x2| <= 1, t = 2 is 0 <= 1.
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    F = np.array([[1.0, 0.0], [-1.0, 0.0]])
    g = np.ones(2)
    P, k = maximal_admissible_set(A, F, g)
    assert k == 1
    V = P.project((0, 1))
    np.testing.assert_allclose(sorted(map(tuple, V)), [(-1, -1), (-1, 1), (1, -1), (1, 1)], atol=1e-9)
    assert P.n_constraints == 4


def test_maximal_admissible_set_rotation():
    # x+ = 0.5 rot90 x = 0.5 (-x2, x1) with |x1| <= 1: t = 1 adds |x2| <= 2; t = 2 is |x1| <= 4.
    A = 0.5 * np.array([[0.0, -1.0], [1.0, 0.0]])
    F = np.array([[1.0, 0.0], [-1.0, 0.0]])
    P, k = maximal_admissible_set(A, F, np.ones(2))
    assert k == 1
    lo, hi = P.bounding_box()
    np.testing.assert_allclose(lo, [-1, -2], atol=1e-9)
    np.testing.assert_allclose(hi, [1, 2], atol=1e-9)
    assert P.n_constraints == 4


def test_maximal_admissible_set_unbounded_and_three_steps():
    # 3-D shift with the one-sided x1 + x2 <= 1: t=0 x1+x2, t=1 x2+x3, t=2 x3, t=3 trivial.
    A = np.diag([1.0, 1.0], k=1)
    P, k = maximal_admissible_set(A, np.array([[1.0, 1.0, 0.0]]), np.ones(1))
    assert k == 2
    assert P.n_constraints == 3 and not P.is_bounded()
    pts = np.random.default_rng(0).uniform(-3, 3, size=(4000, 3))
    expect = (pts[:, 0] + pts[:, 1] <= 1) & (pts[:, 1] + pts[:, 2] <= 1) & (pts[:, 2] <= 1)
    np.testing.assert_array_equal(P.contains(pts), expect)


def test_maximal_admissible_set_not_converging(caplog):
    A = 2.0 * np.eye(2)
    F = np.vstack([np.eye(2), -np.eye(2)])
    with pytest.raises(MaximalAdmissibleSetError, match="max_iter"):
        maximal_admissible_set(A, F, np.ones(4), max_iter=10)
    with caplog.at_level(logging.WARNING, logger="controllers.sets"):
        P, k = maximal_admissible_set(A, F, np.ones(4), max_iter=10, raise_on_failure=False)
    assert k == -1 and "did not converge" in caplog.text
    assert P.contains(np.zeros(2)) and not P.contains(np.array([0.01, 0.0]))


def test_maximal_admissible_set_bad_input():
    with pytest.raises(ValueError, match="A_K"):
        maximal_admissible_set(np.ones((2, 3)), np.eye(3), np.ones(3))
    with pytest.raises(ValueError, match="F"):
        maximal_admissible_set(np.eye(2), np.eye(3), np.ones(3))
    with pytest.raises(ValueError, match="g"):
        maximal_admissible_set(np.eye(2), np.eye(2), np.ones(3))
    with pytest.raises(ValueError, match="finite"):
        maximal_admissible_set(np.eye(2), np.eye(2), np.array([1.0, np.inf]))
    with pytest.raises(ValueError, match="max_iter"):
        maximal_admissible_set(np.eye(2), np.eye(2), np.ones(2), max_iter=-1)


# ---------------------------------------------------------------------- X_f (paper preset)
def test_terminal_set_is_polytope_with_k_star(paper):
    _, _, xf = paper
    assert isinstance(xf, TerminalSet) and isinstance(xf, Polytope)
    assert xf.dim == 8 and xf.k_star >= 1
    assert xf.contains(np.zeros(8))
    assert xf.is_bounded()
    assert "k_star" in repr(xf)


def test_terminal_set_minimal_k_star(paper):
    # With the rows up to k* - 1 only, some row at step k* is not implied (k* is the first).
    _, _, xf = paper
    F, g, A_K = xf.F, xf.g, xf.A_K
    powers = [np.linalg.matrix_power(A_K, t) for t in range(xf.k_star + 2)]
    H_prev = np.vstack([F @ powers[t] for t in range(xf.k_star)])
    prev = Polytope(H_prev, np.tile(g, xf.k_star))
    worst = max(prev.support(F[i] @ powers[xf.k_star])[0] - g[i] for i in range(len(g)))
    assert worst > 1e-6
    # ... and with rows up to k*, every row at k* + 1 is implied by X_f.
    worst = max(xf.support(F[i] @ powers[xf.k_star + 1])[0] - g[i] for i in range(len(g)))
    assert worst <= 1e-7


def test_terminal_set_samples_inside_and_invariant(paper, paper_samples):
    _, lqr, xf = paper
    S = paper_samples
    assert S.shape == (1500, 8)
    assert xf.contains(S).all()
    assert xf.contains(S @ xf.A_K.T, tol=1e-7).all()
    # Samples spread over the set rather than sitting at the center.
    lo, hi = xf.bounding_box()
    spread = (S.max(0) - S.min(0)) / (hi - lo)
    assert spread.min() > 0.3


def test_terminal_set_within_constraints(paper, paper_samples):
    model, lqr, xf = paper
    F, g = xf.F, xf.g
    assert np.all(paper_samples @ F.T <= g + 1e-9)
    # Exactly: the LP maximum of every constraint row over X_f is within its bound.
    for i in range(len(g)):
        assert xf.support(F[i])[0] <= g[i] + 1e-8
    V = xf.project((PX, PZ))
    assert len(V) >= 3


def test_terminal_set_is_maximal(paper, paper_samples):
    # States just outside X_f violate a constraint somewhere along the closed loop, and
    # the states inside never do (a long independent rollout).
    model, lqr, xf = paper
    S = paper_samples[:400]
    assert rollout_admissible(model, lqr.K, S).all()
    out = S * 1.05
    outside = ~xf.contains(out, tol=1e-6)
    assert outside.sum() > 20
    assert not rollout_admissible(model, lqr.K, out[outside]).any()
    # Points in the bounding box: membership agrees with the rollout.
    lo, hi = xf.bounding_box()
    box = np.random.default_rng(5).uniform(lo, hi, size=(10000, 8))
    inside = xf.contains(box, tol=1e-7)
    assert inside.sum() > 0
    far = ~xf.contains(box, tol=1e-4)
    roll = rollout_admissible(model, lqr.K, box)
    assert roll[inside].all() and not roll[far].any()


def test_terminal_set_symmetry_px_asymmetry_pz(paper):
    _, _, xf = paper
    V = xf.project((PX, PZ))
    assert polygon_area(V) > 0  # counterclockwise
    mirrored = V * np.array([-1.0, 1.0])
    assert in_polygon(V, mirrored).all()
    assert in_polygon(mirrored[::-1], V).all()
    # Not symmetric in pz: the pz < 0 side (ball above the quadrotor) reaches further.
    pz_lo, pz_hi = V[:, 1].min(), V[:, 1].max()
    assert -pz_lo > 1.2 * pz_hi
    flipped = V * np.array([1.0, -1.0])
    assert not in_polygon(V, flipped).all()


def test_interior_paper_vs_physical(paper, physical):
    assert paper[2].has_interior()
    assert paper[2].chebyshev_radius() > 1e-3
    xf = physical[2]
    assert not xf.has_interior()
    assert xf.contains(np.zeros(8))
    lo, hi = xf.bounding_box()
    assert hi[PZ] - lo[PZ] < 1e-6 and hi[VZ] - lo[VZ] < 1e-6
    assert hi[PX] - lo[PX] > 1.0  # still wide in the horizontal states
    _, Z, eq = xf.affine_hull()
    assert Z.shape == (8, 6) and len(eq) >= 2
    S = xf.sample(300, rng=1)
    assert xf.contains(S).all() and np.abs(S[:, [PZ, VZ]]).max() < 1e-9
    assert S[:, PX].std() > 0.1
    V = xf.project((PX, PZ))  # a segment on pz = 0
    assert len(V) == 2 and np.abs(V[:, 1]).max() < 1e-9


def test_physical_terminal_set_is_the_vertical_rest_slice(paper, physical, paper_samples):
    # The x, y and z closed loops are decoupled: the physical X_f is the paper X_f with
    # pz = vz = 0 (the one-sided f >= 0 leaves the z part only the origin).
    paper_xf, physical_xf = paper[2], physical[2]
    assert physical_xf.k_star > paper_xf.k_star
    assert paper_xf.contains(physical_xf.sample(500, rng=3), tol=1e-7).all()
    flat = paper_samples.copy()
    flat[:, [PZ, VZ]] = 0.0
    assert physical_xf.contains(flat, tol=1e-7).all()
    shifted = flat.copy()
    shifted[:, PZ] = 1e-3
    assert not physical_xf.contains(shifted, tol=1e-7).any()


def test_lyapunov_margin(paper, paper_samples):
    _, lqr, xf = paper
    args = (xf.A_K, lqr.K, lqr.P, lqr.Q, lqr.R)
    margin = lyapunov_decrease(paper_samples, *args)
    assert margin.shape == (len(paper_samples),)
    X = paper_samples
    scale = 0.5 * np.einsum("ni,ij,nj->n", X, lqr.P, X)
    assert np.all(np.abs(margin) <= 1e-9 * scale + 1e-12)
    assert np.ndim(lyapunov_decrease(paper_samples[0], *args)) == 0
    # A smaller terminal weight breaks the decrease: margin = 0.1 l > 0.
    bad = lyapunov_decrease(paper_samples, xf.A_K, lqr.K, 0.9 * lqr.P, lqr.Q, lqr.R)
    assert bad.max() > 0
    # A random symmetric perturbation makes it positive somewhere too.
    E = np.random.default_rng(2).normal(size=(8, 8))
    Pp = lqr.P + 0.05 * np.abs(lqr.P).max() * (E + E.T)
    assert lyapunov_decrease(paper_samples, xf.A_K, lqr.K, Pp, lqr.Q, lqr.R).max() > 0
    with pytest.raises(ValueError, match="P"):
        lyapunov_decrease(paper_samples, xf.A_K, lqr.K, np.eye(3), lqr.Q, lqr.R)


# ---------------------------------------------------------------------- X_N
def sparse_feasible(model, xf: Polytope, N: int, x0: np.ndarray):
    """Independent LP: variables (x1..xN, u0..u_{N-1}) with the dynamics as equalities."""
    n, m = model.B.shape
    nx, nu = n * N, m * N
    A_eq = np.zeros((nx, nx + nu))
    b_eq = np.zeros(nx)
    for k in range(N):
        A_eq[k * n:(k + 1) * n, k * n:(k + 1) * n] = np.eye(n)
        A_eq[k * n:(k + 1) * n, nx + k * m:nx + (k + 1) * m] = -model.B
        if k == 0:
            b_eq[:n] = model.A @ x0
        else:
            A_eq[k * n:(k + 1) * n, (k - 1) * n:k * n] = -model.A
    bounds = [(lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None)
              for lo, hi in zip(model.x_min, model.x_max)] * N
    bounds += list(zip(model.u_min, model.u_max)) * N
    A_ub = np.zeros((xf.n_constraints, nx + nu))
    A_ub[:, (N - 1) * n:nx] = xf.H
    res = linprog(np.zeros(nx + nu), A_ub=A_ub, b_ub=xf.h, A_eq=A_eq, b_eq=b_eq,
                  bounds=bounds, method="highs")
    return res.status == 0, (res.x[nx:].reshape(N, m) if res.status == 0 else None)


@pytest.mark.parametrize("N", [1, 3])
def test_feasible_set_samples_agree_with_independent_lp(paper, N):
    model, _, xf = paper
    grid = state_grid((PX, PZ), ((-2.0, 2.0), (-14.0, 8.0)), (9, 12))
    X, feas = feasible_set_samples(model, xf, N, grid)
    assert X.shape == grid.shape and feas.dtype == bool
    assert 0 < feas.sum() < len(feas)
    for x0, f in zip(X, feas):
        ok, U = sparse_feasible(model, xf, N, x0)
        assert ok == f
        if ok:  # simulate the inputs and check every constraint directly
            x = x0
            for u in U:
                assert np.all(u >= model.u_min - 1e-7) and np.all(u <= model.u_max + 1e-7)
                x = model.step(x, u)
                assert not model.state_violation(x, tol=1e-7).any()
            assert xf.contains(x, tol=1e-6)


def test_feasible_set_samples_terminal_and_far(paper, paper_samples):
    model, lqr, xf = paper
    S = paper_samples[:60]
    for N in (1, 2, 8):
        _, feas = feasible_set_samples(model, xf, N, S)
        assert feas.all()
    # |px(N) - px0| <= N dt v_max and X_f bounds px: px0 = 50 is out of reach.
    far = np.zeros((3, 8))
    far[:, PX] = [50.0, -50.0, 0.0]
    far[2, PZ] = 500.0
    _, feas = feasible_set_samples(model, xf, 8, far)
    assert not feas.any()
    # The gain works in place of X_f (it is computed then).
    _, feas_k = feasible_set_samples(model, lqr.K, 1, S[:5])
    assert feas_k.all()


def test_feasible_set_lifted_projection(paper):
    model, _, xf = paper
    Vf = xf.project((PX, PZ))
    V1 = feasible_set_lifted(model, xf, 1).project((PX, PZ))
    V3 = feasible_set_lifted(model, xf, 3).project((PX, PZ))
    assert feasible_set_lifted(model, xf, 3).dim == 8 + 9
    # X_f in X_1 in X_3 (X_f is invariant under the admissible LQR law), strictly growing.
    assert in_polygon(V1, Vf).all() and in_polygon(V3, V1).all()
    assert polygon_area(V1) > polygon_area(Vf) * 1.01
    assert polygon_area(V3) > polygon_area(V1) * 1.01
    # A vertex of the projection is reached by some x0 whose other states may be nonzero:
    # feasibility of a point slightly inside agrees with the lifted polytope's LP.
    lifted = feasible_set_lifted(model, xf, 1)
    for v in V1:
        c = np.zeros(lifted.dim)
        c[[PX, PZ]] = v / np.linalg.norm(v)
        val, z = lifted.support(c)
        assert val == pytest.approx(v @ c[[PX, PZ]], abs=1e-6)
        _, feas = feasible_set_samples(model, xf, 1, z[:8])
        assert feas[0]
    pruned = feasible_set_lifted(model, xf, 1, prune=True)
    assert pruned.n_constraints <= lifted.n_constraints
    with pytest.raises(ValueError, match="N"):
        feasible_set_lifted(model, xf, 0)


def test_state_grid_and_random_states():
    G = state_grid((PX, PZ), ((-1, 1), (0, 2)), (3, 5), base=np.full(8, 0.5))
    assert G.shape == (15, 8)
    assert set(np.round(G[:, PX], 9)) == {-1.0, 0.0, 1.0}
    assert np.all(G[:, 1] == 0.5)
    R1 = random_states(100, (PX, PZ), ((-1, 1), (0, 2)), rng=4)
    R2 = random_states(100, (PX, PZ), ((-1, 1), (0, 2)), rng=4)
    np.testing.assert_array_equal(R1, R2)
    assert R1[:, PZ].min() >= 0 and R1[:, PZ].max() <= 2 and np.all(R1[:, 1] == 0)
    with pytest.raises(ValueError, match="bounds"):
        state_grid((PX, PZ), ((-1, 1),))


# ---------------------------------------------------------------------- Polytope
def test_polytope_validation_and_repr():
    with pytest.raises(ValueError, match="H must be a 2-D"):
        Polytope(np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="h must have shape"):
        Polytope(np.ones((3, 2)), np.ones(2))
    with pytest.raises(ValueError, match="H must be finite"):
        Polytope([[np.nan, 0.0]], [1.0])
    with pytest.raises(ValueError, match="h must be finite"):
        Polytope([[1.0, 0.0]], [np.inf])
    box = Polytope.from_box([0, 0], [1, 2])
    assert "dim=2" in repr(box) and "inequalities=4" in repr(box) and "bounded" in repr(box)
    with pytest.raises(ValueError):
        box.H[0, 0] = 5.0  # read-only
    empty = Polytope([[1.0], [-1.0]], [0.0, -1.0])
    assert empty.is_empty() and "empty" in repr(empty)
    assert not box.is_empty()
    assert "unbounded" in repr(Polytope([[1.0, 0.0]], [1.0]))


def test_contains_shapes():
    box = Polytope.from_box([0, 0], [1, 2])
    assert box.contains([0.5, 1.0]) is True
    assert box.contains(np.array([1.5, 1.0])) is False
    res = box.contains(np.array([[0.5, 1.0], [1.5, 1.0], [1.0 + 1e-12, 2.0]]))
    np.testing.assert_array_equal(res, [True, False, True])
    assert not box.contains([1.0 + 1e-6, 2.0])
    assert box.contains([1.0 + 1e-6, 2.0], tol=1e-5)
    with pytest.raises(ValueError, match="shape"):
        box.contains(np.zeros(3))


def test_chebyshev_and_interior():
    box = Polytope.from_box([0, 0], [2, 4])
    c, r = box.chebyshev_center()
    assert r == pytest.approx(1.0) and c[0] == pytest.approx(1.0)
    flat = Polytope.from_box([0, 0], [2, 0])
    assert flat.chebyshev_radius() == pytest.approx(0.0, abs=1e-12)
    assert box.has_interior() and not flat.has_interior()
    assert Polytope([[1.0], [-1.0]], [0.0, -1.0]).chebyshev_radius() < 0


def test_projection_box_and_rotated_square():
    box = Polytope.from_box([0, 2, -1], [1, 4, 1])
    V = box.project((0, 1))
    assert polygon_area(V) == pytest.approx(2.0)
    np.testing.assert_allclose(sorted(map(tuple, V)), [(0, 2), (0, 4), (1, 2), (1, 4)], atol=1e-9)
    Vt = box.project((1, 0))  # swapped axes
    np.testing.assert_allclose(sorted(map(tuple, Vt)), [(2, 0), (2, 1), (4, 0), (4, 1)], atol=1e-9)
    # |x| + |y| <= 1 (a square rotated by 45 deg) times z in [0, 1].
    H = np.array([[1, 1, 0], [1, -1, 0], [-1, 1, 0], [-1, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    diamond = Polytope(H, [1, 1, 1, 1, 1, 0])
    V = diamond.project((0, 1))
    assert len(V) == 4 and polygon_area(V) == pytest.approx(2.0)
    np.testing.assert_allclose(sorted(map(tuple, V)), [(-1, 0), (0, -1), (0, 1), (1, 0)], atol=1e-9)
    with pytest.raises(ValueError, match="distinct"):
        diamond.project((1, 1))
    with pytest.raises(ValueError, match="unbounded"):
        Polytope([[1.0, 0.0], [0.0, 1.0]], [1.0, 1.0]).project((0, 1))
    with pytest.raises(ValueError, match="empty"):
        Polytope([[1.0, 0.0], [-1.0, 0.0]], [0.0, -1.0]).project((0, 1))


def test_projection_is_not_slice():
    # |x - z| <= 0.1, |y| <= 1, 0 <= z <= 1: the projection onto (x, y) spans x in
    # [-0.1, 1.1]; the slice z = 0 only x in [-0.1, 0.1].
    H = np.array([[1, 0, -1], [-1, 0, 1], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    P = Polytope(H, [0.1, 0.1, 1, 1, 1, 0])
    V = P.project((0, 1))
    np.testing.assert_allclose(sorted(map(tuple, V)), [(-0.1, -1), (-0.1, 1), (1.1, -1), (1.1, 1)],
                               atol=1e-9)
    slice_z0 = Polytope(H[:, :2], P.h - H[:, 2] * 0.0).project((0, 1))
    assert polygon_area(V) == pytest.approx(2.4)
    assert polygon_area(slice_z0) == pytest.approx(0.4)
    # Skew in the projected plane too: (x, z) shows the parallelogram.
    W = P.project((0, 2))
    assert len(W) == 4 and polygon_area(W) == pytest.approx(0.2)


def random_polytope(seed: int, d: int, m: int) -> Polytope:
    rng = np.random.default_rng(seed)
    H = rng.normal(size=(m, d))
    H = np.vstack([H, np.eye(d), -np.eye(d)])  # keep it bounded
    h = np.concatenate([rng.uniform(0.5, 1.5, size=m), np.full(2 * d, 2.0)])
    return Polytope(H, h)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), d=st.integers(2, 5), m=st.integers(3, 25))
def test_projection_matches_support_function(seed, d, m):
    P = random_polytope(seed, d, m)
    V = P.project((0, d - 1))
    assert polygon_area(V) > 0
    rng = np.random.default_rng(seed + 1)
    for ang in rng.uniform(0, 2 * np.pi, size=12):
        n2 = np.array([np.cos(ang), np.sin(ang)])
        c = np.zeros(d)
        c[0], c[d - 1] = n2
        assert P.support(c)[0] == pytest.approx((V @ n2).max(), abs=1e-6)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), d=st.integers(1, 4), m=st.integers(1, 20))
def test_remove_redundant_preserves_set(seed, d, m):
    P = random_polytope(seed, d, m)
    rng = np.random.default_rng(seed)
    # Add redundant rows: scaled duplicates, looser copies, a zero row.
    extra_H = np.vstack([3.0 * P.H[:2], P.H[:2], np.zeros((1, d))])
    extra_h = np.concatenate([3.0 * P.h[:2], P.h[:2] + 0.5, [1.0]])
    Q = Polytope(np.vstack([P.H, extra_H]), np.concatenate([P.h, extra_h]))
    R = Q.remove_redundant()
    assert R.n_constraints <= P.n_constraints
    pts = rng.uniform(-2.5, 2.5, size=(3000, d))
    np.testing.assert_array_equal(R.contains(pts, tol=1e-9), Q.contains(pts, tol=1e-9))
    # Every kept row is needed: dropping it changes the set (its LP goes past h_i).
    for i in range(R.n_constraints):
        keep = np.arange(R.n_constraints) != i
        A = np.vstack([R.H[keep], R.H[i]])
        b = np.concatenate([R.h[keep], [R.h[i] + 1.0]])
        val = Polytope(A, b).support(R.H[i])[0]
        assert val > R.h[i] + 1e-9


def test_remove_redundant_survives_a_degenerate_lp():
    """HiGHS' dual simplex ended "model_status Unknown" on one of these LPs (a RuntimeError)."""
    P = random_polytope(54, 3, 17)
    Q = Polytope(np.vstack([P.H, 3.0 * P.H[:2], P.H[:2], np.zeros((1, 3))]),
                 np.concatenate([P.h, 3.0 * P.h[:2], P.h[:2] + 0.5, [1.0]]))
    R = Q.remove_redundant()
    pts = np.random.default_rng(0).uniform(-2.5, 2.5, size=(3000, 3))
    np.testing.assert_array_equal(R.contains(pts, tol=1e-9), Q.contains(pts, tol=1e-9))


def test_remove_redundant_box_and_empty():
    box = Polytope.from_box([0, 0, 0], [1, 1, 1])
    H = np.vstack([box.H, [[1, 1, 1]], [[1, 0, 0]], [[0, 0, 0]]])
    h = np.concatenate([box.h, [3.0], [1.0], [0.0]])
    R = Polytope(H, h).remove_redundant()
    assert R.n_constraints == 6
    assert Polytope([[1.0], [-1.0]], [0.0, -1.0]).remove_redundant().is_empty()


def test_sample_box_uniform_and_reproducible():
    box = Polytope.from_box([0, 0, 0], [1, 2, 4])
    S = box.sample(4000, rng=7)
    assert S.shape == (4000, 3) and box.contains(S).all()
    np.testing.assert_allclose(S.mean(0), [0.5, 1.0, 2.0], rtol=0.08)
    np.testing.assert_allclose((S < [0.5, 1.0, 2.0]).mean(0), 0.5, atol=0.06)
    np.testing.assert_array_equal(S, box.sample(4000, rng=7))
    assert box.sample(0).shape == (0, 3)
    with pytest.raises(ValueError, match="unbounded"):
        Polytope([[1.0, 0.0]], [1.0]).sample(5)
    with pytest.raises(ValueError, match="empty"):
        Polytope([[1.0], [-1.0]], [0.0, -1.0]).sample(5)
    with pytest.raises(TypeError, match="rng"):
        box.sample(5, rng="seed")


def test_sample_lower_dimensional():
    # A triangle in the plane z = 1 inside R^3.
    H = np.array([[0, 0, 1], [0, 0, -1], [-1, 0, 0], [0, -1, 0], [1, 1, 0]], float)
    P = Polytope(H, [1, -1, 0, 0, 1])
    assert not P.has_interior()
    S = P.sample(500, rng=0)
    assert P.contains(S).all()
    np.testing.assert_allclose(S[:, 2], 1.0, atol=1e-12)
    assert S[:, 0].std() > 0.1
    V = P.project((0, 1))
    assert len(V) == 3 and polygon_area(V) == pytest.approx(0.5)


def test_convex_hull_2d():
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.5, 0.0], [1, 1]])
    idx = convex_hull_2d(pts)
    assert len(idx) == 4 and polygon_area(pts[idx]) == pytest.approx(1.0)
    assert len(convex_hull_2d(np.array([[1.0, 1.0], [1.0, 1.0]]))) == 1
    assert len(convex_hull_2d(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))) == 2


# ------------------------------------------------------------------ cache
def test_admissible_sets_are_cached_by_their_exact_inputs(paper):
    import controllers.sets as sets_module
    import controllers.sets.set_cache as set_cache

    model, lqr, _ = paper
    A_K = model.A + model.B @ lqr.K
    F, g = sets_module.admissible_constraints(model, lqr.K)
    set_cache.clear_admissible_sets()
    first, k1 = sets_module.maximal_admissible_set(A_K, F, g)
    again, k2 = sets_module.maximal_admissible_set(A_K, F, g)
    assert k1 == k2 and len(set_cache.cached_admissible_sets()) == 1
    np.testing.assert_array_equal(first.H, again.H)
    np.testing.assert_array_equal(first.h, again.h)
    # any change of the inputs is a new computation
    sets_module.maximal_admissible_set(A_K, F, g * 1.01)
    sets_module.maximal_admissible_set(A_K, F, g, tol=1e-8)
    assert len(set_cache.cached_admissible_sets()) == 3
    # another process's results: export, forget, adopt, and the next call is a hit
    exported = set_cache.cached_admissible_sets()
    set_cache.clear_admissible_sets()
    set_cache.add_admissible_sets(exported)
    hit, k3 = sets_module.maximal_admissible_set(A_K, F, g)
    assert k3 == k1
    np.testing.assert_array_equal(hit.H, first.H)
    np.testing.assert_array_equal(hit.h, first.h)


@pytest.mark.parametrize("bad, exc", [
    ([], TypeError),
    ({"k": (np.zeros((2, 8)), np.zeros(2))}, TypeError),
    ({"k": (np.zeros((2, 8)), np.zeros(3), 0)}, ValueError),
    ({"k": (np.zeros((2, 8)), np.zeros(2), -1)}, ValueError),
])
def test_add_admissible_sets_rejects_bad_entries(bad, exc):
    from controllers.sets.set_cache import add_admissible_sets

    with pytest.raises(exc):
        add_admissible_sets(bad)
