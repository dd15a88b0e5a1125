"""Polygons: the 2-D convex hull and the exact projection of a polytope onto two coordinates."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

__all__ = ["convex_hull_2d", "projected_polygon"]

logger = logging.getLogger(__name__)


def convex_hull_2d(points: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Indices of the convex hull vertices of 2-D ``points`` in counterclockwise order.

    Monotone-chain construction; collinear and duplicate points are dropped (``tol``
    bounds the cross product treated as zero, in squared length units). Returns one
    index for a single point and two for a segment.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {pts.shape}")
    if len(pts) == 0:
        return np.zeros(0, dtype=int)
    order = np.lexsort((pts[:, 1], pts[:, 0]))

    def cross(o: int, a: int, b: int) -> float:
        return float((pts[a, 0] - pts[o, 0]) * (pts[b, 1] - pts[o, 1])
                     - (pts[a, 1] - pts[o, 1]) * (pts[b, 0] - pts[o, 0]))

    def chain(idx: np.ndarray) -> list[int]:
        out: list[int] = []
        for p in idx:
            while len(out) >= 2 and cross(out[-2], out[-1], p) <= tol:
                out.pop()
            out.append(int(p))
        return out

    lower = chain(order)
    upper = chain(order[::-1])
    hull = lower[:-1] + upper[:-1]
    if not hull:  # all points coincide
        return np.array([order[0]], dtype=int)
    # Merge coincident vertices (monotone chain can keep a duplicate of a point).
    uniq: list[int] = []
    for i in hull:
        if not any(np.allclose(pts[i], pts[j], rtol=0, atol=np.sqrt(max(tol, 0.0)) + 1e-15) for j in uniq):
            uniq.append(i)
    return np.array(uniq, dtype=int)


def projected_polygon(poly: Any, dims: tuple[int, int], tol: float, max_lps: int) -> np.ndarray:
    """Vertices of the projection of the polytope ``poly`` onto ``dims``: :meth:`Polytope.project`."""
    if (not isinstance(dims, (tuple, list, np.ndarray)) or len(dims) != 2
            or not all(isinstance(k, (int, np.integer)) for k in dims)):
        raise TypeError(f"dims must be a pair of ints, got {dims!r}")
    i, j = (int(k) for k in dims)
    if not (0 <= i < poly.dim and 0 <= j < poly.dim) or i == j:
        raise ValueError(f"dims must be two distinct coordinates in [0, {poly.dim}), got {dims!r}")
    if poly.is_empty():
        raise ValueError("cannot project an empty polytope")
    n_lps = 0

    def support2(direction: np.ndarray) -> np.ndarray:
        nonlocal n_lps
        n_lps += 1
        if n_lps > max_lps:
            raise RuntimeError(f"project: more than max_lps={max_lps} LPs; raise tol or max_lps")
        c = np.zeros(poly.dim)
        c[i], c[j] = direction
        val, x = poly.support(c)
        if x is None:
            raise ValueError(f"the projection onto {dims} is unbounded (direction {direction})")
        return np.array([x[i], x[j]])

    angles = np.arange(8) * (np.pi / 4)
    pts = [support2(np.array([np.cos(a), np.sin(a)])) for a in angles]
    P = np.array(pts)
    scale = max(1.0, float(np.ptp(P, axis=0).max()))
    eps = tol * scale
    confirmed: set[tuple[int, int]] = set()
    hull = convex_hull_2d(P, tol=(1e-12 * scale) ** 2)
    while True:
        if len(hull) == 1:
            break
        moved = False
        for k in range(len(hull)):
            a, b = int(hull[k]), int(hull[(k + 1) % len(hull)])
            if (a, b) in confirmed:
                continue
            e = P[b] - P[a]
            length = float(np.hypot(*e))
            if length <= eps:
                confirmed.add((a, b))
                continue
            normal = np.array([e[1], -e[0]]) / length
            p = support2(normal)
            if normal @ p > normal @ P[a] + eps:
                P = np.vstack([P, p])
                moved = True
            else:
                confirmed.add((a, b))
        if not moved:
            break
        hull = convex_hull_2d(P, tol=(1e-12 * scale) ** 2)
    logger.debug("project %s: %d vertices from %d LPs", dims, len(hull), n_lps)
    return P[hull].copy()
