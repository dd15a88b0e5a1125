"""Sampling a polytope: its affine hull (implicit equalities) and hit-and-run chains within it."""

from __future__ import annotations

from typing import Any

import numpy as np

from .lp import NORM_EPS, lp_max

__all__ = ["affine_hull", "as_rng", "hit_and_run"]


def as_rng(rng: Any) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    raise TypeError(f"rng must be None, an int seed or a numpy Generator, got {type(rng).__name__}")


def affine_hull(H: np.ndarray, h: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x0, Z, equalities) of the nonempty {x : H x <= h}: :meth:`Polytope.affine_hull`."""
    d = H.shape[1]
    norms = np.linalg.norm(H, axis=1)
    zero = norms <= NORM_EPS
    rows = np.flatnonzero(~zero)
    Hn = H[rows] / norms[rows, None]
    hn = h[rows] / norms[rows]
    cand = np.ones(len(rows), dtype=bool)
    x_any = None
    while cand.any():
        nc = int(cand.sum())
        E = np.zeros((len(rows), nc))
        E[np.flatnonzero(cand), np.arange(nc)] = 1.0
        A = np.hstack([Hn, E])
        c = np.concatenate([np.zeros(d), np.ones(nc)])
        bounds = [(None, None)] * d + [(0.0, 1.0)] * nc
        status, _, z = lp_max(c, A, hn, bounds=bounds)
        if status != "optimal":
            raise RuntimeError(f"affine_hull: slack LP ended {status}")
        x_any = z[:d]
        s = z[d:]
        strict = s > tol
        if not strict.any():
            break
        idx = np.flatnonzero(cand)
        cand[idx[strict]] = False
    eq = rows[cand]
    if x_any is None:  # no nonzero rows at all
        x_any = np.zeros(d)
    if len(eq):
        HE = H[eq] / norms[eq, None]
        _, sv, vt = np.linalg.svd(HE)
        rank = int(np.sum(sv > 1e-9))
        Z = vt[rank:].T
    else:
        Z = np.eye(d)
    # Chebyshev center inside the affine hull: x = x_any + Z y.
    strict_rows = rows[~cand]
    x0 = x_any
    if Z.shape[1] and len(strict_rows):
        G = H[strict_rows] @ Z
        q = h[strict_rows] - H[strict_rows] @ x_any
        gn = np.linalg.norm(G, axis=1)
        ok = gn > 1e-9 * norms[strict_rows]
        A = np.hstack([G[ok], gn[ok, None]])
        c = np.zeros(Z.shape[1] + 1)
        c[-1] = 1.0
        status, _, z = lp_max(c, A, q[ok])
        if status == "optimal":
            x0 = x_any + Z @ z[:-1]
    return x0, Z, eq


def hit_and_run(G: np.ndarray, q: np.ndarray, width: np.ndarray, x0: np.ndarray, Z: np.ndarray, n: int,
                gen: np.random.Generator, burn_in: int | None, thin: int | None,
                n_chains: int | None) -> np.ndarray:
    """``n`` points x0 + Z y with G y <= q from hit-and-run chains: :meth:`Polytope.sample`."""
    r = Z.shape[1]
    burn_in = 30 * r if burn_in is None else int(burn_in)
    thin = max(1, r if thin is None else int(thin))
    n_chains = min(n, 64) if n_chains is None else max(1, int(n_chains))
    y = np.zeros((n_chains, r))
    per_chain = -(-n // n_chains)
    out = np.empty((n_chains * per_chain, r))
    filled = 0
    total = burn_in + per_chain * thin
    for step in range(1, total + 1):
        u = gen.standard_normal((n_chains, r)) * width
        a = u @ G.T  # (chains, m)
        s = np.maximum(q - y @ G.T, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = s / a
        t_hi = np.min(np.where(a > 0, ratio, np.inf), axis=1)
        t_lo = np.max(np.where(a < 0, ratio, -np.inf), axis=1)
        t = t_lo + (t_hi - t_lo) * gen.random(n_chains)
        y = y + t[:, None] * u
        if step > burn_in and (step - burn_in) % thin == 0:
            out[filled:filled + n_chains] = y
            filled += n_chains
    pts = x0 + out[:filled] @ Z.T
    idx = gen.permutation(filled)[:n]
    return pts[idx]
