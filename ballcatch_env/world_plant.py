"""The world's physics, written once: noise, gusts, actuators, drag, latency, for both plants.

Plain-Python scalar functions over one sub-env's rows of the world arrays, like
:mod:`.dynamics` and :mod:`.rules`: the single env and the vector env run them through the
same loops in :mod:`.kernels`, interpreted or numba-compiled, to the same bits. They run
only when the config's world is not the ideal one; the ideal world never enters here.

Per sub-env i the loops keep:

- ``ws[i]`` (``N_WS`` floats): the episode's true parameters (:data:`.world.ROW`), the
  constants derived from them at reset, and the hidden state: the ball's absolute
  velocity, the applied (lagged) inputs, the gust;
- ``rs[i]`` (4 int64): the state of the episode's noise generator (xoshiro128**, 32-bit
  words, seeded per episode from the env's rng);
- ``hist[i]`` (L + 1, 8): the relative state at the last L + 1 plant sub-steps, L the
  latency in sub-steps; ``queue[i]`` (D + 1, 3): the commands of the last D + 1 sub-steps,
  D the input delay in sub-steps.

How each field enters each plant (h = dt / substeps, the plant sub-step; the linear
plant's sub-steps serve only the latency, the delay and the lag):

- noise: added to the observation, independent Gaussian per channel (Box-Muller over the
  generator's 32-bit uniforms);
- latency: the observation is ``hist`` at L sub-steps back (the nonlinear plant's states
  exactly; the linear plant's linear interpolation within its Euler step);
- input delay: the command sent at sub-step c acts at sub-step c + D (before the episode:
  hover, f = min(g, f_max), no rates);
- lag: u_act <- u_act + alpha (u_delayed - u_act) once per sub-step, alpha = 1 - exp(-h/tau)
  (the exact first-order lag of a command held over the sub-step, sampled at its end); the
  nonlinear plant holds u_act over the sub-step, the linear plant's Euler step takes the
  mean of its sub-steps' u_act;
- thrust gain: the true thrust is gain x u_act's thrust;
- drag: relative acceleration + (a_quad_drag - a_ball_drag), ball acceleration -g e3 +
  a_ball_drag (:func:`drag_accel`), inside the nonlinear plant's RK4 stages, at the step's
  start in the linear plant's Euler step;
- wind and gust: the air velocity w = wind + gust in both drags, the gust an
  Ornstein-Uhlenbeck process updated exactly once per control step (held over it).
"""

from __future__ import annotations

import math

from .dynamics import (
    contact_in_substep,
    linear_plant,
    sin_cos,
    sin_cos_reduced,
    thrust_acceleration_sc,
)
from .rules import segment_closest

__all__ = ["N_WS", "VB", "UA", "GUST", "GUST_STD", "BALL_DRAG", "QUAD_DRAG", "GAIN", "SP", "LAG", "OU_A",
           "OU_B", "LAT_K", "DELAY_K", "on_grid", "xoshiro_next", "uniform32", "box_muller",
           "gauss_pair", "air_velocity", "drag_accel", "world_derived", "gust_update", "applied_inputs",
           "world_deriv", "rk4_world_substep", "linear_world_plant", "nonlinear_world_plant",
           "observe_into", "M32"]

M32 = 0xFFFFFFFF
# Row layout of ws: the true parameters (world.ROW, 14 entries), derived constants, state.
_POS_STD, _VEL_STD, _ATT_STD, BALL_DRAG, GAIN, _TAU, QUAD_DRAG, _WIND = 0, 1, 2, 3, 4, 5, 6, 7
GUST_STD, _GUST_TAU, _LATENCY, _DELAY = 10, 11, 12, 13
SP = 14  # effective noise std on positions, velocities, attitude (3 entries)
LAG, OU_A, OU_B = 17, 18, 19  # lag alpha; gust g+ = OU_A g + OU_B z
LAT_K, DELAY_K = 20, 21  # latency and input delay in sub-steps (whole numbers)
VB, UA, GUST = 22, 25, 28  # ball's absolute velocity, applied inputs, gust (3 entries each)
N_WS = 31
_TWO_PI = 2.0 * math.pi
_INV_2_32 = 1.0 / 4294967296.0


