"""H-polytopes {x : H x <= h} with the LP-based operations the set computations need.

Everything here is exact up to LP tolerances: redundancy removal, the projection onto
two coordinates and the Chebyshev ball are computed with ``scipy.optimize.linprog``
(HiGHS). Nothing enumerates vertices in the full dimension, so the methods work on the
lifted (x, u_0..u_{N-1}) polytopes of dimension 8 + 3N as well as on the 8-D X_f.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from ballcatch_env.checks import is_integer

from .lp import NORM_EPS, irredundant_mask, lp_max
from .polygon import convex_hull_2d, projected_polygon
from .sampling import affine_hull, as_rng, hit_and_run

__all__ = ["Polytope", "convex_hull_2d"]

logger = logging.getLogger(__name__)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


class Polytope:
    """The polyhedron {x in R^d : H x <= h}.

    Parameters
    ----------
    H : array_like, shape (m, d)
        Inequality normals; m may be 0 (the whole space).
    h : array_like, shape (m,)
        Offsets.

    Attributes
    ----------
    H : ndarray, shape (m, d), read-only
    h : ndarray, shape (m,), read-only

    Notes
    -----
    Tolerances are distances: a point satisfies row i within ``tol`` when
    ``H_i x - h_i <= tol * ||H_i||``. Results of LPs (emptiness, boundedness, the
    Chebyshev ball) are cached on the instance, which is immutable.
    """

    def __init__(self, H: Any, h: Any) -> None:
        H = np.asarray(H, dtype=np.float64)
        h = np.asarray(h, dtype=np.float64)
        if H.ndim != 2:
            raise ValueError(f"H must be a 2-D array (m, d), got shape {H.shape}")
        if H.shape[1] < 1:
            raise ValueError("H must have at least one column (dimension d >= 1)")
        if h.ndim != 1 or h.shape[0] != H.shape[0]:
            raise ValueError(f"h must have shape ({H.shape[0]},) to match H {H.shape}, got {h.shape}")
        if not np.all(np.isfinite(H)):
            raise ValueError("H must be finite (drop rows of infinite bounds instead)")
        if not np.all(np.isfinite(h)):
            raise ValueError("h must be finite (drop rows of infinite bounds instead)")
        self._H = _readonly(H)
        self._h = _readonly(h)
        self._cache: dict[str, Any] = {}

    # ------------------------------------------------------------------ basics
    @property
    def H(self) -> np.ndarray:
        return self._H

    @property
    def h(self) -> np.ndarray:
        return self._h

    @property
    def dim(self) -> int:
        """Ambient dimension d."""
        return self._H.shape[1]

    @property
    def n_constraints(self) -> int:
        """Number of inequalities m."""
        return self._H.shape[0]

    @classmethod
    def from_box(cls, lower: Any, upper: Any) -> Polytope:
        """The box lower <= x <= upper; infinite bounds are left out."""
        lo = np.asarray(lower, dtype=np.float64).ravel()
        hi = np.asarray(upper, dtype=np.float64).ravel()
        if lo.shape != hi.shape or lo.size == 0:
            raise ValueError("lower and upper must be non-empty and of equal length, "
                             f"got {lo.shape}, {hi.shape}")
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
            raise ValueError("box bounds must not be NaN")
        eye = np.eye(lo.size)
        up, dn = np.isfinite(hi), np.isfinite(lo)
        H = np.vstack([eye[up], -eye[dn]])
        h = np.concatenate([hi[up], -lo[dn]])
        return cls(H, h)

    def _row_norms(self) -> np.ndarray:
        if "norms" not in self._cache:
            self._cache["norms"] = np.linalg.norm(self._H, axis=1)
        return self._cache["norms"]

    def normalized(self) -> Polytope:
        """Same set with unit-norm rows (zero rows kept as they are)."""
        n = self._row_norms()
        s = np.where(n > NORM_EPS, n, 1.0)
        return Polytope(self._H / s[:, None], self._h / s)

    def contains(self, x: Any, tol: float = 1e-9) -> bool | np.ndarray:
        """Whether points lie in the polytope.

        Parameters
        ----------
        x : array_like, shape (d,) or (n, d)
        tol : float
            Allowed distance outside each half-space.

        Returns
        -------
        bool for a single point, boolean ndarray (n,) for a batch.
        """
        x = np.asarray(x, dtype=np.float64)
        if x.ndim not in (1, 2) or x.shape[-1] != self.dim:
            raise ValueError(f"x must have shape ({self.dim},) or (n, {self.dim}), got {x.shape}")
        if tol < 0:
            raise ValueError(f"tol must be >= 0, got {tol}")
        slack = self._h + tol * np.maximum(self._row_norms(), 1.0 * (self._row_norms() <= NORM_EPS))
        ok = np.all(x @ self._H.T <= slack, axis=-1)
        return bool(ok) if x.ndim == 1 else ok

    # ------------------------------------------------------------------ LPs
    def support(self, c: Any) -> tuple[float, np.ndarray | None]:
        """max c'x over the polytope: (value, maximizer).

        The value is -inf (maximizer None) for an empty polytope and +inf (None) when
        c'x is unbounded above.
        """
        c = np.asarray(c, dtype=np.float64)
        if c.shape != (self.dim,):
            raise ValueError(f"c must have shape ({self.dim},), got {c.shape}")
        _, val, x = lp_max(c, self._H, self._h)
        return val, x

    def chebyshev_center(self) -> tuple[np.ndarray | None, float]:
        """Center and radius of the largest Euclidean ball inside the polytope.

        The radius is negative for an empty polytope (how far the half-spaces miss a
        common point, center None when zero rows make it infeasible outright), 0 for a
        non-empty polytope without interior and inf when balls of any size fit.
        """
        if "cheb" not in self._cache:
            norms = self._row_norms()
            zero = norms <= NORM_EPS
            if np.any(self._h[zero] < 0):
                self._cache["cheb"] = (None, -np.inf)
            else:
                A = np.hstack([self._H[~zero], norms[~zero, None]])
                c = np.zeros(self.dim + 1)
                c[-1] = 1.0
                status, val, z = lp_max(c, A, self._h[~zero])
                if status == "unbounded":
                    self._cache["cheb"] = (None, np.inf)
                elif status == "optimal":
                    self._cache["cheb"] = (z[:-1], val if val > 0 else (0.0 if val > -1e-12 else val))
                else:  # cannot happen for a free radius, but keep it explicit
                    self._cache["cheb"] = (None, -np.inf)
        return self._cache["cheb"]

    def chebyshev_radius(self) -> float:
        """Radius of the Chebyshev ball (see :meth:`chebyshev_center`)."""
        return self.chebyshev_center()[1]

    def has_interior(self, tol: float = 1e-6) -> bool:
        """True when a ball of radius > tol fits inside (the set is full-dimensional)."""
        return bool(self.chebyshev_radius() > tol)

    def is_empty(self) -> bool:
        """True when no point satisfies all inequalities (an LP feasibility check)."""
        if "empty" not in self._cache:
            status, _, _ = lp_max(np.zeros(self.dim), self._H, self._h)
            self._cache["empty"] = status == "infeasible"
        return self._cache["empty"]

    def is_bounded(self) -> bool:
        """True when the polytope is bounded (an empty one counts as bounded).

        The recession cone {y : H y <= 0} is {0} iff H has rank d and some lambda > 0
        has H' lambda = 0; that is one LP.
        """
        if "bounded" not in self._cache:
            if self.is_empty():
                self._cache["bounded"] = True
            elif self.n_constraints == 0 or np.linalg.matrix_rank(self._H) < self.dim:
                self._cache["bounded"] = False
            else:
                Hn = self.normalized().H
                m = self.n_constraints
                status, _, _ = lp_max(np.zeros(m), np.zeros((0, m)), np.zeros(0),
                                       A_eq=Hn.T, b_eq=np.zeros(self.dim), bounds=(1.0, None))
                self._cache["bounded"] = status == "optimal"
        return self._cache["bounded"]

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-coordinate (lower, upper) bounds from 2d LPs; +-inf where unbounded.

        Raises ValueError for an empty polytope.
        """
        if "box" not in self._cache:
            if self.is_empty():
                raise ValueError("the polytope is empty: it has no bounding box")
            lo, hi = np.empty(self.dim), np.empty(self.dim)
            eye = np.eye(self.dim)
            for i in range(self.dim):
                hi[i] = self.support(eye[i])[0]
                lo[i] = -self.support(-eye[i])[0]
            self._cache["box"] = (_readonly(lo), _readonly(hi))
        return self._cache["box"]

    # ------------------------------------------------------------------ redundancy
    def remove_redundant(self, tol: float = 1e-9) -> Polytope:
        """A new Polytope of the same set without redundant inequalities.

        Rows are scaled to unit norm; zero rows and duplicates go first (cheaply), then
        each remaining row is dropped when the LP max H_i x over the other kept rows
        stays within ``tol`` of h_i. An empty polytope comes back as the single row
        0'x <= -1.
        """
        if tol < 0:
            raise ValueError(f"tol must be >= 0, got {tol}")
        d = self.dim
        norms = self._row_norms()
        zero = norms <= NORM_EPS
        if np.any(self._h[zero] < -tol) or self.is_empty():
            return Polytope(np.zeros((1, d)), -np.ones(1))
        H = self._H[~zero] / norms[~zero, None]
        h = self._h[~zero] / norms[~zero]
        if len(h) == 0:
            return Polytope(np.zeros((0, d)), np.zeros(0))
        # Duplicates (same normal up to rounding): keep the tightest offset.
        key = np.round(H, 9)
        _, inverse = np.unique(key, axis=0, return_inverse=True)
        inverse = np.asarray(inverse).ravel()
        keep_idx = []
        for grp in np.unique(inverse):
            members = np.flatnonzero(inverse == grp)
            keep_idx.append(members[np.argmin(h[members])])
        keep_idx = np.sort(np.asarray(keep_idx))
        H, h = H[keep_idx], h[keep_idx]
        keep = irredundant_mask(H, h, tol)
        out = Polytope(H[keep], h[keep])
        logger.debug("remove_redundant: %d -> %d rows", self.n_constraints, out.n_constraints)
        return out

    # ------------------------------------------------------------------ projection
    def project(self, dims: tuple[int, int] = (0, 1), tol: float = 1e-7,
                max_lps: int = 10_000) -> np.ndarray:
        """Vertices of the projection onto coordinates ``dims`` (not a slice).

        The exact polygon {(x_i, x_j) : x in P} is built from support-function LPs:
        eight directions first, then for each edge of the current inner polygon the LP
        along its outward normal; a vertex is inserted whenever the support exceeds the
        edge by more than ``tol`` (relative to the polygon's extent), until no edge moves.
        The result is then exact up to ``tol``, because the polygon is inside the
        projection and every edge's half-plane contains it.

        Parameters
        ----------
        dims : pair of int
            The two coordinates, in plotting order (x-axis, y-axis).
        tol : float
            Edge-movement tolerance, relative to max(1, extent).
        max_lps : int
            Safety cap on the number of LPs.

        Returns
        -------
        ndarray (m, 2)
            Vertices in counterclockwise order (m = 1 for a point, 2 for a segment).

        Raises
        ------
        ValueError
            For bad dims, an empty polytope, or a projection unbounded in some direction.
        """
        return projected_polygon(self, dims, tol, max_lps)

    # ------------------------------------------------------------------ sampling
    def affine_hull(self, tol: float = 1e-7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A relative-interior point, a basis of the affine hull and the implicit equalities.

        Returns
        -------
        x0 : ndarray (d,)
            The Chebyshev center of the polytope within its affine hull.
        Z : ndarray (d, r)
            Orthonormal basis of the directions the polytope spans (r = its dimension).
        equalities : ndarray of int
            Indices of the rows that hold with equality on the whole polytope.

        Implicit equalities are found by LPs maximizing the total slack (capped at 1
        per row, in distance units) of the rows not yet shown to be strict; a slack
        above ``tol`` shows a row strict.
        """
        key = ("hull", tol)
        if key in self._cache:
            return self._cache[key]
        if self.is_empty():
            raise ValueError("the polytope is empty")
        out = affine_hull(self._H, self._h, tol)
        self._cache[key] = out
        return out

    def sample(self, n: int, rng: Any = None, burn_in: int | None = None,
               thin: int | None = None, n_chains: int | None = None, tol: float = 1e-7) -> np.ndarray:
        """Points inside the polytope from hit-and-run Markov chains.

        The chains start at the Chebyshev center of the polytope's affine hull and move
        within that hull, so lower-dimensional polytopes (implicit equalities) sample
        fine too. Directions are Gaussian, scaled per coordinate by the width of the
        bounding box (in hull coordinates), which keeps elongated sets mixing; this
        keeps the uniform distribution stationary.

        Parameters
        ----------
        n : int
            Number of points.
        rng : None, int or numpy Generator
            Randomness (seed for reproducible samples).
        burn_in, thin : int, optional
            Chain steps before the first sample and between samples (defaults 30 r and
            r, r the polytope's dimension).
        n_chains : int, optional
            Independent chains run side by side (default min(n, 64)).
        tol : float
            Implicit-equality tolerance (see :meth:`affine_hull`).

        Returns
        -------
        ndarray (n, d)

        Raises
        ------
        ValueError
            For an empty or unbounded polytope.
        """
        if not is_integer(n) or n < 0:
            raise ValueError(f"n must be a non-negative int, got {n!r}")
        gen = as_rng(rng)
        if self.is_empty():
            raise ValueError("cannot sample an empty polytope")
        if not self.is_bounded():
            raise ValueError("cannot sample an unbounded polytope")
        x0, Z, _ = self.affine_hull(tol)
        r = Z.shape[1]
        if n == 0:
            return np.zeros((0, self.dim))
        if r == 0:
            return np.tile(x0, (n, 1))
        G = self._H @ Z
        q = self._h - self._H @ x0
        # Rows constant on the hull (equalities, or parallel to it) do not limit the chord.
        active = np.linalg.norm(G, axis=1) > 1e-9 * np.maximum(self._row_norms(), 1.0)
        G, q = G[active], q[active]
        reduced = Polytope(G, q)
        lo, hi = reduced.bounding_box()
        width = np.maximum(hi - lo, 1e-12)
        return hit_and_run(G, q, width, x0, Z, n, gen, burn_in, thin, n_chains)

    # ------------------------------------------------------------------ printing
    def __repr__(self) -> str:
        parts = [f"dim={self.dim}", f"inequalities={self.n_constraints}"]
        if self.n_constraints * self.dim <= 20_000:  # a couple of small LPs: cheap
            if self.is_empty():
                parts.append("empty")
            else:
                parts.append("bounded" if self.is_bounded() else "unbounded")
        return f"Polytope({', '.join(parts)})"
