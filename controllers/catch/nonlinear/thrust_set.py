"""Convex outer sets of the nonlinear plant's thrust accelerations over an attitude box.

The plant's relative acceleration is ``f R(theta, phi) e3 = f d(theta, phi)`` with
``d = [cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta)]``
(:func:`ballcatch_env.thrust_acceleration`). For f in [f_min, f_max] and the angles in a
box [theta_lo, theta_hi] x [phi_lo, phi_hi] that set is not convex. This module gives a
polyhedral-and-ball outer set of it:

    C = {a : |a| <= max(f_max, -f_min),  n_i . a <= s_i  (i = 1..m)},

with ``s_i`` the exact support value ``max over f, theta, phi of f n_i . d(theta, phi)``
(closed form, :func:`support`), so every such halfspace contains the whole set whatever
the normals are. The normals (:func:`box_normals`) are the facets of the convex hull
for a box symmetric about level: the two planes of the theta edges (great circles
through the origin), the two planes of the phi edges (small circles, at a_y = -+f_max
sin(phi_edge)), and the two planes through the origin and each phi edge's corners.
For a symmetric box [-T_th, T_th] x [-T_ph, T_ph] and 0 <= f <= f_max these with the
ball are the convex hull exactly:

    |a_x| <= tan(T_th) a_z,   |a_y| <= tan(T_ph) / cos(T_th) a_z,
    |a_y| <= f_max sin(T_ph),  |a| <= f_max,

every extreme point of that set being f_max d(theta, phi) with the angles in the box,
or the origin. For other boxes the same normals stay valid (their support values move
off zero), only less tight.
"""

from __future__ import annotations

import numpy as np

__all__ = ["N_NORMALS", "angle_intervals", "box_normals", "direction", "support", "set_rhs"]

#: Halfspaces per acceleration set (see :func:`box_normals`).
N_NORMALS = 6
_HALF_PI = 0.5 * np.pi


def direction(theta, phi) -> np.ndarray:
    """Thrust direction d(theta, phi) stacked on the last axis (..., 3)."""
    ax, ay, az = (np.asarray(c, dtype=float) for c in _unit_thrust(theta, phi))
    return np.stack(np.broadcast_arrays(ax, ay, az), axis=-1)


def _unit_thrust(theta, phi):
    from ballcatch_env import thrust_acceleration

    return thrust_acceleration(1.0, theta, phi)