# ---------------------------------------------------------------------------- noise
def xoshiro_next(rs, i):
    """Next 32-bit output of xoshiro128** on ``rs[i]`` (4 words, each < 2^32, in int64)."""
    s0, s1, s2, s3 = rs[i, 0], rs[i, 1], rs[i, 2], rs[i, 3]
    m = (s1 * 5) & M32
    result = (((m << 7) | (m >> 25)) & M32) * 9 & M32
    t = (s1 << 9) & M32
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = ((s3 << 11) | (s3 >> 21)) & M32
    rs[i, 0], rs[i, 1], rs[i, 2], rs[i, 3] = s0, s1, s2, s3
    return result


def uniform32(rs, i):
    """A uniform in (0, 1) from the next 32-bit output of ``rs[i]``."""
    return (float(xoshiro_next(rs, i)) + 0.5) * _INV_2_32


def box_muller(log_u1, u2):
    """Two independent standard normals from log(u1) and u2, u1 and u2 uniform in (0, 1)."""
    r = math.sqrt(-2.0 * log_u1)
    s, c = sin_cos_reduced(_TWO_PI * u2)  # 0 < 2 pi u2 < 2 pi: always reducible
    return r * c, r * s


def gauss_pair(rs, i):
    """Two standard normals (:func:`box_muller`) from the next two uniforms of ``rs[i]``."""
    u1 = uniform32(rs, i)
    u2 = uniform32(rs, i)
    return box_muller(math.log(u1), u2)


def _combined_std(a, b):
    """sqrt(a^2 + b^2), exactly a or b where the other is 0."""
    if a == 0.0:
        return b
    if b == 0.0:
        return a
    return math.sqrt(a * a + b * b)


def on_grid(u, k_lo, k_hi, h):
    """k h with k uniform on the whole numbers k_lo..k_hi, from a uniform u in [0, 1)."""
    k = k_lo + math.floor(u * (k_hi - k_lo + 1.0))
    return h * (k if k < k_hi else k_hi)


def world_derived(ws, i, obs_noise_std, h, dt):
    """Write the constants derived from sub-env i's true parameters (after a reset)."""
    ws[i, SP] = _combined_std(obs_noise_std, ws[i, _POS_STD])
    ws[i, SP + 1] = _combined_std(obs_noise_std, ws[i, _VEL_STD])
    ws[i, SP + 2] = _combined_std(obs_noise_std, ws[i, _ATT_STD])
    tau = ws[i, _TAU]
    ws[i, LAG] = 1.0 if tau == 0.0 else -math.expm1(-h / tau)
    a = math.exp(-dt / ws[i, _GUST_TAU])
    ws[i, OU_A], ws[i, OU_B] = a, ws[i, GUST_STD] * math.sqrt(1.0 - a * a)
    ws[i, LAT_K], ws[i, DELAY_K] = float(round(ws[i, _LATENCY] / h)), float(round(ws[i, _DELAY] / h))


