"""Plants of the relative quadrotor-ball system, and one env step (action -> outcome).

The plants are plain-Python scalar functions over the 8 state components, so that the
same source runs interpreted (the single env's linear plant) and compiled by numba (the
vector env's batch loops, the single env's nonlinear plant; see :mod:`.kernels`). The
batched array functions at the end (``nonlinear_step`` and friends) run the same
scalar code over a batch, for controllers and tests that want a prediction.

- linear: the paper's Euler model x+ = A x + B u (eq. 7, every term carrying dt).
- nonlinear: relative acceleration f R(theta, phi) e3 (eq. 3 with yaw 0), angles
  integrating the body rates, RK4 over ``substeps`` equal sub-steps, inputs held.

Both test the catch continuously: the closest approach of each (sub-)step's straight
segment, so a fly-through between samples counts.
"""

from __future__ import annotations

import math

import numpy as np

from .rules import RuleParams, outcome, segment_contact

__all__ = ["thrust_acceleration", "thrust_acceleration_sc", "linear_plant", "nonlinear_plant", "transition",
           "linear_step", "nonlinear_step", "segment_approach"]


def thrust_acceleration(f, theta, phi):
    """Relative acceleration of the nonlinear plant: f R(theta, phi) e3 (eq. 3, yaw 0).

    ``f * [cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta)]``; gravity cancels in the
    relative frame. Works on floats and on arrays (numpy broadcasting); returns a tuple
    (a_x, a_y, a_z).
    """
    return thrust_acceleration_sc(f, np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi))


def thrust_acceleration_sc(f, sin_theta, cos_theta, sin_phi, cos_phi):
    """:func:`thrust_acceleration` from the sines and cosines of the angles."""
    return f * cos_phi * sin_theta, -f * sin_phi, f * cos_phi * cos_theta


def linear_plant(dt, gravity, radius, px, py, pz, vx, vy, vz, th, ph, f, wt, wp):
    """One Euler step of eq. 7 with its catch test.

    Returns the new state (8 floats), then ``distance`` (closest approach on the step's
    segment), ``contact``, ``t_contact`` (s into the step) and ``contact_speed`` (|v|,
    constant along an Euler step's segment).
    """
    dg = dt * gravity
    nx, ny, nz = px + dt * vx, py + dt * vy, pz + dt * vz
    dist, hit, s_hit = segment_contact(px, py, pz, nx, ny, nz, radius)
    speed = math.sqrt(vx * vx + vy * vy + vz * vz) if hit else 0.0
    return (nx, ny, nz, vx + dg * th, vy - dg * ph, vz + dt * f, th + dt * wt, ph + dt * wp,
            dist, hit, s_hit * dt, speed)


def nonlinear_plant(dt, substeps, radius, px, py, pz, vx, vy, vz, th, ph, f, wt, wp):
    """RK4 over ``substeps`` sub-steps of the thrust-direction plant, catch tested per sub-step.

    Same outputs as :func:`linear_plant`; the contact speed is interpolated within the
    sub-step of first contact. With inputs held, the angle stages are exact and the
    second and third RK4 stages share their angles, so each sub-step evaluates the
    thrust direction three times (at its start, middle and end).
    """
    h = dt / substeps
    hh, h6 = 0.5 * h, h / 6.0
    dist_min, hit, t_hit, speed = math.inf, False, 0.0, 0.0
    # The angles move linearly within the step, so the sines and cosines at the RK4
    # stages (every half sub-step) follow by rotating through hh * w: 4 libm calls per
    # step instead of 12 per sub-step (values equal to about 1e-16).
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    sdt, cdt = sin_cos_small(hh * wt)
    sdp, cdp = sin_cos_small(hh * wp)
    for k in range(substeps):
        a1x, a1y, a1z = thrust_acceleration_sc(f, st, ct, sp, cp)
        st, ct, sp, cp = st * cdt + ct * sdt, ct * cdt - st * sdt, sp * cdp + cp * sdp, cp * cdp - sp * sdp
        a2x, a2y, a2z = thrust_acceleration_sc(f, st, ct, sp, cp)
        st, ct, sp, cp = st * cdt + ct * sdt, ct * cdt - st * sdt, sp * cdp + cp * sdp, cp * cdp - sp * sdp
        a4x, a4y, a4z = thrust_acceleration_sc(f, st, ct, sp, cp)
        nx = px + h6 * (((vx + 2.0 * (vx + hh * a1x)) + 2.0 * (vx + hh * a2x)) + (vx + h * a2x))
        ny = py + h6 * (((vy + 2.0 * (vy + hh * a1y)) + 2.0 * (vy + hh * a2y)) + (vy + h * a2y))
        nz = pz + h6 * (((vz + 2.0 * (vz + hh * a1z)) + 2.0 * (vz + hh * a2z)) + (vz + h * a2z))
        nvx = vx + h6 * (((a1x + 2.0 * a2x) + 2.0 * a2x) + a4x)
        nvy = vy + h6 * (((a1y + 2.0 * a2y) + 2.0 * a2y) + a4y)
        nvz = vz + h6 * (((a1z + 2.0 * a2z) + 2.0 * a2z) + a4z)
        nth = th + h6 * (((wt + 2.0 * wt) + 2.0 * wt) + wt)
        nph = ph + h6 * (((wp + 2.0 * wp) + 2.0 * wp) + wp)
        dist, sub_hit, s = segment_contact(px, py, pz, nx, ny, nz, radius)
        if sub_hit and not hit:
            ux, uy, uz = vx + s * (nvx - vx), vy + s * (nvy - vy), vz + s * (nvz - vz)
            speed = math.sqrt(ux * ux + uy * uy + uz * uz)
            t_hit = (k + s) * h
            hit = True
        dist_min = dist if dist < dist_min else dist_min
        px, py, pz, vx, vy, vz, th, ph = nx, ny, nz, nvx, nvy, nvz, nth, nph
    return px, py, pz, vx, vy, vz, th, ph, dist_min, hit, t_hit, speed


