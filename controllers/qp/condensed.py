"""Assembly of the MPC's condensed quadratic program (paper eq. 11-16), solver-free.

The decision variable is the input sequence U = [u(0); ...; u(N-1)] (3N). States are
eliminated, x(k) = Phi_k x0 + Gamma_k U, so only the linear cost term and the
constraint right-hand side depend on x0:

    minimize    1/2 U' H U + (F x0)' U
    subject to  lb <= U <= ub                  (inputs, hard)
                G U <= b0 + E x0               (states x(1)..x(N), terminal set)

Constant terms of the cost (in x0 alone) are dropped. Other formulations (a
thrust-cone SOCP, say) can be assembled beside this one from the same model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ballcatch_env import LinearModel

if TYPE_CHECKING:
    from ..sets import Polytope

__all__ = ["CondensedQP", "build_condensed_qp", "prediction_matrices", "soften"]


def prediction_matrices(A: np.ndarray, B: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Stacked predictions X = Phi x0 + Gamma U with X = [x(1); ...; x(N)].

    Returns Phi (8N, 8) and Gamma (8N, 3N).
    """
    n, m = B.shape
    Phi = np.zeros((n * N, n))
    Gamma = np.zeros((n * N, m * N))
    Ak = np.eye(n)
    for k in range(N):
        Ak = A @ Ak
        Phi[k * n:(k + 1) * n] = Ak
    for k in range(N):  # row block k is x(k+1)
        for j in range(k + 1):
            Gamma[k * n:(k + 1) * n, j * m:(j + 1) * m] = np.linalg.matrix_power(A, k - j) @ B
    return Phi, Gamma


@dataclass(frozen=True)
class CondensedQP:
    """Data of the condensed MPC QP; see the module docstring for the form.

    ``n_soft`` trailing variables (if any) are slacks of the softened rows; the last
    ``n_terminal`` rows of G are the terminal set's.
    """

    H: np.ndarray
    F: np.ndarray
    G: np.ndarray
    b0: np.ndarray
    E: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    c_soft: np.ndarray
    n_inputs: int
    horizon: int
    n_soft: int = 0
    n_terminal: int = 0

    @property
    def n_var(self) -> int:
        return self.H.shape[0]

    def q(self, x0: np.ndarray) -> np.ndarray:
        """Linear cost term for x0 (8,) (slack weights appended)."""
        q = self.F @ x0
        return np.concatenate([q, self.c_soft]) if self.n_soft else q

    def b(self, x0: np.ndarray) -> np.ndarray:
        """Right-hand side of G z <= b for x0 (8,)."""
        return self.b0 + self.E @ x0


def build_condensed_qp(
    model: LinearModel,
    horizon: int,
    Q: np.ndarray,
    R: np.ndarray,
    P: np.ndarray,
    terminal: Polytope | None = None,
) -> CondensedQP:
    """Condensed QP of eq. 11-16 for ``model``.

    Inputs u(0)..u(N-1) lie in [u_min, u_max]; the finite state bounds hold at
    x(1)..x(N) (x(0) is given); ``terminal`` (if any) constrains x(N).
    """
    N, n, m = horizon, model.n_states, model.n_inputs
    Phi, Gamma = prediction_matrices(model.A, model.B, N)
    Qbar = np.kron(np.eye(N), Q)
    Qbar[-n:, -n:] = P
    Rbar = np.kron(np.eye(N), R)
    H = Gamma.T @ Qbar @ Gamma + Rbar
    H = 0.5 * (H + H.T)
    F = Gamma.T @ Qbar @ Phi
    rows_G, rows_b, rows_E = [], [], []
    finite_hi = np.flatnonzero(np.isfinite(model.x_max))
    finite_lo = np.flatnonzero(np.isfinite(model.x_min))
    for k in range(N):
        Gk, Pk = Gamma[k * n:(k + 1) * n], Phi[k * n:(k + 1) * n]
        rows_G += [Gk[finite_hi], -Gk[finite_lo]]
        rows_b += [model.x_max[finite_hi], -model.x_min[finite_lo]]
        rows_E += [-Pk[finite_hi], Pk[finite_lo]]
    n_terminal = 0
    if terminal is not None:
        n_terminal = terminal.H.shape[0]
        GN, PN = Gamma[-n:], Phi[-n:]
        rows_G.append(terminal.H @ GN)
        rows_b.append(terminal.h)
        rows_E.append(-terminal.H @ PN)
    G = np.vstack(rows_G)
    b0 = np.concatenate(rows_b)
    E = np.vstack(rows_E)
    lb = np.tile(model.u_min, N)
    ub = np.tile(model.u_max, N)
    return CondensedQP(H=H, F=F, G=G, b0=b0, E=E, lb=lb, ub=ub, c_soft=np.zeros(0),
                       n_inputs=m, horizon=N, n_terminal=n_terminal)


def soften(qp: CondensedQP, weight: float, quadratic: float = 1.0,
           terminal_weight: float | None = None) -> CondensedQP:
    """Soften every row of G z <= b with a slack s >= 0: G z - s <= b.

    The slacks cost ``weight * sum(s) + quadratic / 2 * |s|^2``: an exact penalty
    (where the hard problem is feasible and ``weight`` exceeds its largest
    multiplier, the solution is unchanged); the small quadratic keeps the Hessian
    positive definite for active-set solvers. ``terminal_weight`` (default
    ``weight``) prices the terminal-set rows' slacks.
    """
    n_rows, nu = qp.G.shape
    c = np.full(n_rows, float(weight))
    if qp.n_terminal and terminal_weight is not None:  # the terminal rows come last
        c[n_rows - qp.n_terminal:] = float(terminal_weight)
    H = np.zeros((nu + n_rows, nu + n_rows))
    H[:nu, :nu] = qp.H
    H[nu:, nu:] = quadratic * np.eye(n_rows)
    G = np.hstack([qp.G, -np.eye(n_rows)])
    return CondensedQP(H=H, F=qp.F, G=G, b0=qp.b0, E=qp.E,
                       lb=np.concatenate([qp.lb, np.zeros(n_rows)]),
                       ub=np.concatenate([qp.ub, np.full(n_rows, np.inf)]),
                       c_soft=c, n_inputs=qp.n_inputs, horizon=qp.horizon, n_soft=n_rows,
                       n_terminal=qp.n_terminal)