def observe_into(i, c, ws, hist, noisy, lo, hi, obs, Z, j, q0):
    """Write sub-env i's observation at sub-step counter c: ``hist`` L back, plus noise.

    L: sub-env i's latency in sub-steps (``ws[i, LAT_K]``).
    Where the world is ``noisy``, channel q gets its std times the normal ``Z[q0 + q, j]``
    and the observation is clipped to the observation space [lo, hi].
    """
    H = hist.shape[1]
    row = (c + H - int(ws[i, LAT_K])) % H
    for q in range(8):
        v = hist[i, row, q]
        if noisy:
            v = v + ws[i, SP + q // 3] * Z[q0 + q, j]
            v = lo[q] if v < lo[q] else (hi[q] if v > hi[q] else v)
        obs[i, q] = v


# ------------------------------------------------------------------------ air, inputs
def gust_update(ws, i, z0, z1, z2):
    """Advance sub-env i's gust by one control step (the exact OU step) with normals z."""
    a, b = ws[i, OU_A], ws[i, OU_B]
    ws[i, GUST] = a * ws[i, GUST] + b * z0
    ws[i, GUST + 1] = a * ws[i, GUST + 1] + b * z1
    ws[i, GUST + 2] = a * ws[i, GUST + 2] + b * z2


def applied_inputs(i, c, lagged, ws, queue, f, wt, wp):
    """Sub-step c's applied inputs: the command c - D sub-steps back, through the lag.

    D: sub-env i's input delay in sub-steps (``ws[i, DELAY_K]``).
    Writes the command into ``queue[i]`` and the lag's output into ``ws[i, UA:UA+3]``;
    returns that output (f, w_theta, w_phi), before the thrust gain.
    """
    Q = queue.shape[1]
    queue[i, c % Q, 0], queue[i, c % Q, 1], queue[i, c % Q, 2] = f, wt, wp
    r = (c + Q - int(ws[i, DELAY_K])) % Q
    df, dt_, dp = queue[i, r, 0], queue[i, r, 1], queue[i, r, 2]
    if lagged:
        al = ws[i, LAG]
        df = ws[i, UA] + al * (df - ws[i, UA])
        dt_ = ws[i, UA + 1] + al * (dt_ - ws[i, UA + 1])
        dp = ws[i, UA + 2] + al * (dp - ws[i, UA + 2])
    ws[i, UA], ws[i, UA + 1], ws[i, UA + 2] = df, dt_, dp
    return df, dt_, dp


def air_velocity(ws, i):
    """The air velocity w = wind + gust of sub-env i (held over a control step)."""
    return (ws[i, _WIND] + ws[i, GUST], ws[i, _WIND + 1] + ws[i, GUST + 1],
            ws[i, _WIND + 2] + ws[i, GUST + 2])


def drag_accel(vx, vy, vz, bx, by, bz, wx, wy, wz, kb, cq):
    """Drag terms: relative acceleration (a_quad - a_ball) and the ball's drag acceleration.

    v: relative velocity, b: the ball's absolute velocity, w: air velocity, kb: the ball's
    quadratic drag (1/m), cq: the quadrotor's linear drag (1/s). The quadrotor's absolute
    velocity is v + b. Returns (rx, ry, rz, ax, ay, az).
    """
    ux, uy, uz = bx - wx, by - wy, bz - wz
    nb = kb * math.sqrt(ux * ux + uy * uy + uz * uz)
    ax, ay, az = -nb * ux, -nb * uy, -nb * uz
    return (-cq * (vx + bx - wx) - ax, -cq * (vy + by - wy) - ay, -cq * (vz + bz - wz) - az,
            ax, ay, az)


# ------------------------------------------------------------------------- the plants
def world_deriv(g, kb, cq, wx, wy, wz, f, st, ct, sp, cp, vx, vy, vz, bx, by, bz):
    """Derivatives of the relative velocity (thrust + drag) and of the ball's velocity."""
    t = thrust_acceleration_sc(f, st, ct, sp, cp)
    d = drag_accel(vx, vy, vz, bx, by, bz, wx, wy, wz, kb, cq)
    return t[0] + d[0], t[1] + d[1], t[2] + d[2], d[3], d[4], d[5] - g


def _along(c, vx, vy, vz, bx, by, bz, k):
    """The velocities c along the derivatives k (an RK4 stage's state)."""
    return vx + c * k[0], vy + c * k[1], vz + c * k[2], bx + c * k[3], by + c * k[4], bz + c * k[5]


def _rotate(st, ct, sp, cp, sdt, cdt, sdp, cdp):
    """Sines and cosines of theta and phi advanced by the half-sub-step increments."""
    return st * cdt + ct * sdt, ct * cdt - st * sdt, sp * cdp + cp * sdp, cp * cdp - sp * sdp


def rk4_world_substep(h, g, kb, cq, wx, wy, wz, px, py, pz, vx, vy, vz, th, ph, bx, by, bz,
                      f, wt, wp, st, ct, sp, cp, sdt, cdt, sdp, cdp):
    """One RK4 sub-step of the nonlinear plant with drag, inputs and air held.

    As :func:`.dynamics.rk4_substep` (angles linear in time, their sines and cosines by
    rotation), with the ball's absolute velocity b as three more states
    (:func:`world_deriv`). Returns the new state (8), b (3) and the end's sines and
    cosines (4).
    """
    hh, h6 = 0.5 * h, h / 6.0
    k1 = world_deriv(g, kb, cq, wx, wy, wz, f, st, ct, sp, cp, vx, vy, vz, bx, by, bz)
    st, ct, sp, cp = _rotate(st, ct, sp, cp, sdt, cdt, sdp, cdp)
    s2 = _along(hh, vx, vy, vz, bx, by, bz, k1)
    k2 = world_deriv(g, kb, cq, wx, wy, wz, f, st, ct, sp, cp, s2[0], s2[1], s2[2], s2[3], s2[4], s2[5])
    s3 = _along(hh, vx, vy, vz, bx, by, bz, k2)
    k3 = world_deriv(g, kb, cq, wx, wy, wz, f, st, ct, sp, cp, s3[0], s3[1], s3[2], s3[3], s3[4], s3[5])
    st, ct, sp, cp = _rotate(st, ct, sp, cp, sdt, cdt, sdp, cdp)
    s4 = _along(h, vx, vy, vz, bx, by, bz, k3)
    k4 = world_deriv(g, kb, cq, wx, wy, wz, f, st, ct, sp, cp, s4[0], s4[1], s4[2], s4[3], s4[4], s4[5])
    return (px + h6 * (((vx + 2.0 * s2[0]) + 2.0 * s3[0]) + s4[0]),
            py + h6 * (((vy + 2.0 * s2[1]) + 2.0 * s3[1]) + s4[1]),
            pz + h6 * (((vz + 2.0 * s2[2]) + 2.0 * s3[2]) + s4[2]),
            vx + h6 * (((k1[0] + 2.0 * k2[0]) + 2.0 * k3[0]) + k4[0]),
            vy + h6 * (((k1[1] + 2.0 * k2[1]) + 2.0 * k3[1]) + k4[1]),
            vz + h6 * (((k1[2] + 2.0 * k2[2]) + 2.0 * k3[2]) + k4[2]),
            th + h6 * (((wt + 2.0 * wt) + 2.0 * wt) + wt),
            ph + h6 * (((wp + 2.0 * wp) + 2.0 * wp) + wp),
            bx + h6 * (((k1[3] + 2.0 * k2[3]) + 2.0 * k3[3]) + k4[3]),
            by + h6 * (((k1[4] + 2.0 * k2[4]) + 2.0 * k3[4]) + k4[4]),
            bz + h6 * (((k1[5] + 2.0 * k2[5]) + 2.0 * k3[5]) + k4[5]),
            st, ct, sp, cp)


def nonlinear_world_plant(wp_, i, c0, x, ws, queue, hist, f, wt, wp):
    """The nonlinear plant of sub-env i over one control step in the world; x its state row.

    ``wp_``: the :class:`.world_batch.WorldParams`; c0: the sub-step counter at the step's
    start. Returns the 12 outputs of :func:`.dynamics.nonlinear_plant`; updates ``ws``
    (ball velocity, applied inputs), ``queue`` and ``hist``.
    """
    S = wp_.substeps
    h = wp_.h
    hh = 0.5 * h
    H = hist.shape[1]
    kb, cq, gain = ws[i, BALL_DRAG], ws[i, QUAD_DRAG], ws[i, GAIN]
    wx, wy, wz = air_velocity(ws, i)
    px, py, pz, vx, vy, vz, th, ph = x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7]
    bx, by, bz = ws[i, VB], ws[i, VB + 1], ws[i, VB + 2]
    st, ct = sin_cos(th)
    sp, cp = sin_cos(ph)
    d2_min, hit, t_hit, speed = math.inf, False, 0.0, 0.0
    sdt, cdt, sdp, cdp, uw0, up0 = 0.0, 1.0, 0.0, 1.0, 0.0, 0.0
    for k in range(S):
        uf, uw, up = applied_inputs(i, c0 + k, wp_.lagged, ws, queue, f, wt, wp)
        if k == 0 or uw != uw0 or up != up0:  # the rates' half-sub-step rotation, where they change
            sdt, cdt = sin_cos(hh * uw)
            sdp, cdp = sin_cos(hh * up)
            uw0, up0 = uw, up
        r = rk4_world_substep(h, wp_.gravity, kb, cq, wx, wy, wz, px, py, pz, vx, vy, vz, th, ph,
                              bx, by, bz, gain * uf, uw, up, st, ct, sp, cp, sdt, cdt, sdp, cdp)
        d2, a, b, cc = segment_closest(px, py, pz, r[0], r[1], r[2])
        if d2 <= wp_.contact_d2 and not hit:
            hit = True
            t_hit, speed = contact_in_substep(k, h, wp_.radius, a, b, cc, vx, vy, vz, r[3], r[4], r[5])
        d2_min = d2 if d2 < d2_min else d2_min
        px, py, pz, vx, vy, vz, th, ph = r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]
        bx, by, bz = r[8], r[9], r[10]
        st, ct, sp, cp = r[11], r[12], r[13], r[14]
        if wp_.lat > 0:
            q = (c0 + k + 1) % H
            hist[i, q, 0], hist[i, q, 1], hist[i, q, 2], hist[i, q, 3] = px, py, pz, vx
            hist[i, q, 4], hist[i, q, 5], hist[i, q, 6], hist[i, q, 7] = vy, vz, th, ph
    ws[i, VB], ws[i, VB + 1], ws[i, VB + 2] = bx, by, bz
    return px, py, pz, vx, vy, vz, th, ph, math.sqrt(d2_min), hit, t_hit, speed


