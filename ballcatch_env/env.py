"""The ``BallCatch-v0`` environment: a quadrotor catching a vertically thrown ball."""

from __future__ import annotations

import logging
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .config import BallCatchConfig
from .dynamics import nonlinear_step
from .model import LinearModel, linear_model

__all__ = ["BallCatchEnv", "OPTION_KEYS", "IC_BLOCK", "VIOLATION_TOL", "observation_bound", "parse_action",
           "initial_condition", "scale_uniforms"]

logger = logging.getLogger(__name__)

OPTION_KEYS = ("p_z0", "p_x0", "v_bz", "p_y0")
# Initial conditions are drawn from np_random in blocks of this many episodes, so that
# the vector env can reset many sub-envs per step without a generator call for each.
IC_BLOCK = 64
# A state-constraint violation is counted beyond this margin, so that a controller
# holding a bound exactly (up to solver round-off) is not charged with violating it.
VIOLATION_TOL = 1e-6


def observation_bound(config: BallCatchConfig) -> np.ndarray:
    """Finite bound on |observation| that the failure bound keeps every observation within.

    An episode ends as soon as the state leaves the failure bound, so an observation
    can exceed it by at most one step of motion; that margin (and 1 %) is added.
    """
    c = config
    rate_step = c.body_rate_max * c.dt
    acc = max(c.thrust_max, abs(c.thrust_min), c.gravity * (c.angle_limit + rate_step))
    vel = c.velocity_limit + acc * c.dt
    pos = c.position_limit + vel * c.dt
    ang = c.angle_limit + rate_step
    return 1.01 * np.array([pos, pos, pos, vel, vel, vel, ang, ang])


def parse_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Validate an action array: right shape, finite. Returns float64, not yet clipped."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action must be a numeric array of shape {shape}: {exc}") from None
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action must be finite, got {action!r}")
    return a


