"""Optional numba kernel for the vector env's linear step (``pip install 'ballcatch[fast]'``).

One fused loop over the sub-envs does what ``dynamics.linear_step``,
``dynamics.segment_approach`` and the env's checks and reward do in ~40 numpy calls,
with the scalar env's operations in the scalar env's order, so the results stay bit
for bit those of :class:`~ballcatch_env.BallCatchEnv` (numba compiles without fast-math:
no reassociation, no fused multiply-add). Without numba the vector env uses numpy.
"""

from __future__ import annotations

import functools
import importlib.util
import math
from collections.abc import Callable

__all__ = ["AVAILABLE", "kernels"]

# numba is imported (and the kernels compiled, or loaded from numba's cache) only when a
# vector env first needs them, so `import ballcatch_env` stays light.
AVAILABLE = importlib.util.find_spec("numba") is not None


def _kernel(x, a, off, sc, p, x_new, obs, dist, hit, t_hit, speed, viol, out, reward):  # pragma: no cover
    """See the module docstring; ``p`` packs the scalar parameters, ``obs`` (n, 8) float32
    receives the new state. Returns False on a non-finite action."""
    dt, g, r, vmax, tmax, pl, vl, al, vc, bonus, pen = (p[0], p[1], p[2], p[3], p[4], p[5], p[6],
                                                        p[7], p[8], p[9], p[10])
    dg = dt * g
    finite = True
    for i in range(x.shape[1]):
        a0 = float(a[i, 0])
        a1 = float(a[i, 1])
        a2 = float(a[i, 2])
        if not (math.isfinite(a0) and math.isfinite(a1) and math.isfinite(a2)):
            finite = False
        a0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
        a1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
        a2 = -1.0 if a2 < -1.0 else (1.0 if a2 > 1.0 else a2)
        f = off[0] + sc[0] * a0
        wt = off[1] + sc[1] * a1
        wp = off[2] + sc[2] * a2
        px, py, pz = x[0, i], x[1, i], x[2, i]
        vx, vy, vz = x[3, i], x[4, i], x[5, i]
        th, ph = x[6, i], x[7, i]
        nx, ny, nz = px + dt * vx, py + dt * vy, pz + dt * vz
        nvx, nvy, nvz = vx + dg * th, vy - dg * ph, vz + dt * f
        nth, nph = th + dt * wt, ph + dt * wp
        x_new[0, i], x_new[1, i], x_new[2, i] = nx, ny, nz
        x_new[3, i], x_new[4, i], x_new[5, i] = nvx, nvy, nvz
        x_new[6, i], x_new[7, i] = nth, nph
        obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3] = nx, ny, nz, nvx
        obs[i, 4], obs[i, 5], obs[i, 6], obs[i, 7] = nvy, nvz, nth, nph
        d0, d1, d2 = nx - px, ny - py, nz - pz
        aa = d0 * d0 + d1 * d1 + d2 * d2
        b = px * d0 + py * d1 + pz * d2
        c0 = px * px + py * py + pz * pz
        if aa > 0.0:
            s = -b / aa
            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        else:
            s = 0.0
        q0, q1, q2 = px + s * d0, py + s * d1, pz + s * d2
        d = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        dist[i] = d
        h = d <= r
        hit[i] = h
        t_hit[i] = 0.0
        speed[i] = 0.0
        if h:
            r2 = r * r
            if c0 <= r2:
                s_hit = 0.0
            else:
                disc = b * b - aa * (c0 - r2)
                s_hit = (-b - math.sqrt(disc if disc > 0.0 else 0.0)) / (aa if aa > 0.0 else 1.0)
                s_hit = 0.0 if s_hit < 0.0 else (1.0 if s_hit > 1.0 else s_hit)
            t_hit[i] = s_hit * dt
            speed[i] = math.sqrt(vx * vx + vy * vy + vz * vz)
        viol[i] = abs(nvx) > vmax or abs(nvy) > vmax or abs(nth) > tmax or abs(nph) > tmax
        o = (abs(nx) > pl or abs(ny) > pl or abs(nz) > pl or abs(nvx) > vl or abs(nvy) > vl
             or abs(nvz) > vl or abs(nth) > al or abs(nph) > al)
        out[i] = o
        rw = -dt * (math.sqrt(nx * nx + ny * ny + nz * nz)
                    + vc * math.sqrt(nvx * nvx + nvy * nvy + nvz * nvz))
        if h:
            rw += bonus
        elif o:
            rw -= pen
        reward[i] = rw
    return finite


def _reset(done, blocks, pos, ranges, x, obs, steps, violations, reward, terminated, truncated,
           ic_out):  # pragma: no cover
    """Autoreset the ``done`` sub-envs from their uniform blocks (refilled beforehand).

    The same arithmetic as ``env.scale_uniforms`` and the vector env's ``_start``.
    """
    for i in range(done.shape[0]):
        if not done[i]:
            continue
        k = pos[i]
        pos[i] = k + 1
        pz0 = ranges[0, 0] + (ranges[0, 1] - ranges[0, 0]) * blocks[i, k, 0]
        px0 = ranges[1, 0] + (ranges[1, 1] - ranges[1, 0]) * blocks[i, k, 1]
        vbz = ranges[2, 0] + (ranges[2, 1] - ranges[2, 0]) * blocks[i, k, 2]
        py0 = ranges[3, 0] + (ranges[3, 1] - ranges[3, 0]) * blocks[i, k, 3]
        for j in range(8):
            x[j, i] = 0.0
            obs[i, j] = 0.0
        x[0, i], x[1, i], x[2, i], x[5, i] = px0, py0, pz0, -vbz
        obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 5] = px0, py0, pz0, -vbz
        steps[i] = 0
        violations[i] = 0
        reward[i] = 0.0
        terminated[i] = False
        truncated[i] = False
        ic_out[0, i], ic_out[1, i], ic_out[2, i], ic_out[3, i] = pz0, px0, vbz, py0


@functools.cache
def kernels() -> tuple[Callable, Callable]:
    """The compiled (step, reset) kernels; raises ImportError without numba."""
    import numba

    jit = numba.njit(cache=True, fastmath=False)
    return jit(_kernel), jit(_reset)
