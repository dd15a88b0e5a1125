"""Set computations of the paper's MPC: X_f (Algorithm 1), X_N (Algorithm 2), eq. 18 and 20.

* :func:`terminal_set` -- the maximal output admissible set of x+ = A_K x (Gilbert and
  Tan) under the state box and the input box applied to u = K x, with the constraints
  at t = 0 included (the paper's Algorithm 1 starts at t = 1, which leaves the first
  constraints out of X_f).
* :func:`feasible_set_lifted` -- the polytope of (x0, u_0..u_{N-1}) with admissible
  inputs, states and x(N) in X_f; its projection onto x0-coordinates is X_N.
* :func:`feasible_set_samples` -- Algorithm 2: one LP feasibility check per x0.

Under the "physical" preset (0 <= f) the LQR thrust K x must stay >= 0 along the whole
closed-loop trajectory; the (pz, vz) closed loop rotates, so that forces pz = vz = 0 and
X_f has no interior. The computation still terminates and returns that flat set.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ballcatch_env.checks import is_integer

from . import set_cache
from .gilbert_tan import MaximalAdmissibleSetError, maximal_admissible_set_uncached
from .lp import lp_max
from .polytope import Polytope

__all__ = [
    "controllability_rank",
    "admissible_constraints",
    "maximal_admissible_set",
    "MaximalAdmissibleSetError",
    "TerminalSet",
    "terminal_set",
    "feasible_set_lifted",
    "feasible_set_samples",
    "lyapunov_decrease",
]



def _matrix(name: str, a: Any, shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(a).__name__}") from exc
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != t for s, t in zip(shape, arr.shape)):
            want = tuple("?" if s is None else s for s in shape)
            raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def check_model(model: Any) -> None:
    for attr in ("A", "B", "u_min", "u_max", "x_min", "x_max"):
        if not hasattr(model, attr):
            raise TypeError(f"model must be a LinearModel (missing attribute {attr!r}), "
                            f"got {type(model).__name__}")


def gain_matrix(model: Any, K: Any) -> np.ndarray:
    if hasattr(K, "K") and not isinstance(K, np.ndarray):  # an LQRController
        K = K.K
    n, m = np.shape(model.A)[0], np.shape(model.B)[1]
    return _matrix("K", K, (m, n))


# ---------------------------------------------------------------------- eq. 18
def controllability_rank(A: Any, B: Any, tol: float | None = None) -> int:
    """Rank of the controllability matrix [B AB ... A^{n-1} B] (paper eq. 18).

    Parameters
    ----------
    A : array_like (n, n)
    B : array_like (n, m)
    tol : float, optional
        Singular-value threshold passed to ``numpy.linalg.matrix_rank``.
    """
    A = _matrix("A", A, (None, None))
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f"A must be square, got {A.shape}")
    B = _matrix("B", B, (n, None))
    blocks, M = [], B
    for _ in range(n):
        blocks.append(M)
        M = A @ M
    return int(np.linalg.matrix_rank(np.hstack(blocks), tol=tol))


# ---------------------------------------------------------------------- constraints
def admissible_constraints(model: Any, K: Any) -> tuple[np.ndarray, np.ndarray]:
    """Rows F x <= g of the state box and of the input box under u = K x.

    Parameters
    ----------
    model : LinearModel
    K : array_like (3, 8) or an object with attribute ``K``
        Gain with u = K x.

    Returns
    -------
    F : ndarray (s, 8)
        x_i <= x_max_i, -x_i <= -x_min_i for the finite state bounds, then
        K_j x <= u_max_j, -K_j x <= -u_min_j for the finite input bounds.
    g : ndarray (s,)
    """
    check_model(model)
    K = gain_matrix(model, K)
    n = K.shape[1]
    eye = np.eye(n)
    rows, rhs = [], []
    for M, lo, hi in ((eye, np.asarray(model.x_min), np.asarray(model.x_max)),
                      (K, np.asarray(model.u_min), np.asarray(model.u_max))):
        for i in range(M.shape[0]):
            if np.isfinite(hi[i]):
                rows.append(M[i])
                rhs.append(hi[i])
            if np.isfinite(lo[i]):
                rows.append(-M[i])
                rhs.append(-lo[i])
    if not rows:
        return np.zeros((0, n)), np.zeros(0)
    return np.array(rows), np.array(rhs)


# ---------------------------------------------------------------------- Algorithm 1
def maximal_admissible_set(A_K: Any, F: Any, g: Any, max_iter: int = 500, tol: float = 1e-9,
                           raise_on_failure: bool = True, max_lps: int | None = None,
                           ) -> tuple[Polytope | None, int]:
    """Maximal output admissible set O = {x : F A_K^t x <= g for all t >= 0}.

    Gilbert and Tan's algorithm (the paper's Algorithm 1, with t indexed from 0): with
    P_k = {x : F A_K^t x <= g, t = 0..k}, stop at the first k* where every row of
    F A_K^(k*+1) x <= g is implied by P_k* (one LP per row), and return P_k*.

    Only rows not implied are added, so the LPs stay small, and a row implied once is
    implied at every later step (A_K P_k lies in P_(k-1)), so it gets no more LPs. The
    result is pruned of rows made redundant by later ones; rows whose LP maximizer
    (a witness) satisfies all other final rows are kept without another LP.

    Parameters
    ----------
    A_K : array_like (n, n)
        Closed-loop matrix (asymptotically stable for the iteration to converge on
        a bounded set).
    F : array_like (s, n), g : array_like (s,)
        Output constraints F x <= g.
    max_iter : int
        Largest k tried.
    tol : float
        A row counts as implied when its LP maximum exceeds its bound by at most tol
        (rows scaled to unit norm at t = 0, so tol is a distance).
    raise_on_failure : bool
        Raise :class:`MaximalAdmissibleSetError` when max_iter is reached (default);
        otherwise log a warning and return (P_max_iter, -1).
    max_lps : int, optional
        Give up once the iteration needs more LPs than this: (None, -2), not cached.

    Returns
    -------
    (Polytope, k_star)
        k_star is -1 when not converged (only with raise_on_failure=False), -2 (and
        the polytope None) when ``max_lps`` was reached.

    Notes
    -----
    Converged results are cached in this process by a hash of (A_K, F, g, max_iter,
    tol): the same inputs again return the same set at once (the
    ``controllers.sets.set_cache``; ``clear_admissible_sets()`` there forgets them).
    """
    A_K = _matrix("A_K", A_K, (None, None))
    n = A_K.shape[0]
    if A_K.shape != (n, n):
        raise ValueError(f"A_K must be square, got {A_K.shape}")
    F = _matrix("F", F, (None, n))
    g = _matrix("g", g, (F.shape[0],))
    if not is_integer(max_iter) or max_iter < 0:
        raise ValueError(f"max_iter must be a non-negative int, got {max_iter!r}")
    if tol < 0:
        raise ValueError(f"tol must be >= 0, got {tol}")
    key = set_cache.cache_key(A_K, F, g, int(max_iter), float(tol))
    hit = set_cache.lookup(key)
    if hit is not None:
        return Polytope(hit[0], hit[1]), hit[2]
    P, k_star = maximal_admissible_set_uncached(A_K, F, g, int(max_iter), float(tol), raise_on_failure,
                                                max_lps)
    if k_star >= 0:
        set_cache.store(key, P.H, P.h, k_star)
    return P, k_star


class TerminalSet(Polytope):
    """X_f as a :class:`Polytope` that also carries how it was computed.

    Attributes
    ----------
    k_star : int
        The Gilbert-Tan index: X_f = {x : F A_K^t x <= g, t = 0..k_star}.
    F, g : ndarray
        The admissible constraints (from :func:`admissible_constraints`).
    A_K : ndarray
        The closed-loop matrix.
    seconds : float
        Wall time of the call (a fraction of a millisecond when the set came from the
        cache of :func:`maximal_admissible_set`).
    interior : bool
        ``has_interior()`` at the default tolerance.
    """

    def __init__(self, H: Any, h: Any, *, k_star: int, F: np.ndarray, g: np.ndarray,
                 A_K: np.ndarray, seconds: float = float("nan")) -> None:
        super().__init__(H, h)
        self.k_star = int(k_star)
        self.F, self.g, self.A_K = F, g, A_K
        self.seconds = float(seconds)

    @property
    def interior(self) -> bool:
        return self.has_interior()

    def polytope(self) -> Polytope:
        """A plain Polytope of the same set."""
        return Polytope(self.H, self.h)

    def __repr__(self) -> str:
        return (f"TerminalSet(dim={self.dim}, inequalities={self.n_constraints}, "
                f"k_star={self.k_star}, interior={self.interior})")


def terminal_set(model: Any, K: Any, max_iter: int = 500, tol: float = 1e-9) -> TerminalSet:
    """The MPC's terminal set X_f for the model and the LQR gain K (u = K x).

    X_f is the maximal output admissible set of x+ = (A + B K) x under the state box
    and the input box on K x, constraints at t = 0 included.

    Parameters
    ----------
    model : LinearModel
    K : array_like (3, 8) or an LQRController
    max_iter, tol
        See :func:`maximal_admissible_set`.

    Returns
    -------
    TerminalSet
        A Polytope (use ``.H``, ``.h``, ``.contains``, ``.sample``) with ``k_star``.

    Examples
    --------
    >>> from ballcatch_env import BallCatchConfig, linear_model
    >>> from controllers.lqr import LQRController
    >>> model = linear_model(BallCatchConfig(constraints="paper"))
    >>> xf = terminal_set(model, LQRController(model).K)
    >>> xf.has_interior()
    True
    """
    return budgeted_terminal_set(model, K, max_iter, tol, None)


def budgeted_terminal_set(model: Any, K: Any, max_iter: int, tol: float,
                          max_lps: int | None) -> TerminalSet | None:
    check_model(model)
    K = gain_matrix(model, K)
    t0 = time.perf_counter()
    A_K = np.asarray(model.A) + np.asarray(model.B) @ K
    F, g = admissible_constraints(model, K)
    P, k_star = maximal_admissible_set(A_K, F, g, max_iter=max_iter, tol=tol, max_lps=max_lps)
    if P is None:
        return None
    seconds = time.perf_counter() - t0
    return TerminalSet(P.H, P.h, k_star=k_star, F=F, g=g, A_K=A_K, seconds=seconds)


# ---------------------------------------------------------------------- X_N
def _terminal_polytope(model: Any, K_or_terminal: Any) -> Polytope:
    if isinstance(K_or_terminal, Polytope):
        if K_or_terminal.dim != np.shape(model.A)[0]:
            raise ValueError(f"terminal set has dimension {K_or_terminal.dim}, "
                             f"the model {np.shape(model.A)[0]}")
        return K_or_terminal
    return terminal_set(model, K_or_terminal)


def _prediction_matrices(A: np.ndarray, B: np.ndarray, N: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """x(k) = Phi[k] x0 + Gam[k] U with U = (u_0, ..., u_{N-1}), k = 0..N."""
    n, m = B.shape
    Phi = [np.eye(n)]
    Gam = [np.zeros((n, m * N))]
    for k in range(1, N + 1):
        Phi.append(A @ Phi[-1])
        G = A @ Gam[-1]
        G[:, (k - 1) * m:k * m] += B
        Gam.append(G)
    return Phi, Gam


def feasible_set_lifted(model: Any, K_or_terminal: Any, N: int, constrain_x0: bool = False,
                        prune: bool = False) -> Polytope:
    """The polytope of (x0, u_0, ..., u_{N-1}) for which the N-step MPC problem is feasible.

    Constraints: u(k) in the input box (k = 0..N-1), x(k) in the state box
    (k = 1..N; also k = 0 with ``constrain_x0``) and x(N) in X_f. Its projection onto
    the x0-coordinates is the feasible set X_N, e.g. ``.project((0, 2))`` gives X_N in
    the (px, pz) plane (the paper's Fig. 2 shows X_1).

    Parameters
    ----------
    model : LinearModel
    K_or_terminal : Polytope (X_f) or a gain K (then X_f is computed)
    N : int
        Horizon, >= 1.
    constrain_x0 : bool
        Also require x(0) in the state box.
    prune : bool
        Remove redundant rows (one LP per row).

    Returns
    -------
    Polytope of dimension n + m N (x0 first, then u_0, u_1, ...).
    """
    check_model(model)
    if not is_integer(N) or N < 1:
        raise ValueError(f"N must be an int >= 1, got {N!r}")
    N = int(N)
    terminal = _terminal_polytope(model, K_or_terminal)
    A, B = np.asarray(model.A), np.asarray(model.B)
    n, m = B.shape
    Phi, Gam = _prediction_matrices(A, B, N)
    rows, rhs = [], []

    def add(Mx: np.ndarray, Mu: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        for i in range(Mx.shape[0]):
            row = np.concatenate([Mx[i], Mu[i]])
            if np.isfinite(hi[i]):
                rows.append(row)
                rhs.append(hi[i])
            if np.isfinite(lo[i]):
                rows.append(-row)
                rhs.append(-lo[i])

    x_min, x_max = np.asarray(model.x_min), np.asarray(model.x_max)
    u_min, u_max = np.asarray(model.u_min), np.asarray(model.u_max)
    for k in range(N):
        Su = np.zeros((m, m * N))
        Su[:, k * m:(k + 1) * m] = np.eye(m)
        add(np.zeros((m, n)), Su, u_min, u_max)
    for k in range(0 if constrain_x0 else 1, N + 1):
        add(Phi[k], Gam[k], x_min, x_max)
    Ht = np.hstack([terminal.H @ Phi[N], terminal.H @ Gam[N]])
    H = np.vstack([np.array(rows).reshape(-1, n + m * N), Ht])
    h = np.concatenate([np.array(rhs), terminal.h])
    P = Polytope(H, h)
    return P.remove_redundant() if prune else P


def feasible_set_samples(model: Any, terminal: Any, N: int, samples: Any,
                         constrain_x0: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The paper's Algorithm 2: which initial states admit a feasible N-step problem.

    For each x0 one LP feasibility problem in U = (u_0..u_{N-1}) is solved (HiGHS):
    inputs in the box, x(1..N) in the state box, x(N) in X_f.

    Parameters
    ----------
    model : LinearModel
    terminal : Polytope (X_f) or a gain K
    N : int
        Horizon, >= 1.
    samples : array_like (n, 8) or (8,)
        Initial states.
    constrain_x0 : bool
        Also require x0 in the state box.

    Returns
    -------
    samples : ndarray (n, 8)
    feasible : ndarray of bool (n,)
    """
    lifted = feasible_set_lifted(model, terminal, N, constrain_x0=constrain_x0)
    n = np.shape(model.A)[0]
    X = _matrix("samples", samples)
    X = np.atleast_2d(X)
    if X.ndim != 2 or X.shape[1] != n:
        raise ValueError(f"samples must have shape (n, {n}), got {np.shape(samples)}")
    Hx, Hu = lifted.H[:, :n], lifted.H[:, n:]
    feasible = np.zeros(len(X), dtype=bool)
    zero_c = np.zeros(Hu.shape[1])
    for s, x0 in enumerate(X):
        status, _, _ = lp_max(zero_c, Hu, lifted.h - Hx @ x0)
        feasible[s] = status == "optimal"
    return X, feasible


# ---------------------------------------------------------------------- eq. 20
def lyapunov_decrease(x: Any, A_K: Any, K: Any, P: Any, Q: Any, R: Any) -> np.ndarray:
    """Margin of eq. 20: V_f(A_K x) - V_f(x) + l(x, K x) for each state.

    V_f(x) = x'Px / 2 and l(x, u) = (x'Qx + u'Ru) / 2. A margin <= 0 means the
    Lyapunov decrease holds; with P from the DARE (and K its gain) it is 0 up to
    rounding, since then A_K' P A_K - P + Q + K'RK = 0.

    Parameters
    ----------
    x : array_like (8,) or (n, 8)
    A_K, K, P, Q, R : array_like
        (n, n), (m, n), (n, n), (n, n), (m, m).

    Returns
    -------
    ndarray () or (n,)
    """
    x = _matrix("x", x)
    if x.ndim not in (1, 2):
        raise ValueError(f"x must have shape (n,) or (k, n), got {x.shape}")
    n = x.shape[-1]
    A_K = _matrix("A_K", A_K, (n, n))
    K = _matrix("K", K, (None, n))
    m = K.shape[0]
    P = _matrix("P", P, (n, n))
    Q = _matrix("Q", Q, (n, n))
    R = _matrix("R", R, (m, m))
    xp = x @ A_K.T
    u = x @ K.T

    def quad(M: np.ndarray, z: np.ndarray) -> np.ndarray:
        return 0.5 * np.einsum("...i,ij,...j->...", z, M, z)

    return quad(P, xp) - quad(P, x) + quad(Q, x) + quad(R, u)
