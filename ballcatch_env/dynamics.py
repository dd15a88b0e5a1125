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

from .rules import RuleParams, contact_bound, contact_fraction, outcome, segment_closest, segment_contact

__all__ = ["thrust_acceleration", "thrust_acceleration_sc", "linear_plant", "nonlinear_plant",
           "rk4_substep", "contact_in_substep", "sin_cos", "sin_cos_reduced", "TRIG_REDUCED_MAX",
           "plant_inputs", "transition", "with_outcome", "linear_step", "nonlinear_step",
           "segment_approach"]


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


def nonlinear_plant(dt, substeps, radius, contact_d2, px, py, pz, vx, vy, vz, th, ph, f, wt, wp):
    """RK4 over ``substeps`` sub-steps of the thrust-direction plant, catch tested per sub-step.

    Same outputs as :func:`linear_plant`; ``contact_d2`` is
    :func:`.rules.contact_bound` of ``radius``. The contact speed is interpolated within
    the sub-step of first contact. Each sub-step is :func:`rk4_substep` and
    :func:`.rules.segment_closest` (squared distances: one root per step, the same
    numbers as :func:`.rules.segment_contact`'s), the first contact
    :func:`contact_in_substep`. The vector env's compiled loop runs the same functions,
    sub-step by sub-step over many sub-envs.
    """
    h = dt / substeps
    hh = 0.5 * h
    d2_min, hit, t_hit, speed = math.inf, False, 0.0, 0.0
    st, ct = sin_cos(th)
    sp, cp = sin_cos(ph)
    sdt, cdt = sin_cos(hh * wt)
    sdp, cdp = sin_cos(hh * wp)
    for k in range(substeps):
        r = rk4_substep(h, px, py, pz, vx, vy, vz, th, ph, f, wt, wp,
                        st, ct, sp, cp, sdt, cdt, sdp, cdp)
        d2, a, b, c0 = segment_closest(px, py, pz, r[0], r[1], r[2])
        if d2 <= contact_d2 and not hit:
            hit = True
            t_hit, speed = contact_in_substep(k, h, radius, a, b, c0, vx, vy, vz, r[3], r[4], r[5])
        d2_min = d2 if d2 < d2_min else d2_min
        px, py, pz, vx, vy, vz, th, ph = r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]
        st, ct, sp, cp = r[8], r[9], r[10], r[11]
    return px, py, pz, vx, vy, vz, th, ph, math.sqrt(d2_min), hit, t_hit, speed


def contact_in_substep(k, h, radius, a, b, c0, vx, vy, vz, nvx, nvy, nvz):
    """``(t_hit, speed)`` of a first contact in sub-step k (length h, velocity v -> nv).

    ``a, b, c0``: that sub-step's segment as :func:`.rules.segment_closest` gives them.
    The time is s into the step, the speed interpolated at the contact fraction s.
    """
    s = contact_fraction(a, b, c0, radius)
    ux, uy, uz = vx + s * (nvx - vx), vy + s * (nvy - vy), vz + s * (nvz - vz)
    return (k + s) * h, math.sqrt(ux * ux + uy * uy + uz * uz)


def rk4_substep(h, px, py, pz, vx, vy, vz, th, ph, f, wt, wp, st, ct, sp, cp, sdt, cdt, sdp, cdp):
    """One RK4 sub-step of length h with the inputs (f, wt, wp) held.

    ``st, ct, sp, cp``: sines and cosines of theta and phi at the sub-step's start;
    ``sdt, cdt, sdp, cdp``: those of the half-sub-step increments h/2 * wt and h/2 * wp.
    The angles move linearly, so the RK4 stages are exact in them and the second and
    third stages share their angles: the thrust direction is evaluated at the start,
    middle and end, its sines and cosines following by rotation (no libm call).
    Returns the new state (8 floats) and the sines and cosines at its end (4).
    """
    hh, h6 = 0.5 * h, h / 6.0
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
    return nx, ny, nz, nvx, nvy, nvz, nth, nph, st, ct, sp, cp


