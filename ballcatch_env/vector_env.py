"""Native numpy-batched vector version of ``BallCatch-v0``."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import fast_step
from .config import BallCatchConfig
from .dynamics import linear_step, nonlinear_step, segment_approach
from .env import (
    IC_BLOCK,
    OPTION_KEYS,
    VIOLATION_TOL,
    observation_bound,
    parse_action,
    parse_options,
    scale_uniforms,
)
from .model import linear_model

__all__ = ["BallCatchVectorEnv"]


class BallCatchVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`BallCatchEnv` stepped as one numpy batch.

    Same dynamics, catch test, reward and info as the single env. Autoreset mode is
    ``NEXT_STEP`` (gymnasium's default): the step after an episode ends resets that
    sub-env, ignores its action and returns reward 0. ``reset(seed=s)`` seeds sub-env
    i with ``s + i``; with the same seeds and actions the outputs equal those of
    ``num_envs`` single envs exactly.

    Parameters
    ----------
    num_envs : int
        Number of sub-environments.
    max_episode_steps : int, optional
        Truncation step count (``gym.make_vec`` passes the registration's); the
        episode also truncates at the config's ``episode_duration``.
    render_mode : None
        Rendering is offered by the single env only.
    use_numba : bool, optional
        Step the linear plant with the fused numba kernel of :mod:`.fast_step` (same
        results to the bit). Default: where numba is installed (the ``fast`` extra).
    **config
        Fields of :class:`BallCatchConfig`.

    Reset options take the single env's keys; each value is a scalar or an array of
    shape (num_envs,), to pin every sub-env's first initial condition at once.
    Info arrays come with gymnasium's ``_key`` masks.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None,
                 render_mode: str | None = None, use_numba: bool | None = None,
                 **config: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("BallCatchVectorEnv does not render; use BallCatchEnv for frames")
        self.num_envs = int(num_envs)
        if use_numba is None:
            use_numba = fast_step.AVAILABLE
        self.config = BallCatchConfig(**config)
        self.model = linear_model(self.config)
        self.render_mode = None
        steps = self.config.max_episode_steps
        if max_episode_steps is not None:
            if int(max_episode_steps) < 1:
                raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
            steps = min(steps, int(max_episode_steps))
        self.max_episode_steps = steps
        high = observation_bound(self.config).astype(np.float32)
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        c = self.config
        self._obs_low = self.single_observation_space.low.astype(np.float64)
        self._obs_high = self.single_observation_space.high.astype(np.float64)
        self._limits = {"p_z0": c.position_limit, "p_x0": c.position_limit,
                        "p_y0": c.position_limit, "v_bz": c.velocity_limit}
        self._ranges = np.array([c.p_z0_range, c.p_x0_range, c.v_bz_range, c.p_y0_range])
        self._bound = np.array([c.position_limit] * 3 + [c.velocity_limit] * 3
                               + [c.angle_limit] * 2)[:, None]
        self._cons_rows = np.array([3, 4, 6, 7])  # eq. 15: vx, vy, theta, phi
        self._cons_lim = np.array([c.v_max, c.v_max, c.tilt_max, c.tilt_max])[:, None] + VIOLATION_TOL
        if use_numba and not fast_step.AVAILABLE:
            raise ValueError("use_numba=True needs numba: pip install 'ballcatch[fast]'")
        self._kernel = self._reset_kernel = None
        if use_numba and c.dynamics == "linear":
            self._kernel, self._reset_kernel = fast_step.kernels()
        self._off_flat = self.model.action_offset.copy()
        self._scale_flat = self.model.action_scale.copy()
        self._kernel_params = np.array([
            c.dt, c.gravity, c.catch_radius, c.v_max + VIOLATION_TOL, c.tilt_max + VIOLATION_TOL,
            c.position_limit, c.velocity_limit, c.angle_limit, c.velocity_cost, c.catch_bonus,
            c.failure_penalty])
        self._u_scale = self.model.action_scale[:, None]
        self._u_off = self.model.action_offset[:, None]
        self._rngs: list[np.random.Generator] | None = None
        n = self.num_envs
        self._x = np.zeros((8, n))  # component-first: one contiguous row per state
        self._steps = np.zeros(n, dtype=np.int64)
        self._violations = np.zeros(n, dtype=np.int64)
        self._prev_done = np.zeros(n, dtype=bool)
        self._reset_called = False
        self._ic_blocks = np.zeros((n, IC_BLOCK, 4))
        self._ic_pos = np.full(n, IC_BLOCK)

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        n = self.num_envs
        pinned = self._parse_batched_options(options)
        if seed is not None:
            self._rngs = [seeding.np_random(int(seed) + i)[0] for i in range(n)]
            self._ic_pos[:] = IC_BLOCK
        elif self._rngs is None:
            self._rngs = [seeding.np_random(None)[0] for _ in range(n)]
        ic = self._draw(np.arange(n))  # (n, 4) in OPTION_KEYS order
        for j, key in enumerate(OPTION_KEYS):
            if key in pinned:
                ic[:, j] = pinned[key]
        self._start(np.ones(n, dtype=bool), ic)
        self._prev_done[:] = False
        self._reset_called = True
        return self._observe(np.arange(n)), self._ic_info(ic, np.ones(n, dtype=bool))

    def _parse_batched_options(self, options: dict[str, Any] | None) -> dict[str, np.ndarray]:
        if options is None:
            return {}
        if not isinstance(options, dict):
            raise TypeError(f"options must be a dict, got {type(options).__name__}")
        parse_options({k: 0.0 for k in options}, self._limits)  # rejects unknown keys
        out = {}
        for key, value in options.items():
            arr = np.asarray(value)
            if arr.ndim == 0:
                arr = np.full(self.num_envs, arr)
            if arr.shape != (self.num_envs,):
                raise ValueError(f"reset option {key!r} must be a scalar or have shape "
                                 f"({self.num_envs},), got {arr.shape}")
            out[key] = np.array([parse_options({key: v}, self._limits)[key] for v in arr.tolist()])
        return out

    def _draw(self, idx: np.ndarray) -> np.ndarray:
        """Initial conditions (k, 4) for sub-envs ``idx``, as the single env draws them."""
        pos = self._ic_pos
        for i in idx[pos[idx] == IC_BLOCK].tolist():
            self._ic_blocks[i] = self._rngs[i].random((IC_BLOCK, 4))
            pos[i] = 0
        r = self._ic_blocks[idx, pos[idx]]
        pos[idx] += 1
        return scale_uniforms(r, self._ranges)

    def _start(self, mask: np.ndarray, ic: np.ndarray) -> None:
        x = np.zeros((8, int(mask.sum())))
        x[0], x[1], x[2], x[5] = ic[:, 1], ic[:, 3], ic[:, 0], -ic[:, 2]
        self._x[:, mask] = x
        self._steps[mask] = 0
        self._violations[mask] = 0

    def _ic_info(self, ic: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
        info: dict[str, Any] = {}
        for j, key in enumerate(OPTION_KEYS):
            full = np.zeros(self.num_envs)
            full[mask] = ic[:, j]
            info[key], info["_" + key] = full, mask.copy()
        return info

    def _observe(self, idx: np.ndarray) -> np.ndarray:
        std = self.config.obs_noise_std
        if std == 0.0:
            return self._x.T.astype(np.float32)
        obs = self._x.T.copy()
        for i in idx.tolist():  # per-env generators keep parity with the single env
            noisy = obs[i] + std * self._rngs[i].standard_normal(8)
            obs[i] = np.clip(noisy, self._obs_low, self._obs_high)
        return obs.astype(np.float32)

    # ---------------------------------------------------------------- physics
    def _physics_numpy(self, actions: Any) -> tuple:
        """Plant step, catch test, eq. 15 and failure checks, reward, in numpy."""
        n, c = self.num_envs, self.config
        u = np.clip(parse_action(actions, (n, 3)).T, -1.0, 1.0)
        u *= self._u_scale
        u += self._u_off
        x = self._x
        if c.dynamics == "linear":
            x_new = linear_step(x, u, c.dt, c.gravity)
            dist, hit, s_hit = segment_approach(x[0:3], x_new[0:3], c.catch_radius)
            t_hit = s_hit * c.dt
            vx, vy, vz = x[3:6]
            speed = np.sqrt(vx * vx + vy * vy + vz * vz) if hit.any() else np.zeros(n)
        else:
            x_new, dist, hit, t_hit, speed = nonlinear_step(x, u, c.dt, c.plant_substeps,
                                                            c.catch_radius)
        ax = np.abs(x_new)
        violation = (ax[self._cons_rows] > self._cons_lim).any(axis=0)
        out = (ax > self._bound).any(axis=0)
        sq = np.square(x_new[0:6])
        reward = np.sqrt(sq[0] + sq[1] + sq[2])
        reward += c.velocity_cost * np.sqrt(sq[3] + sq[4] + sq[5])
        reward *= -c.dt
        if hit.any():
            reward[hit] += c.catch_bonus
        failed = out & ~hit
        if failed.any():
            reward[failed] -= c.failure_penalty
        return x_new, dist, hit, t_hit, speed, violation, out, reward

    def _physics_kernel(self, actions: Any) -> tuple:
        """The same as :meth:`_physics_numpy` for the linear plant, in one numba loop."""
        n = self.num_envs
        a = actions if isinstance(actions, np.ndarray) and actions.dtype in (np.float32, np.float64) \
            else parse_action(actions, (n, 3))
        if a.shape != (n, 3):
            raise ValueError(f"action must have shape {(n, 3)}, got {a.shape}")
        x_new = np.empty((8, n))
        self._obs_out = obs = np.empty((n, 8), dtype=np.float32)
        dist, t_hit, speed, reward = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        hit, violation, out = np.empty(n, bool), np.empty(n, bool), np.empty(n, bool)
        if not self._kernel(self._x, a, self._off_flat, self._scale_flat, self._kernel_params, x_new,
                            obs, dist, hit, t_hit, speed, violation, out, reward):
            raise ValueError("action must be finite")
        return x_new, dist, hit, t_hit, speed, violation, out, reward

    def _reset_with_kernel(self, done: np.ndarray, reward: np.ndarray, terminated: np.ndarray,
                           truncated: np.ndarray, info: dict[str, Any]) -> None:
        """:meth:`_draw` + :meth:`_start` + :meth:`_ic_info` for the kernel path, in one loop."""
        pos = self._ic_pos
        for i in np.flatnonzero(done & (pos == IC_BLOCK)).tolist():
            self._ic_blocks[i] = self._rngs[i].random((IC_BLOCK, 4))
            pos[i] = 0
        ic = np.zeros((4, self.num_envs))
        self._reset_kernel(done, self._ic_blocks, pos, self._ranges, self._x, self._obs_out,
                               self._steps, self._violations, reward, terminated, truncated, ic)
        for j, key in enumerate(OPTION_KEYS):
            info[key], info["_" + key] = ic[j], done.copy()

    # ------------------------------------------------------------------- step
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        if not self._reset_called:
            raise RuntimeError("call reset() before step()")
        n, c = self.num_envs, self.config
        t_prev = self._steps * c.dt
        if self._kernel is not None:
            x_new, dist, hit, t_hit, speed, violation, out, reward = self._physics_kernel(actions)
        else:
            x_new, dist, hit, t_hit, speed, violation, out, reward = self._physics_numpy(actions)
        self._x = x_new
        self._steps += 1
        self._violations += violation
        failed = out & ~hit
        any_hit = hit.any()
        terminated = hit | failed
        truncated = self._steps >= self.max_episode_steps
        done = self._prev_done
        any_done = done.any()
        live = ~done
        info: dict[str, Any] = {}
        for key, val in (("is_success", hit), ("distance", dist),
                         ("constraint_violation", violation),
                         ("constraint_violations", self._violations.copy()),
                         ("out_of_bounds", out)):
            if any_done:
                val[done] = 0  # fresh arrays, zeroed in place where the sub-env resets
            info[key], info["_" + key] = val, live.copy()
        caught = hit & live
        if any_hit:
            info["catch_speed"] = np.where(caught, speed, 0.0)
            info["catch_time"] = np.where(caught, t_prev + t_hit, 0.0)
        else:
            info["catch_speed"], info["catch_time"] = np.zeros(n), np.zeros(n)
        info["_catch_speed"], info["_catch_time"] = caught, caught.copy()

        if any_done and self._kernel is not None:
            self._reset_with_kernel(done, reward, terminated, truncated, info)
        elif any_done:
            idx = np.flatnonzero(done)
            ic = self._draw(idx)
            self._start(done, ic)
            reward[done] = 0.0
            terminated[done] = False
            truncated[done] = False
            info.update(self._ic_info(ic, done))
        self._prev_done = terminated | truncated
        if self._kernel is not None and c.obs_noise_std == 0.0:
            obs = self._obs_out  # written by the kernels
        else:
            obs = self._observe(np.arange(n))
        return obs, reward, terminated, truncated, info
