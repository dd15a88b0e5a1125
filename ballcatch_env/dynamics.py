"""Plants of the relative quadrotor-ball system and the continuous catch test.

Batched numpy functions over n systems, component-first: a state batch is (8, n),
an input batch (3, n), so each component is one contiguous row. The single env's linear
path has a scalar twin in ``env.py`` (for speed); both use the same operations in the
same order, so single and vector envs agree to the last bit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["segment_approach", "linear_step", "nonlinear_step", "nonlinear_derivative",
           "thrust_acceleration"]


def segment_approach(
    p0: np.ndarray, p1: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest approach to the origin of the segments p0 -> p1, and first contact.

    Parameters
    ----------
    p0, p1 : ndarray, shape (3, n)
        Relative positions at the start and end of the segment (component-first).
    radius : float
        Catch radius.

    Returns
    -------
    distance : ndarray (n,)
        min over s in [0, 1] of |p0 + s (p1 - p0)|.
    hit : ndarray of bool (n,)
        Whether the segment enters the ball of ``radius``.
    s_hit : ndarray (n,)
        Fraction of the segment at first contact (meaningful where ``hit``).
    """
    x0, y0, z0 = p0
    d0, d1, d2 = p1[0] - x0, p1[1] - y0, p1[2] - z0
    a = d0 * d0 + d1 * d1 + d2 * d2
    b = x0 * d0 + y0 * d1 + z0 * d2
    c0 = x0 * x0 + y0 * y0 + z0 * z0
    moving = a > 0.0
    safe_a = np.where(moving, a, 1.0)
    s = np.where(moving, np.clip(-b / safe_a, 0.0, 1.0), 0.0)
    q0, q1, q2 = x0 + s * d0, y0 + s * d1, z0 + s * d2
    dist = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    hit = dist <= radius
    if not hit.any():
        return dist, hit, np.zeros_like(dist)
    r2 = radius * radius
    disc = np.maximum(b * b - a * (c0 - r2), 0.0)
    s_hit = np.where(c0 <= r2, 0.0, (-b - np.sqrt(disc)) / safe_a)
    return dist, hit, np.clip(s_hit, 0.0, 1.0)


def linear_step(x: np.ndarray, u: np.ndarray, dt: float, gravity: float) -> np.ndarray:
    """Euler model of eq. 7 with step ``dt``: A x + B u for x (8, n), u (3, n), component-first."""
    dg = dt * gravity
    out = np.empty_like(x)
    np.add(x[0:3], dt * x[3:6], out=out[0:3])
    out[3] = x[3] + dg * x[6]
    out[4] = x[4] - dg * x[7]
    np.add(x[5:8], dt * u, out=out[5:8])
    return out


def thrust_acceleration(f, theta, phi):
    """Relative acceleration of the nonlinear plant: f R(theta, phi) e3 (eq. 3, yaw 0).

    ``f * [cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta)]``; gravity cancels in the
    relative frame. Works on floats and on arrays (numpy broadcasting); returns a tuple
    (a_x, a_y, a_z).
    """
    cph = np.cos(phi)
    return f * cph * np.sin(theta), -f * np.sin(phi), f * cph * np.cos(theta)


def nonlinear_derivative(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Time derivative of the relative state (8, n) with the thrust direction R(theta, phi) e3.

    Relative acceleration f * [cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta)]
    (eq. 3 with yaw 0; gravity cancels in the relative frame).
    """
    f = u[0]
    th, ph = x[6], x[7]
    cph = np.cos(ph)
    dx = np.empty_like(x)
    dx[0:3] = x[3:6]
    dx[3] = f * cph * np.sin(th)
    dx[4] = -f * np.sin(ph)
    dx[5] = f * cph * np.cos(th)
    dx[6] = u[1]
    dx[7] = u[2]
    return dx


def nonlinear_step(
    x: np.ndarray, u: np.ndarray, dt: float, substeps: int, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """RK4 over ``substeps`` equal sub-steps of ``dt``, inputs held, catch tested per sub-step.

    ``x`` is (8, n) and ``u`` (3, n), component-first.

    Returns
    -------
    x_next : ndarray (8, n)
    distance : ndarray (n,)
        Closest approach over all sub-step segments.
    hit : ndarray of bool (n,)
    t_hit : ndarray (n,)
        Time of first contact within the step in s (meaningful where ``hit``).
    speed_hit : ndarray (n,)
        Relative speed at first contact (velocity interpolated within the sub-step).
    """
    h = dt / substeps
    n = x.shape[1]
    distance = np.full(n, np.inf)
    hit = np.zeros(n, dtype=bool)
    t_hit = np.zeros(n)
    speed_hit = np.zeros(n)
    for k in range(substeps):
        k1 = nonlinear_derivative(x, u)
        k2 = nonlinear_derivative(x + (0.5 * h) * k1, u)
        k3 = nonlinear_derivative(x + (0.5 * h) * k2, u)
        k4 = nonlinear_derivative(x + h * k3, u)
        x_new = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        dist, sub_hit, s = segment_approach(x[0:3], x_new[0:3], radius)
        first = sub_hit & ~hit
        if first.any():
            v = x[3:6, first] + s[first] * (x_new[3:6, first] - x[3:6, first])
            speed_hit[first] = np.sqrt(np.sum(v * v, axis=0))
            t_hit[first] = (k + s[first]) * h
            hit |= first
        np.minimum(distance, dist, out=distance)
        x = x_new
    return x, distance, hit, t_hit, speed_hit