# Trigonometry without libm, branch-free, so that compiled loops over many sub-envs
# vectorize: reduction by multiples of pi/2 (pi/2 in two parts, Cody and Waite; the
# first has 33 significant bits, so n * _PIO2_HI is exact for |n| < 2**20), then Taylor
# polynomials on [-pi/4, pi/4] (truncation below 1e-19; within 1.2e-16 of libm, tested).
TRIG_REDUCED_MAX = 1.0e5
_PIO2_HI = 1.57079632673412561417e+00
_PIO2_LO = 6.07710050650619224932e-11
_TWO_OVER_PI = 2.0 / math.pi
_S3, _S5, _S7, _S9, _S11, _S13, _S15, _S17 = ((-1) ** j / math.factorial(2 * j + 1) for j in range(1, 9))
_C2, _C4, _C6, _C8, _C10, _C12, _C14, _C16 = ((-1) ** j / math.factorial(2 * j) for j in range(1, 9))


def sin_cos_reduced(x):
    """(sin x, cos x) for |x| <= ``TRIG_REDUCED_MAX`` without a branch or a libm call."""
    n = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - n * _PIO2_HI) - n * _PIO2_LO
    z = r * r
    s = r + r * z * (_S3 + z * (_S5 + z * (_S7 + z * (_S9 + z * (_S11 + z * (_S13 + z * (
        _S15 + z * _S17)))))))
    c = 1.0 + z * (_C2 + z * (_C4 + z * (_C6 + z * (_C8 + z * (_C10 + z * (_C12 + z * (
        _C14 + z * _C16)))))))
    # The quadrant q: (sin, cos) x = (s, c), (c, -s), (-s, -c), (-c, s). Selected by
    # multiplying with 0, 1 and -1 (exact), which keeps the function free of branches.
    q = int(n) & 3
    odd = float(q & 1)
    even = 1.0 - odd
    return ((1.0 - float(q & 2)) * (even * s + odd * c),
            (1.0 - float((q + 1) & 2)) * (even * c + odd * s))


def sin_cos(x):
    """(sin x, cos x): :func:`sin_cos_reduced` where it is valid, libm beyond (and for NaN)."""
    if abs(x) <= TRIG_REDUCED_MAX:
        return sin_cos_reduced(x)
    return math.sin(x), math.cos(x)


def plant_inputs(p: RuleParams, a0, a1, a2):
    """The physical inputs (f, omega_theta, omega_phi) of a normalized action, clipped to [-1, 1]."""
    a0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
    a1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
    a2 = -1.0 if a2 < -1.0 else (1.0 if a2 > 1.0 else a2)
    return p.u_off0 + p.u_scale0 * a0, p.u_off1 + p.u_scale1 * a1, p.u_off2 + p.u_scale2 * a2


def transition(p: RuleParams, px, py, pz, vx, vy, vz, th, ph, a0, a1, a2):
    """One env step from a normalized action: clip, map to u, plant, then the rules.

    Returns the new state (8 floats), ``distance``, ``contact``, ``t_contact``,
    ``contact_speed``, then :func:`.rules.outcome`'s ``success, collision, violation,
    cost, out, failed, reward``.
    """
    f, wt, wp = plant_inputs(p, a0, a1, a2)
    if p.nonlinear:
        s = nonlinear_plant(p.dt, p.substeps, p.catch_radius, p.contact_d2,
                            px, py, pz, vx, vy, vz, th, ph, f, wt, wp)
    else:
        s = linear_plant(p.dt, p.gravity, p.catch_radius, px, py, pz, vx, vy, vz, th, ph,
                         f, wt, wp)
    return with_outcome(p, s)


def with_outcome(p: RuleParams, s):
    """A plant's 12 outputs ``s`` followed by :func:`.rules.outcome`'s 7 (the transition's 19)."""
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
    return _run_plant(nonlinear_plant, (float(dt), int(substeps), float(radius),
                                       contact_bound(float(radius))), x, u)


def segment_approach(p0: np.ndarray, p1: np.ndarray,
                     radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`.rules.segment_contact` over a batch of segments p0 -> p1, each (3, n)."""
    p0, p1 = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
    out = [segment_contact(*p0[:, i].tolist(), *p1[:, i].tolist(), radius)
           for i in range(p0.shape[1])]
    dist, hit, s = (np.array(v) for v in zip(*out)) if out else (np.zeros(0),) * 3
    return dist.astype(np.float64), hit.astype(bool), s.astype(np.float64)
