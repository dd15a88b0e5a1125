"""Batch loops of the world (:mod:`.world_plant`) for both envs, interpreted or compiled.

The world's counterpart of :mod:`.kernels`, on the same terms: plain-Python loops over
sub-envs that numba compiles without fast-math, so compiled and interpreted agree to the
bit; the single env runs them on a batch of one. :func:`world_step_batch` steps the live
sub-envs (the nonlinear plant by chunks, :func:`_nonlinear_world_batch`, so that its
sub-steps vectorize across sub-envs as the ideal plant's do), :func:`world_reset_batch`
starts their worlds after :func:`.kernels.reset_batch`.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from . import kernels, world_plant
from .dynamics import plant_inputs, with_outcome
from .kernels import (
    _CDP,
    _CDT,
    _CP,
    _CT,
    _D2,
    _F,
    _HIT,
    _SDP,
    _SDT,
    _SP,
    _ST,
    _WP,
    _WT,
    _first_bad,
    _trig_rows,
    _write_step,
)
from .rules import segment_closest
from .world_plant import (
    BALL_DRAG,
    GAIN,
    GUST,
    GUST_STD,
    QUAD_DRAG,
    UA,
    VB,
    air_velocity,
    applied_inputs,
    box_muller,
    gauss_pair,
    gust_update,
    linear_world_plant,
    nonlinear_world_plant,
    observe_into,
    on_grid,
    rk4_world_substep,
    uniform32,
    world_derived,
)

__all__ = ["world_step_batch", "world_reset_batch", "world_loops"]

# Rows of the nonlinear world loop's scratch beyond the ideal loop's first 21 (state, inputs,
# sines and cosines, closest approach): ball velocity, drags, gain, air, saved lag and ball
# state, the command.
_B, _KB, _CQ, _GN, _W, _SAVE, _CMD = 21, 24, 25, 26, 27, 30, 36
_ROWS, _CHUNK = 39, 128


def world_step_batch(p, w, x, a, live, steps, violations, max_steps, x_new, obs, fo, bo,
                     ws, rs, hist, queue, lo, hi):  # pragma: no cover
    """:func:`.kernels.step_batch` in a world that is not ideal (:mod:`.world_plant`).

    ``w``: the :class:`.world_batch.WorldParams`; ``ws, rs, hist, queue``: the world's
    per-sub-env rows; ``lo, hi``: the observation space's bounds. The plant is
    :func:`.world_plant.linear_world_plant` or :func:`.world_plant.nonlinear_world_plant`
    (by chunks), the rules :func:`.dynamics.with_outcome`; then the gust advances and
    ``obs`` gets the late, noisy observation. Returns as :func:`.kernels.step_batch`.
    """
    bad = _first_bad(live, a)
    if bad >= 0:
        return bad
    S = p.substeps
    n = x.shape[0]
    c0 = np.empty(n, dtype=np.int64)
    for i in range(n):
        c0[i] = steps[i] * S
    if p.nonlinear:
        _nonlinear_world_batch(p, w, np.flatnonzero(live), x, a, steps, violations, max_steps, x_new, obs,
                               fo, bo, ws, hist, queue)
    for i in range(n if not p.nonlinear else 0):
        if live[i]:
            f, wt, wp = plant_inputs(p, a[i, 0], a[i, 1], a[i, 2])
            s = linear_world_plant(w, i, c0[i], x, ws, queue, hist, f, wt, wp)
            _write_step(p, i, with_outcome(p, s), steps, violations, max_steps, x_new, obs, fo, bo)
    _observe_batch(w, np.flatnonzero(live), c0, S, x_new, obs, ws, rs, hist, lo, hi)
    return -1


def _observe_batch(w, live_idx, c0, S, x_new, obs, ws, rs, hist, lo, hi):  # pragma: no cover
    """After the plant: the gust's step and the late, noisy observations of ``live_idx``.

    By chunks of sub-envs: each draws its uniforms (the gust's two pairs first, then the
    noise's four), the logarithms run over the chunk, then Box-Muller over the chunk
    (vectorized), then each sub-env takes its normals.
    """
    npairs = (2 if w.gusty else 0) + (4 if w.noisy else 0)
    U = np.empty((12, _CHUNK))  # rows q: log(u1) of pair q; rows 6 + q: its u2
    Z = np.empty((12, _CHUNK))
    q0 = 4 if w.gusty else 0
    for c in range(0, live_idx.shape[0], _CHUNK):
        idx = live_idx[c:c + _CHUNK]
        m = idx.shape[0]
        for j in range(m):
            i = idx[j]
            for q in range(npairs):
                U[q, j] = uniform32(rs, i)
                U[6 + q, j] = uniform32(rs, i)
        for q in range(npairs):
            for j in range(m):
                U[q, j] = math.log(U[q, j])
        for q in range(npairs):
            for j in range(m):
                Z[2 * q, j], Z[2 * q + 1, j] = box_muller(U[q, j], U[6 + q, j])
        for j in range(m):
            i = idx[j]
            if w.lat == 0:
                for q in range(8):
                    hist[i, 0, q] = x_new[i, q]
            if w.gusty:
                gust_update(ws, i, Z[0, j], Z[1, j], Z[2, j])
            observe_into(i, c0[i] + S, ws, hist, w.noisy, lo, hi, obs, Z, j, q0)


def _nonlinear_world_batch(p, w, live_idx, x, a, steps, violations, max_steps, x_new, obs, fo, bo,
                           ws, hist, queue):  # pragma: no cover
    """:func:`.world_plant.nonlinear_world_plant` and the rules for ``live_idx``, by chunks.

    As :func:`.kernels._nonlinear_batch`: each sub-step's RK4 runs over a chunk of
    sub-envs from the rows of a scratch array; the applied inputs (delay queue, lag) and
    the latency history are written in loops of their own. A step with a contact is run
    again by ``nonlinear_world_plant`` from the saved lag and ball state (the queue holds
    delay + substeps + 1 commands, so the rerun reads what the first run read).
    """
    S = np.empty((_ROWS, _CHUNK))
    h, nsub = w.h, w.substeps
    hh = 0.5 * h
    H = hist.shape[1]
    for c0 in range(0, live_idx.shape[0], _CHUNK):
        idx = live_idx[c0:c0 + _CHUNK]
        m = idx.shape[0]
        for j in range(m):
            i = idx[j]
            for q in range(8):
                S[q, j] = x[i, q]
            for q in range(3):
                S[_B + q, j] = ws[i, VB + q]
                S[_SAVE + q, j], S[_SAVE + 3 + q, j] = ws[i, UA + q], ws[i, VB + q]
            S[_CMD, j], S[_CMD + 1, j], S[_CMD + 2, j] = plant_inputs(p, a[i, 0], a[i, 1], a[i, 2])
            S[_KB, j], S[_CQ, j], S[_GN, j] = ws[i, BALL_DRAG], ws[i, QUAD_DRAG], ws[i, GAIN]
            S[_W, j], S[_W + 1, j], S[_W + 2, j] = air_velocity(ws, i)
            S[_D2, j], S[_HIT, j] = np.inf, 0.0
        for k in range(nsub):
            if k == 0 or w.filtered:
                for j in range(m):
                    i = idx[j]
                    if w.filtered:
                        uf, uw, up = applied_inputs(i, steps[i] * nsub + k, w.lagged, ws, queue,
                                                    S[_CMD, j], S[_CMD + 1, j], S[_CMD + 2, j])
                    else:
                        uf, uw, up = S[_CMD, j], S[_CMD + 1, j], S[_CMD + 2, j]
                        ws[i, UA], ws[i, UA + 1], ws[i, UA + 2] = uf, uw, up
                    S[_F, j], S[_WT, j], S[_WP, j] = S[_GN, j] * uf, uw, up
                _trig_rows(S, m, hh, k == 0)
            for j in range(m):
                px, py, pz = S[0, j], S[1, j], S[2, j]
                r = rk4_world_substep(h, w.gravity, S[_KB, j], S[_CQ, j], S[_W, j], S[_W + 1, j],
                                      S[_W + 2, j], px, py, pz, S[3, j], S[4, j], S[5, j], S[6, j], S[7, j],
                                      S[_B, j], S[_B + 1, j], S[_B + 2, j], S[_F, j], S[_WT, j], S[_WP, j],
                                      S[_ST, j], S[_CT, j], S[_SP, j], S[_CP, j],
                                      S[_SDT, j], S[_CDT, j], S[_SDP, j], S[_CDP, j])
                d2 = segment_closest(px, py, pz, r[0], r[1], r[2])[0]
                S[_HIT, j] = 1.0 if d2 <= w.contact_d2 else S[_HIT, j]
                S[_D2, j] = d2 if d2 < S[_D2, j] else S[_D2, j]
                S[0, j], S[1, j], S[2, j], S[3, j] = r[0], r[1], r[2], r[3]
                S[4, j], S[5, j], S[6, j], S[7, j] = r[4], r[5], r[6], r[7]
                S[_B, j], S[_B + 1, j], S[_B + 2, j] = r[8], r[9], r[10]
                S[_ST, j], S[_CT, j], S[_SP, j], S[_CP, j] = r[11], r[12], r[13], r[14]
            for j in range(m if w.lat > 0 else 0):
                i = idx[j]
                q = (steps[i] * nsub + k + 1) % H
                for c in range(8):
                    hist[i, q, c] = S[c, j]
        for j in range(m):
            i = idx[j]
            if S[_HIT, j] == 0.0:
                for q in range(3):
                    ws[i, VB + q] = S[_B + q, j]
                r = with_outcome(p, (S[0, j], S[1, j], S[2, j], S[3, j], S[4, j], S[5, j], S[6, j],
                                     S[7, j], math.sqrt(S[_D2, j]), False, 0.0, 0.0))
            else:  # a contact: the plant itself, from the step's start, gives its time and speed
                for q in range(3):
                    ws[i, UA + q], ws[i, VB + q] = S[_SAVE + q, j], S[_SAVE + 3 + q, j]
                r = with_outcome(p, nonlinear_world_plant(w, i, steps[i] * nsub, x, ws, queue, hist,
                                                          S[_CMD, j], S[_CMD + 1, j], S[_CMD + 2, j]))
            _write_step(p, i, r, steps, violations, max_steps, x_new, obs, fo, bo)


def world_reset_batch(w, done, pos, x, obs, ws, rs, hist, queue, base, wblocks, sblocks, ridx, rlo, rhi,
                      rgrid, lo, hi):  # pragma: no cover
    """The world's part of :func:`.kernels.reset_batch`, run after it for the same ``done``.

    Sub-env i's episode k = pos[i] - 1 of its block: true parameters ``base`` with the
    entries ``ridx`` drawn from ``rlo + (rhi - rlo) * wblocks[i, k]`` (where ``rgrid`` > 0:
    :func:`.world_plant.on_grid` of the sub-step counts ``rlo``..``rhi``), the noise generator
    seeded with ``sblocks[i, k]``; the ball's velocity from the start state, the actuators
    at hover, the gust from its stationary law, the history full of the start state, and
    the first observation.
    """
    Z = np.empty((8, 1))  # the first observation's normals
    for i in range(done.shape[0]):
        if not done[i]:
            continue
        k = pos[i] - 1
        for j in range(base.shape[0]):
            ws[i, j] = base[j]
        for j in range(ridx.shape[0]):
            u = wblocks[i, k, j]
            ws[i, ridx[j]] = on_grid(u, rlo[j], rhi[j], rgrid[j]) if rgrid[j] > 0.0 else rlo[j] + (
                rhi[j] - rlo[j]) * u
        world_derived(ws, i, w.obs_noise_std, w.h, w.dt)
        for j in range(4):
            rs[i, j] = sblocks[i, k, j]
        ws[i, VB], ws[i, VB + 1], ws[i, VB + 2] = 0.0 - x[i, 3], 0.0 - x[i, 4], 0.0 - x[i, 5]
        ws[i, UA], ws[i, UA + 1], ws[i, UA + 2] = w.hover, 0.0, 0.0
        ws[i, GUST], ws[i, GUST + 1], ws[i, GUST + 2] = 0.0, 0.0, 0.0
        if w.gusty:
            z0, z1 = gauss_pair(rs, i)
            z2 = gauss_pair(rs, i)[0]
            g = ws[i, GUST_STD]
            ws[i, GUST], ws[i, GUST + 1], ws[i, GUST + 2] = g * z0, g * z1, g * z2
        for q in range(hist.shape[1]):
            for j in range(8):
                hist[i, q, j] = x[i, j]
        for q in range(queue.shape[1]):
            queue[i, q, 0], queue[i, q, 1], queue[i, q, 2] = w.hover, 0.0, 0.0
        for q in range(0, 8 if w.noisy else 0, 2):
            Z[q, 0], Z[q + 1, 0] = gauss_pair(rs, i)
        observe_into(i, 0, ws, hist, w.noisy, lo, hi, obs, Z, 0, 0)


_JITABLE = (world_plant.on_grid, world_plant.xoshiro_next, world_plant.uniform32, world_plant.box_muller,
            world_plant.gauss_pair, world_plant._combined_std,
            world_plant.world_derived, world_plant.observe_into, world_plant.gust_update,
            world_plant.applied_inputs, world_plant.air_velocity, world_plant.drag_accel,
            world_plant.world_deriv, world_plant._along, world_plant._rotate,
            world_plant.rk4_world_substep, world_plant.nonlinear_world_plant,
            world_plant.linear_world_plant)
_NOT_INLINED = (world_plant.nonlinear_world_plant, world_plant.world_derived, _nonlinear_world_batch,
                _observe_batch)


@functools.cache
def world_loops(compiled: bool = True) -> SimpleNamespace:
    """``step`` (:func:`world_step_batch`) and ``reset`` (:func:`world_reset_batch`).

    Compiled with :func:`.kernels.loops`'s functions (registered by it); with
    ``compiled=False`` the same functions run interpreted: identical results.
    """
    if not compiled:
        return SimpleNamespace(step=world_step_batch, reset=world_reset_batch, compiled=False)
    kernels.loops(True)  # registers the rule and plant functions with numba
    import numba
    from numba.extending import register_jitable

    kernels.invalidate_stale_cache(Path(__file__), (Path(world_plant.__file__),))
    for fn in (*_JITABLE, _nonlinear_world_batch, _observe_batch):
        register_jitable(inline="never" if fn in _NOT_INLINED else "always")(fn)
    jit = numba.njit(cache=True, fastmath=False)
    return SimpleNamespace(step=jit(world_step_batch), reset=jit(world_reset_batch), compiled=True)