def parse_options(options: dict[str, Any] | None, limits: dict[str, float]) -> dict[str, float]:
    """Validate reset options: known keys, finite real values inside the failure bound."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options must be a dict, got {type(options).__name__}")
    unknown = set(options) - set(OPTION_KEYS)
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: {OPTION_KEYS}")
    out = {}
    for key, value in options.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise TypeError(f"reset option {key!r} must be a real number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"reset option {key!r} must be finite, got {value}")
        if abs(value) > limits[key]:
            raise ValueError(f"reset option {key!r}={value} lies outside the failure bound "
                             f"+-{limits[key]}")
        out[key] = value
    return out


def scale_uniforms(r: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """Map uniforms r (..., 4) in [0, 1) to (p_z0, p_x0, v_bz, p_y0) within ``ranges`` (4, 2)."""
    return ranges[:, 0] + (ranges[:, 1] - ranges[:, 0]) * r


def initial_condition(r: np.ndarray, ranges: np.ndarray, pinned: dict[str, float]) -> dict[str, float]:
    """Initial condition from four uniforms; pinned keys override the drawn values.

    The uniforms are consumed whether or not a key is pinned, so pinning one value
    leaves the others' random stream unchanged.
    """
    ic = dict(zip(OPTION_KEYS, scale_uniforms(r, ranges).tolist()))
    ic.update(pinned)
    return ic


class BallCatchEnv(gym.Env):
    r"""A quadrotor catches a ball thrown straight up, in the relative frame of the paper.

    ## Description
    The state is the quadrotor's position and velocity relative to the ball,
    p = p_quad - p_ball and v = v_quad - v_ball, plus pitch and roll. Gravity acts on
    both bodies and cancels, so x = 0, u = 0 is the quadrotor falling with the ball,
    thrust off. The quadrotor must bring |p| below the catch radius (0.1 m).

    ## Observation Space
    ``Box(-high, high, (8,), float32)``, physical units; equal to the true state when
    ``obs_noise_std`` is 0 (model-based controllers read x from it). ``high`` is the
    failure bound plus one step of motion (``observation_bound``).

    | Num | Observation | Unit |
    |-----|-------------|------|
    | 0-2 | relative position px, py, pz | m |
    | 3-5 | relative velocity vx, vy, vz | m/s |
    | 6   | pitch theta | rad |
    | 7   | roll phi | rad |

    ## Action Space
    ``Box(-1, 1, (3,), float32)``, mapped affinely to [u_min, u_max] by
    ``env.unwrapped.model.to_physical``. Actions outside the box are clipped; NaN,
    inf or a wrong shape raise ValueError.

    | Num | Action | Physical range |
    |-----|--------|----------------|
    | 0   | mass-normalized thrust f | [0, f_max] m/s^2 (``"paper"``: [-f_max, f_max]) |
    | 1   | pitch rate w_theta | [-w_max, w_max] rad/s |
    | 2   | roll rate w_phi | [-w_max, w_max] rad/s |

    ## Dynamics
    ``dynamics="linear"`` (default): x+ = A x + B u, the paper's eq. 7 with step dt.
    ``dynamics="nonlinear"``: relative acceleration f R(theta, phi) e3, RK4 at
    ``plant_dt``, inputs held over dt.

    ## Reward
    Per step, with x the state after the step:
    ``-dt * (|p| + velocity_cost * |v|)``, plus ``catch_bonus`` on a catch, minus
    ``failure_penalty`` when the failure bound ends the episode.

    ## Starting State
    The quadrotor starts at rest and level, the ball moving up at v_bz:
    x0 = [p_x0, p_y0, p_z0, 0, 0, -v_bz, 0, 0], each drawn uniformly from the config's
    range, or pinned with ``reset(options={"p_z0": .., "p_x0": .., "v_bz": .., "p_y0": ..})``.
    Pinned values may lie outside the sampling ranges (not outside the failure bound).
    The uniforms behind the draws come from ``np_random`` in blocks of ``IC_BLOCK``
    episodes (same seed, same initial conditions; the vector env reproduces them).

    ## Episode End
    - Termination, success: the closest approach within the step (each plant
      sub-step for the nonlinear plant) is within ``catch_radius``; a fly-through
      between samples counts.
    - Termination, failure: |p_i| > position_limit, |v_i| > velocity_limit or
      |theta|, |phi| > angle_limit after the step.
    - Truncation: after ``episode_duration`` (1.5 s = 30 steps by default), by the
      registration's ``max_episode_steps`` and by the env itself.

    ## Info
    Every step: ``is_success`` (bool), ``distance`` (closest approach within the step,
    m), ``constraint_violation`` (the new state breaks eq. 15 by more than 1e-6), ``constraint_violations``
    (count of such steps so far), ``out_of_bounds`` (failure bound crossed). On a catch
    also ``catch_speed`` (m/s) and ``catch_time`` (s since reset). Reset info holds the
    initial condition ``p_z0, p_x0, v_bz, p_y0``.

    ## Arguments
    Every field of :class:`BallCatchConfig` is a keyword argument, e.g.
    ``gym.make("BallCatch-v0", dt=0.02, dynamics="nonlinear")``; plus ``render_mode``
    (``"rgb_array"`` or ``"human"``). The registration's ``max_episode_steps=30`` is
    1.5 s at the default dt; with another ``dt`` or ``episode_duration`` pass the
    matching ``max_episode_steps=round(episode_duration / dt)`` to ``gym.make`` (the
    env itself always truncates at ``episode_duration``; gymnasium's TimeLimit cannot
    see the kwargs).

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        self.config = BallCatchConfig(**config)
        self.model: LinearModel = linear_model(self.config)
        self.render_mode = render_mode
        high = observation_bound(self.config)
        self.observation_space = spaces.Box(-high.astype(np.float32), high.astype(np.float32),
                                            dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        c = self.config
        self._obs_low = self.observation_space.low.astype(np.float64)
        self._obs_high = self.observation_space.high.astype(np.float64)
        self._limits = {"p_z0": c.position_limit, "p_x0": c.position_limit,
                        "p_y0": c.position_limit, "v_bz": c.velocity_limit}
        self._ranges = np.array([c.p_z0_range, c.p_x0_range, c.v_bz_range, c.p_y0_range])
        # Scalar coefficients of the action map, for the fast linear path.
        self._u_off = self.model.action_offset.tolist()
        self._u_scale = self.model.action_scale.tolist()
        self._x: list[float] | None = None
        self._steps = 0
        self._violations = 0
        self._initial: dict[str, float] = {}
        self._renderer = None
        self._ic_block: np.ndarray | None = None
        self._ic_pos = IC_BLOCK

    # ------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        pinned = parse_options(options, self._limits)
        if seed is not None or self._ic_block is None:
            self._ic_block, self._ic_pos = None, IC_BLOCK
        if self._ic_pos == IC_BLOCK:
            self._ic_block, self._ic_pos = self.np_random.random((IC_BLOCK, 4)), 0
        ic = initial_condition(self._ic_block[self._ic_pos], self._ranges, pinned)
        self._ic_pos += 1
        self._x = [ic["p_x0"], ic["p_y0"], ic["p_z0"], 0.0, 0.0, -ic["v_bz"], 0.0, 0.0]
        self._steps = 0
        self._violations = 0
        self._initial = ic
        if self._renderer is not None:
            self._renderer.reset(self._x)
        return self._observe(), dict(ic)

    def _observe(self) -> np.ndarray:
        std = self.config.obs_noise_std
        if std == 0.0:
            return np.array(self._x, dtype=np.float32)
        noisy = np.asarray(self._x) + std * self.np_random.standard_normal(8)
        return np.clip(noisy, self._obs_low, self._obs_high).astype(np.float32)

    # ------------------------------------------------------------------- step
    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._x is None:
            raise RuntimeError("call reset() before step()")
        if type(action) is np.ndarray and action.shape == (3,) and action.dtype.kind == "f":
            a0, a1, a2 = action.tolist()
            if not (math.isfinite(a0) and math.isfinite(a1) and math.isfinite(a2)):
                raise ValueError(f"action must be finite, got {action!r}")
        else:
            a0, a1, a2 = parse_action(action, (3,)).tolist()
        a0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
        a1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
        a2 = -1.0 if a2 < -1.0 else (1.0 if a2 > 1.0 else a2)
        off, sc = self._u_off, self._u_scale
        f = off[0] + sc[0] * a0
        wt = off[1] + sc[1] * a1
        wp = off[2] + sc[2] * a2
        c = self.config
        x = self._x
        if c.dynamics == "linear":
            x_new, dist, hit, t_hit, speed = _linear_step_scalar(x, f, wt, wp, c)
        else:
            xn, d, h, th, sp = nonlinear_step(np.array(x)[:, None], np.array([[f], [wt], [wp]]),
                                              c.dt, c.plant_substeps, c.catch_radius)
            x_new, dist, hit, t_hit, speed = (xn[:, 0].tolist(), float(d[0]), bool(h[0]),
                                              float(th[0]), float(sp[0]))
        t_prev = self._steps * c.dt
        self._x = x_new
        self._steps += 1
        px, py, pz, vx, vy, vz, th_, ph_ = x_new
        vmax, tmax = c.v_max + VIOLATION_TOL, c.tilt_max + VIOLATION_TOL
        violation = abs(vx) > vmax or abs(vy) > vmax or abs(th_) > tmax or abs(ph_) > tmax
        self._violations += violation
        pl, vl, al = c.position_limit, c.velocity_limit, c.angle_limit
        out = (abs(px) > pl or abs(py) > pl or abs(pz) > pl or abs(vx) > vl or abs(vy) > vl
               or abs(vz) > vl or abs(th_) > al or abs(ph_) > al)
        failed = out and not hit
        reward = -c.dt * (math.sqrt(px * px + py * py + pz * pz)
                          + c.velocity_cost * math.sqrt(vx * vx + vy * vy + vz * vz))
        if hit:
            reward += c.catch_bonus
        elif failed:
            reward -= c.failure_penalty
        truncated = self._steps >= c.max_episode_steps
        info = {"is_success": hit, "distance": dist, "constraint_violation": violation,
                "constraint_violations": self._violations, "out_of_bounds": out}
        if hit:
            info["catch_speed"] = speed
            info["catch_time"] = t_prev + t_hit
        if self._renderer is not None:
            self._renderer.append(x_new, self._steps * c.dt)
            if self.render_mode == "human":
                self.render()
        return self._observe(), reward, hit or failed, truncated, info

    # ----------------------------------------------------------------- render
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            logger.warning("render() called without a render_mode; pass render_mode= to make()")
            return None
        if self._renderer is None:
            from .rendering import Renderer

            self._renderer = Renderer(self.config, human=self.render_mode == "human")
            if self._x is not None:
                self._renderer.reset(self._x)
        return self._renderer.render(self._initial, self._steps * self.config.dt)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._ic_block: np.ndarray | None = None
        self._ic_pos = IC_BLOCK


def _linear_step_scalar(x: list[float], f: float, wt: float, wp: float,
                        c: BallCatchConfig) -> tuple[list[float], float, bool, float, float]:
    """Scalar twin of ``dynamics.linear_step`` + ``segment_approach`` (same operations).

    ``fast_step._kernel`` repeats these lines for numba; the three are kept operation for
    operation alike, which the vector/single parity tests check to the bit.
    """
    dt = c.dt
    dg = dt * c.gravity
    px, py, pz, vx, vy, vz, th, ph = x
    nx, ny, nz = px + dt * vx, py + dt * vy, pz + dt * vz
    x_new = [nx, ny, nz, vx + dg * th, vy - dg * ph, vz + dt * f, th + dt * wt, ph + dt * wp]
    d0, d1, d2 = nx - px, ny - py, nz - pz
    a = d0 * d0 + d1 * d1 + d2 * d2
    b = px * d0 + py * d1 + pz * d2
    c0 = px * px + py * py + pz * pz
    if a > 0.0:
        s = -b / a
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    else:
        s = 0.0
    q0, q1, q2 = px + s * d0, py + s * d1, pz + s * d2
    dist = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    r = c.catch_radius
    hit = dist <= r
    t_hit = speed = 0.0
    if hit:
        r2 = r * r
        if c0 <= r2:
            s_hit = 0.0
        else:
            disc = b * b - a * (c0 - r2)
            s_hit = (-b - math.sqrt(disc if disc > 0.0 else 0.0)) / (a if a > 0.0 else 1.0)
            s_hit = 0.0 if s_hit < 0.0 else (1.0 if s_hit > 1.0 else s_hit)
        t_hit = s_hit * dt
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    return x_new, dist, hit, t_hit, speed