def _max_cos(amp: np.ndarray, center: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """max over t in [lo, hi] of amp * cos(t - center) (amp >= 0), elementwise."""
    # The peak t = center + 2 pi m lies in [lo, hi] for some integer m?
    m = np.ceil((lo - center) / (2 * np.pi))
    inside = center + 2 * np.pi * m <= hi
    edge = np.maximum(np.cos(lo - center), np.cos(hi - center))
    return amp * np.where(inside, 1.0, edge)


def support(normals: np.ndarray, box) -> np.ndarray:
    """Exact max over theta, phi in ``box`` of n . d(theta, phi), for each row n of ``normals``.

    ``normals`` (..., m, 3) and ``box`` (..., 4) = [th_lo, th_hi, ph_lo, ph_hi] broadcast
    (one box per leading index); returns (..., m).

    n . d = cos(phi) g(theta) - n_y sin(phi) with g(theta) = n_x sin(theta) + n_z cos(theta)
    = R cos(theta - alpha). Where cos(phi) >= 0 the best theta maximizes g, where it is
    negative it minimizes g; each piece is then G cos(phi) - n_y sin(phi) = S cos(phi - beta),
    maximized in closed form over its phi interval.
    """
    n = np.asarray(normals, dtype=float)
    box = np.asarray(box, dtype=float)
    th_lo, th_hi, ph_lo, ph_hi = (box[..., i, None] for i in range(4))
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    amp, alpha = np.hypot(nx, nz), np.arctan2(nx, nz)
    g_max = _max_cos(amp, alpha, th_lo, th_hi)
    g_min = -_max_cos(amp, alpha + np.pi, th_lo, th_hi)
    best = np.full(np.broadcast_shapes(nx.shape, th_lo.shape), -np.inf)
    pieces = ((np.maximum(ph_lo, -_HALF_PI), np.minimum(ph_hi, _HALF_PI), g_max),
              (ph_lo, np.minimum(ph_hi, -_HALF_PI), g_min),
              (np.maximum(ph_lo, _HALF_PI), ph_hi, g_min))
    for lo, hi, g in pieces:
        valid = lo <= hi
        if np.any(valid):
            val = _max_cos(np.hypot(g, ny), np.arctan2(-ny, g), lo, hi)
            best = np.where(valid, np.maximum(best, val), best)
    return best


def set_rhs(normals: np.ndarray, box, f_min: float, f_max: float) -> np.ndarray:
    """Support values of {f d(theta, phi) : f in [f_min, f_max], angles in ``box``} (f_min <= 0).

    max over f of f * (n . d) is f_max max(n . d), or f_min min(n . d) = -f_min max(-n . d),
    or 0 (f = 0). Shapes as :func:`support`.
    """
    n = np.asarray(normals, dtype=float)
    up = f_max * support(n, box)
    down = -f_min * support(-n, box) if f_min < 0 else 0.0
    return np.maximum(0.0, np.maximum(up, down))


def box_normals(box) -> np.ndarray:
    """The :data:`N_NORMALS` outward normals (..., 6, 3) of the hull's facets for ``box`` (..., 4).

    Exact facets for boxes symmetric about level (see the module docstring); any box
    gives valid halfspaces once paired with :func:`set_rhs`.
    """
    box = np.asarray(box, dtype=float)
    th_lo, th_hi, ph_lo, ph_hi = (box[..., i] for i in range(4))
    out = np.zeros(box.shape[:-1] + (N_NORMALS, 3))
    out[..., 0, 0], out[..., 0, 2] = np.cos(th_hi), -np.sin(th_hi)   # a_x <= tan(th_hi) a_z
    out[..., 1, 0], out[..., 1, 2] = -np.cos(th_lo), np.sin(th_lo)   # a_x >= tan(th_lo) a_z
    out[..., 2, 1], out[..., 3, 1] = 1.0, -1.0                       # a_y <= .., a_y >= ..
    # Planes through the origin and the corners d(th_lo, ph), d(th_hi, ph): the normal is
    # d(th_lo, ph) x d(th_hi, ph), in closed form.
    th_mid, ph_mid = 0.5 * (th_lo + th_hi), 0.5 * (ph_lo + ph_hi)
    center = np.stack([np.cos(ph_mid) * np.sin(th_mid), -np.sin(ph_mid),
                       np.cos(ph_mid) * np.cos(th_mid)], axis=-1)
    for row, ph in ((4, ph_lo), (5, ph_hi)):
        sc, cc = np.sin(ph) * np.cos(ph), np.cos(ph) ** 2
        nrm = np.stack([sc * (np.cos(th_lo) - np.cos(th_hi)), cc * np.sin(th_hi - th_lo),
                        sc * (np.sin(th_hi) - np.sin(th_lo))], axis=-1)
        size = np.linalg.norm(nrm, axis=-1, keepdims=True)
        nrm = np.where(size > 1e-9, nrm / np.maximum(size, 1e-300), [0.0, 0.0, -1.0])
        flip = np.sum(nrm * center, axis=-1, keepdims=True) > 0  # away from the box's middle
        out[..., row, :] = np.where(flip, -nrm, nrm)
    return out


def angle_intervals(angle0: float, rate_step: float, bound: float, n_steps: int,
                    free_last: bool = False, middle: bool = False) -> np.ndarray:
    """Range of one attitude angle within each of ``n_steps`` control steps.

    The angle starts at ``angle0`` and moves at most ``rate_step`` (= rate bound * dt)
    per step, linearly within a step (rates are held). At the samples 1..n_steps it must
    lie in [-bound, bound], except the last sample when ``free_last``. The range within
    step j is the hull of the ranges at samples j and j + 1; with ``middle`` it is the
    range of the angle at the middle of step j (the mean of those two ranges).

    Returns
    -------
    ndarray (n_steps, 2)
        [lo, hi] per step; lo > hi marks an empty range (no admissible attitude).
    """
    out = np.empty((n_steps, 2))
    lo = hi = float(angle0)
    for j in range(n_steps):
        nxt_lo, nxt_hi = lo - rate_step, hi + rate_step
        if not (free_last and j == n_steps - 1):
            nxt_lo, nxt_hi = max(nxt_lo, -bound), min(nxt_hi, bound)
        if middle:
            out[j] = (0.5 * (lo + nxt_lo), 0.5 * (hi + nxt_hi))
        else:
            out[j] = (min(lo, nxt_lo), max(hi, nxt_hi))
        if nxt_lo > nxt_hi:
            out[j:] = (1.0, -1.0)
            break
        lo, hi = nxt_lo, nxt_hi
    return out
