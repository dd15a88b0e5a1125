"""Plants of the relative quadrotor-ball system and the continuous catch test.

Batched numpy functions over a leading axis of n systems. The single env's linear
path has a scalar twin in ``env.py`` (for speed); both use the same operations in the
same order, so single and vector envs agree to the last bit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["segment_approach", "linear_step", "nonlinear_step", "nonlinear_derivative"]


def segment_approach(
    p0: np.ndarray, p1: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest approach to the origin of the segments p0 -> p1, and first contact.

    Parameters
    ----------
    p0, p1 : ndarray, shape (n, 3)
        Relative positions at the start and end of the segment.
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
    d = p1 - p0
    a = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
    b = p0[:, 0] * d[:, 0] + p0[:, 1] * d[:, 1] + p0[:, 2] * d[:, 2]
    c0 = p0[:, 0] * p0[:, 0] + p0[:, 1] * p0[:, 1] + p0[:, 2] * p0[:, 2]
    safe_a = np.where(a > 0.0, a, 1.0)
    s = np.where(a > 0.0, np.clip(-b / safe_a, 0.0, 1.0), 0.0)
    q = p0 + s[:, None] * d
    dist = np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2])
    r2 = radius * radius
    hit = dist <= radius
    disc = np.maximum(b * b - a * (c0 - r2), 0.0)
    s_hit = np.where(c0 <= r2, 0.0, (-b - np.sqrt(disc)) / safe_a)
    s_hit = np.clip(s_hit, 0.0, 1.0)
    return dist, hit, s_hit


def linear_step(x: np.ndarray, u: np.ndarray, dt: float, gravity: float) -> np.ndarray:
    """Euler model of eq. 7 with step ``dt``: returns A x + B u for x (n, 8), u (n, 3)."""
    dg = dt * gravity
    out = np.empty_like(x)
    out[:, 0] = x[:, 0] + dt * x[:, 3]
    out[:, 1] = x[:, 1] + dt * x[:, 4]
    out[:, 2] = x[:, 2] + dt * x[:, 5]
    out[:, 3] = x[:, 3] + dg * x[:, 6]
    out[:, 4] = x[:, 4] - dg * x[:, 7]
    out[:, 5] = x[:, 5] + dt * u[:, 0]
    out[:, 6] = x[:, 6] + dt * u[:, 1]
    out[:, 7] = x[:, 7] + dt * u[:, 2]
    return out


def nonlinear_derivative(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Time derivative of the relative state with the thrust direction R(theta, phi) e3.

    Relative acceleration f * [cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta)]
    (eq. 3 with yaw 0; gravity cancels in the relative frame).
    """
    f = u[:, 0]
    th, ph = x[:, 6], x[:, 7]
    cph = np.cos(ph)
    dx = np.empty_like(x)
    dx[:, 0:3] = x[:, 3:6]
    dx[:, 3] = f * cph * np.sin(th)
    dx[:, 4] = -f * np.sin(ph)
    dx[:, 5] = f * cph * np.cos(th)
    dx[:, 6] = u[:, 1]
    dx[:, 7] = u[:, 2]
    return dx


def nonlinear_step(
    x: np.ndarray, u: np.ndarray, dt: float, substeps: int, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """RK4 over ``substeps`` equal sub-steps of ``dt``, inputs held, catch tested per sub-step.

    Returns
    -------
    x_next : ndarray (n, 8)
    distance : ndarray (n,)
        Closest approach over all sub-step segments.
    hit : ndarray of bool (n,)
    t_hit : ndarray (n,)
        Time of first contact within the step in s (meaningful where ``hit``).
    speed_hit : ndarray (n,)
        Relative speed at first contact (velocity interpolated within the sub-step).
    """
    h = dt / substeps
    n = x.shape[0]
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
        dist, sub_hit, s = segment_approach(x[:, 0:3], x_new[:, 0:3], radius)
        first = sub_hit & ~hit
        if first.any():
            v = x[first, 3:6] + s[first, None] * (x_new[first, 3:6] - x[first, 3:6])
            speed_hit[first] = np.sqrt(np.sum(v * v, axis=1))
            t_hit[first] = (k + s[first]) * h
            hit |= first
        distance = np.minimum(distance, dist)
        x = x_new
    return x, distance, hit, t_hit, speed_hit