def sin_cos_small(x):
    """(sin x, cos x): Taylor series for |x| < 0.1 (error < 1e-19 at the default 0.015 rad;
    two libm calls saved per angle), libm beyond."""
    if abs(x) >= 0.1:
        return math.sin(x), math.cos(x)
    x2 = x * x
    return (x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0)))),
            1.0 - x2 / 2.0 * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0))))


def transition(p: RuleParams, px, py, pz, vx, vy, vz, th, ph, a0, a1, a2):
    """One env step from a normalized action: clip, map to u, plant, then the rules.

    Returns the new state (8 floats), ``distance``, ``contact``, ``t_contact``,
    ``contact_speed``, then :func:`.rules.outcome`'s ``success, collision, violation,
    cost, out, failed, reward``.
    """
    a0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
    a1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
    a2 = -1.0 if a2 < -1.0 else (1.0 if a2 > 1.0 else a2)
    f = p.u_off0 + p.u_scale0 * a0
    wt = p.u_off1 + p.u_scale1 * a1
    wp = p.u_off2 + p.u_scale2 * a2
    if p.nonlinear:
        s = nonlinear_plant(p.dt, p.substeps, p.catch_radius, px, py, pz, vx, vy, vz, th, ph,
                            f, wt, wp)
    else:
        s = linear_plant(p.dt, p.gravity, p.catch_radius, px, py, pz, vx, vy, vz, th, ph,
                         f, wt, wp)
    res = outcome(p, s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[9], s[11])
    return (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11],
            res[0], res[1], res[2], res[3], res[4], res[5], res[6])


# ------------------------------------------------------- batched array functions
def _batch(x: np.ndarray, u: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] != 8 or u.shape != (3, x.shape[1]):
        raise ValueError(f"{name}: x must be (8, n) and u (3, n), got {x.shape} and {u.shape}")
    return x, u


def _run_plant(plant, args: tuple, x: np.ndarray, u: np.ndarray) -> tuple:
    n = x.shape[1]
    x_new, dist, t_hit, speed = np.empty_like(x), np.empty(n), np.empty(n), np.empty(n)
    hit = np.empty(n, dtype=bool)
    for i in range(n):
        r = plant(*args, *x[:, i].tolist(), *u[:, i].tolist())
        x_new[:, i] = r[:8]
        dist[i], hit[i], t_hit[i], speed[i] = r[8:]
    return x_new, dist, hit, t_hit, speed


def linear_step(x: np.ndarray, u: np.ndarray, dt: float, gravity: float) -> np.ndarray:
    """Euler model of eq. 7: A x + B u for x (8, n), u (3, n), component-first."""
    x, u = _batch(x, u, "linear_step")
    return _run_plant(linear_plant, (dt, gravity, 0.0), x, u)[0]


def nonlinear_step(
    x: np.ndarray, u: np.ndarray, dt: float, substeps: int, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The nonlinear plant over a batch: x (8, n), u (3, n) physical inputs, component-first.

    Returns
    -------
    x_next : ndarray (8, n)
    distance : ndarray (n,)
        Closest approach over all sub-step segments.
    hit : ndarray of bool (n,)
    t_hit : ndarray (n,)
        Time of first contact within the step in s (meaningful where ``hit``).
    speed_hit : ndarray (n,)
        Relative speed at first contact.
    """
    x, u = _batch(x, u, "nonlinear_step")
    if int(substeps) < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    return _run_plant(nonlinear_plant, (float(dt), int(substeps), float(radius)), x, u)


def segment_approach(p0: np.ndarray, p1: np.ndarray,
                     radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`.rules.segment_contact` over a batch of segments p0 -> p1, each (3, n)."""
    p0, p1 = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
    out = [segment_contact(*p0[:, i].tolist(), *p1[:, i].tolist(), radius)
           for i in range(p0.shape[1])]
    dist, hit, s = (np.array(v) for v in zip(*out)) if out else (np.zeros(0),) * 3
    return dist.astype(np.float64), hit.astype(bool), s.astype(np.float64)