def linear_world_plant(wp_, i, c0, x, ws, queue, hist, f, wt, wp):
    """The linear plant (eq. 7) of sub-env i over one control step in the world.

    :func:`.dynamics.linear_plant` (its contact test included) with the mean of the
    sub-steps' applied inputs (the command itself without delay and lag), the thrust gain,
    and the drag at the step's start added to the velocity.
    """
    S = wp_.substeps
    dt = wp_.dt
    if wp_.filtered:
        sf, sw, sp_ = 0.0, 0.0, 0.0
        for k in range(S):
            uf, uw, up = applied_inputs(i, c0 + k, wp_.lagged, ws, queue, f, wt, wp)
            sf, sw, sp_ = sf + uf, sw + uw, sp_ + up
        f, wt, wp = sf / S, sw / S, sp_ / S
    bx, by, bz = ws[i, VB], ws[i, VB + 1], ws[i, VB + 2]
    wx, wy, wz = air_velocity(ws, i)
    d = drag_accel(x[i, 3], x[i, 4], x[i, 5], bx, by, bz, wx, wy, wz, ws[i, BALL_DRAG], ws[i, QUAD_DRAG])
    r = linear_plant(dt, wp_.gravity, wp_.radius, x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5],
                     x[i, 6], x[i, 7], ws[i, GAIN] * f, wt, wp)
    nvx, nvy, nvz = r[3] + dt * d[0], r[4] + dt * d[1], r[5] + dt * d[2]
    ws[i, VB], ws[i, VB + 1] = bx + dt * d[3], by + dt * d[4]
    ws[i, VB + 2] = bz + dt * d[5] - dt * wp_.gravity
    if wp_.lat > 0:  # the sub-steps' states: the Euler step's straight line
        n = (r[0], r[1], r[2], nvx, nvy, nvz, r[6], r[7])
        H = hist.shape[1]
        for k in range(1, S + 1):
            q, s = (c0 + k) % H, k / S
            for j, v1 in enumerate(n):
                hist[i, q, j] = x[i, j] + s * (v1 - x[i, j])
    return r[0], r[1], r[2], nvx, nvy, nvz, r[6], r[7], r[8], r[9], r[10], r[11]
