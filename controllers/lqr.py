"""Infinite-horizon discrete LQR (paper eq. 13-14) on the model."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import solve_discrete_are

from ballcatch_env import LinearModel

from .base import Controller

__all__ = ["LQRController", "PAPER_Q", "PAPER_R", "dlqr", "check_weights"]

PAPER_Q = np.diag([100.0, 100.0, 100.0, 1.0, 1.0, 1.0, 1.0, 1.0])  # eq. 13
PAPER_R = np.diag([0.1, 0.1, 0.1])


def check_weights(Q: Any, R: Any) -> tuple[np.ndarray, np.ndarray]:
    """Defaults, shapes and definiteness of the weights (Q >= 0 symmetric 8x8, R > 0 3x3).

    Detectability of (A, Q), which the DARE also needs, is checked by :func:`dlqr`.
    """
    Q = PAPER_Q.copy() if Q is None else np.asarray(Q, dtype=np.float64)
    R = PAPER_R.copy() if R is None else np.asarray(R, dtype=np.float64)
    for name, m, n in (("Q", Q, 8), ("R", R, 3)):
        if m.shape != (n, n):
            raise ValueError(f"{name} must have shape ({n}, {n}), got {m.shape}")
        if not np.isfinite(m).all():
            raise ValueError(f"{name} must be finite")
        if not np.allclose(m, m.T):
            raise ValueError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(Q).min() < -1e-12:
        raise ValueError("Q must be positive semidefinite")
    if np.linalg.eigvalsh(R).min() <= 0:
        raise ValueError("R must be positive definite")
    return Q, R


def _unreached_modes_stable(A: np.ndarray, C: np.ndarray) -> bool:
    """Whether every mode of A that C does not observe is stable (detectability of (A, C)).

    The unobservable subspace is the null space of [C; CA; ...; CA^(n-1)]; A restricted
    to it must have spectral radius < 1. (An eigenvalue test at each computed eigenvalue
    would be fooled by the Jordan blocks of the model's integrators, whose eigenvalue 1
    is computed only to ~eps^(1/k).)
    """
    n = A.shape[0]
    blocks, M = [], C
    for _ in range(n):
        blocks.append(M)
        M = M @ A
    _, sv, vt = np.linalg.svd(np.vstack(blocks))
    rank = int(np.sum(sv > max(sv.max(initial=0.0), 1.0) * n * np.finfo(float).eps * 1e3))
    null = vt[rank:].T
    if null.shape[1] == 0:
        return True
    return bool(np.max(np.abs(np.linalg.eigvals(null.T @ A @ null))) < 1.0 - 1e-9)


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """DARE solution P and gain K with u = K x (note the sign, as in eq. 14c).

    K = -(B'PB + R)^-1 B'PA. The paper prints B'PA' in eq. 14c; A' is a typo.

    Raises
    ------
    ValueError
        If the DARE has no stabilizing solution: (A, B) not stabilizable, or (A, Q) not
        detectable (e.g. Q = 0 on the model's integrators, where scipy would fail with
        "Reordering of (A, B) failed"), or scipy fails otherwise.
    """
    if not _unreached_modes_stable(A.T, B.T):
        raise ValueError("(A, B) is not stabilizable: no LQR gain stabilizes the model")
    if not _unreached_modes_stable(A, Q):
        raise ValueError("Q must make (A, Q) detectable: every mode of the model that Q does not "
                         "weight must be stable, and the model's modes are integrators (eigenvalue 1), "
                         "so Q = 0 or a Q that misses a state chain has no stabilizing DARE solution")
    try:
        P = solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"the DARE for these Q and R has no stabilizing solution ({exc})") from None
    P = 0.5 * (P + P.T)
    K = -np.linalg.solve(B.T @ P @ B + R, B.T @ P @ A)
    if not (np.isfinite(P).all() and np.isfinite(K).all()):
        raise ValueError("the DARE for these Q and R gave a non-finite solution; rescale Q and R")
    return P, K


class LQRController(Controller):
    """u = clip(K x, u_min, u_max) with K from the DARE.

    Parameters
    ----------
    model : LinearModel
        ``env.unwrapped.model``.
    Q, R : array_like, optional
        Weights; the paper's eq. 13 by default.

    Attributes
    ----------
    P : ndarray (8, 8)
        DARE solution (the MPC's terminal weight).
    K : ndarray (3, 8)
        Gain, u = K x.
    """

    def __init__(self, model: LinearModel, Q: Any = None, R: Any = None) -> None:
        if not isinstance(model, LinearModel):
            raise TypeError(f"model must be a LinearModel (env.unwrapped.model), got {type(model).__name__}")
        self.model = model
        self.Q, self.R = check_weights(Q, R)
        self.P, self.K = dlqr(model.A, model.B, self.Q, self.R)

    @property
    def A_K(self) -> np.ndarray:
        """Closed-loop matrix A + B K."""
        return self.model.A + self.model.B @ self.K

    def control_batch(self, x: np.ndarray) -> np.ndarray:
        return np.clip(x @ self.K.T, self.model.u_min, self.model.u_max)

    def __repr__(self) -> str:
        return f"LQRController(dt={self.model.dt}, constraints={self.model.constraints!r})"
