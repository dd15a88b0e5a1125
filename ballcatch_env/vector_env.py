"""Native batched vector version of ``BallCatch-v0``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import kernels
from .checks import is_integer
from .config import BallCatchConfig
from .env import (
    IC_BLOCK,
    OPTION_KEYS,
    config_ranges,
    observation_box,
    option_limits,
    option_value,
    parse_options,
    time_left,
)
from .kernels import BOOL_ROWS, FLOAT_ROWS
from .model import linear_model
from .rules import rule_params
from .world_batch import WorldBatch

__all__ = ["BallCatchVectorEnv"]

_STEP_KEYS = ("is_success", "distance", "cost", "constraint_violation", "constraint_violations",
              "collision", "out_of_bounds")


class BallCatchVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`BallCatchEnv` stepped as one batch.

    Same dynamics, rules, reward and info as the single env: both run the one
    definition in :mod:`.rules` and :mod:`.dynamics`, here in a loop that numba compiles
    (:mod:`.kernels`). ``reset(seed=s)`` seeds sub-env i with ``s + i``; with the same
    seeds and actions the outputs equal those of gymnasium's ``SyncVectorEnv`` over
    ``num_envs`` single envs exactly, in every autoreset mode.

    Parameters
    ----------
    num_envs : int
        Number of sub-environments.
    max_episode_steps : int, optional
        Truncation step count (``gym.make_vec`` passes the registration's); the
        episode also truncates at the config's ``episode_duration``.
    render_mode : {None, "rgb_array"}
        ``"rgb_array"``: ``render()`` returns a tuple of the sub-envs' frames (what
        gymnasium's vector ``RecordVideo`` takes).
    use_numba : bool, optional
        Run the compiled loops (default where numba is installed); ``False`` runs the
        same functions interpreted (identical results, far slower).
    autoreset_mode : AutoresetMode or str
        ``NEXT_STEP`` (default): the step after an episode ends resets that sub-env,
        ignores its action and returns reward 0. ``SAME_STEP``: the ending step resets
        at once and returns the new episode's first observation, with ``final_obs`` and
        ``final_info`` in info. ``DISABLED``: no autoreset; reset ended sub-envs with
        ``reset(options={"reset_mask": mask})``.
    **config
        Fields of :class:`BallCatchConfig`.

    Notes
    -----
    Reset options take the single env's keys; each value is a scalar or an array of
    shape (num_envs,). Info arrays come with gymnasium's ``_key`` masks.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None,
                 render_mode: str | None = None, use_numba: bool | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **config: Any) -> None:
        if not is_integer(num_envs) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, "
                             f"got {autoreset_mode!r}") from None
        if use_numba and not kernels.AVAILABLE:
            raise ValueError("use_numba=True needs numba: pip install numba")
        self.num_envs = n = int(num_envs)
        self.config = c = BallCatchConfig(**config)
        self.model = linear_model(c.nominal())  # the prior, never the true world
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        steps = c.max_episode_steps
        if max_episode_steps is not None:
            if (isinstance(max_episode_steps, (bool, np.bool_))
                    or not isinstance(max_episode_steps, (int, float, np.integer, np.floating))
                    or not math.isfinite(max_episode_steps) or max_episode_steps != int(max_episode_steps)):
                raise ValueError(f"max_episode_steps must be a finite whole number, "
                                 f"got {max_episode_steps!r}")
            if int(max_episode_steps) < 1:
                raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
            steps = min(steps, int(max_episode_steps))
        self.max_episode_steps = steps
        self.single_observation_space = observation_box(c, steps)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._obs_low = self.single_observation_space.low[:8].astype(np.float64)
        self._obs_high = self.single_observation_space.high[:8].astype(np.float64)
        self._limits = option_limits(c)
        self._ranges = config_ranges(c)
        compiled = kernels.AVAILABLE if use_numba is None else bool(use_numba)
        self._loops = kernels.loops(compiled)
        self._params = rule_params(c)
        self._rngs: list[np.random.Generator] | None = None
        self._x = np.zeros((n, 8))  # sub-env-major, as the batch loops read it
        self._x_next = np.zeros((n, 8))
        self._obs = np.zeros((n, 8), dtype=np.float32)
        self._ic = np.zeros((n, 4))
        self._steps = np.zeros(n, dtype=np.int64)
        self._violations = np.zeros(n, dtype=np.int64)
        self._prev_done = np.zeros(n, dtype=bool)
        self._reset_called = False
        self._ic_blocks = np.zeros((n, IC_BLOCK, 4))
        self._ic_pos = np.full(n, IC_BLOCK)
        self._renderers: list | None = None
        self._all = np.ones(n, dtype=bool)  # never written: the "every sub-env" mask
        self._all.setflags(write=False)
        self._no_pins = self._pinned(None)
        self._world = (WorldBatch(c, n, self._loops.compiled, self._obs_low, self._obs_high)
                       if c.world_active else None)

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        n = self.num_envs
        options = dict(options) if options is not None else None
        mask = self._reset_mask(options)
        seeds = self._seeds(seed)
        if self._rngs is None:
            self._rngs = [seeding.np_random(None)[0] for _ in range(n)]
        for i in np.flatnonzero(mask).tolist():
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
                self._ic_pos[i] = IC_BLOCK
        self._obs = self._obs.copy()  # the last returned observations stay the caller's
        info = self._start(mask, self._pinned(options))
        self._prev_done[mask] = False
        self._reset_called = True
        return self._observe(mask), info

    def _seeds(self, seed: Any) -> list[int | None]:
        """Per-sub-env seeds as gymnasium's vector envs take them: None, s (s + i) or a list."""
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (list, tuple)):
            if len(seed) != n:
                raise ValueError(f"a list of seeds must have num_envs={n} entries, got {len(seed)}")
            seeds = list(seed)
        else:
            seeds = [seed + i if isinstance(seed, (int, np.integer)) else seed for i in range(n)]
        for s in seeds:
            if s is not None and not is_integer(s):
                raise TypeError(f"seeds must be ints or None, got {s!r}")
        return [None if s is None else int(s) for s in seeds]

    def _reset_mask(self, options: dict[str, Any] | None) -> np.ndarray:
        if options is None or "reset_mask" not in options:
            return np.ones(self.num_envs, dtype=bool)
        mask = options.pop("reset_mask")
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
            raise TypeError("options['reset_mask'] must be a numpy bool array")
        if mask.shape != (self.num_envs,):
            raise ValueError(f"options['reset_mask'] must have shape ({self.num_envs},), "
                             f"got {mask.shape}")
        if not mask.any():
            raise ValueError("options['reset_mask'] must select at least one sub-env")
        return mask.copy()

    def _pinned(self, options: dict[str, Any] | None) -> tuple[np.ndarray, np.ndarray]:
        """Reset options as values (n, 4) and a mask (n, 4) in ``OPTION_KEYS`` order."""
        n = self.num_envs
        values, pin = np.zeros((n, 4)), np.zeros((n, 4), dtype=bool)
        for key, value in parse_options(options, self._limits).items():
            arr = np.asarray(value, dtype=object)
            if arr.ndim == 0:
                arr = np.full(n, value, dtype=object)
            if arr.shape != (n,):
                raise ValueError(f"reset option {key!r} must be a scalar or have shape ({n},), "
                                 f"got {arr.shape}")
            j = OPTION_KEYS.index(key)
            values[:, j] = [option_value(key, v, self._limits) for v in arr.tolist()]
            pin[:, j] = True
        return values, pin

    def _start(self, mask: np.ndarray, pinned: tuple[np.ndarray, np.ndarray]) -> dict[str, Any]:
        """Start the sub-envs in ``mask`` from their next uniforms (the one start-state path).

        Returns the reset info: the initial conditions with ``_key`` masks.
        """
        pos = self._ic_pos
        for i in np.flatnonzero(mask & (pos == IC_BLOCK)).tolist():
            self._ic_blocks[i] = self._rngs[i].random((IC_BLOCK, 4))
            pos[i] = 0
            if self._world is not None:
                self._world.refill(i, self._rngs[i])
        ic = np.zeros((self.num_envs, 4))
        self._loops.reset(mask, self._ic_blocks, pos, self._ranges, pinned[0], pinned[1],
                          self._x, self._obs, ic, self._steps, self._violations)
        info: dict[str, Any] = {}
        for j, key in enumerate(OPTION_KEYS):
            info[key], info["_" + key] = ic[:, j], mask.copy()
        if self._world is not None:
            self._world.reset(mask, pos, self._x, self._obs)
            info["world"], info["_world"] = self._world.true_arrays(mask), mask.copy()
        if self.render_mode is not None:
            self._ic[mask] = ic[mask]
            if self._renderers is not None:
                for i in np.flatnonzero(mask).tolist():
                    self._renderers[i].reset(self._x[i].tolist())
        return info

    def _observe(self, idx_mask: np.ndarray) -> np.ndarray:
        """The observations (the loops wrote them, noisy and late where the world says so),
        with the clock where ``observe_time`` asks for it."""
        if self.config.observe_time:  # the clock after the loops, the same in both paths
            clock = time_left(self._steps, self.max_episode_steps, self.config.dt)
            return np.concatenate((self._obs, clock[:, None]), axis=1)
        return self._obs

    # ------------------------------------------------------------------- step
    def _parse_actions(self, actions: Any) -> np.ndarray:
        if type(actions) is np.ndarray and actions.shape == (self.num_envs, 3) \
                and actions.flags.c_contiguous and (actions.dtype == np.float64 or (
                    actions.dtype == np.float32 and self._loops.compiled)):
            return actions  # compiled, float32 is read exactly as float64 (numpy scalars are not)
        try:
            a = np.ascontiguousarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be a numeric array of shape ({self.num_envs}, 3): "
                             f"{exc}") from None
        if a.shape != (self.num_envs, 3):
            raise ValueError(f"actions must have shape ({self.num_envs}, 3), got {a.shape}")
        return a

    def _physics(self, a: np.ndarray, live: np.ndarray) -> dict[str, np.ndarray]:
        """Step the live sub-envs into the spare state buffer; raise before any state changes.

        Sub-envs that are not live (NEXT_STEP's restarts) keep no state here: the
        caller restarts them.
        """
        n = self.num_envs
        fo, bo = np.zeros((len(FLOAT_ROWS), n)), np.zeros((len(BOOL_ROWS), n), dtype=bool)
        obs = np.empty((n, 8), dtype=np.float32)
        if self._world is None:
            bad = self._loops.step(self._params, self._x, a, live, self._steps, self._violations,
                                   self.max_episode_steps, self._x_next, obs, fo, bo)
        else:
            bad = self._world.step(self._params, self._x, a, live, self._steps, self._violations,
                                   self.max_episode_steps, self._x_next, obs, fo, bo)
        if bad >= 0:
            raise ValueError(f"actions must be finite; sub-env {bad} got {a[bad]}")
        self._x, self._x_next = self._x_next, self._x
        self._obs = obs
        o = dict(zip(FLOAT_ROWS, fo))  # fresh contiguous rows, handed out as they are
        o.update(zip(BOOL_ROWS, bo))
        o["constraint_violations"] = self._violations.copy()  # masked by live in info
        return o

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        if not self._reset_called:
            raise RuntimeError("call reset() before step()")
        a = self._parse_actions(actions)
        restarted = self._prev_done
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and restarted.any():
            raise RuntimeError(f"sub-envs {np.flatnonzero(restarted).tolist()} have ended; with "
                               "autoreset_mode DISABLED reset them first with "
                               "reset(options={'reset_mask': mask})")
        live = ~restarted if mode == AutoresetMode.NEXT_STEP else self._all
        o = self._physics(a, live)
        terminated, truncated = o["terminated"], o["truncated"]
        info: dict[str, Any] = {}
        for key in _STEP_KEYS:
            info[key], info["_" + key] = o[key], live.copy()
        info["contact_speed"], info["_contact_speed"] = o["contact_speed"], o["contact"]
        for key in ("catch_speed", "catch_time"):
            info[key], info["_" + key] = o[key], o["is_success"].copy()
        ended, observe = terminated | truncated, live
        if mode == AutoresetMode.NEXT_STEP and restarted.any():
            info.update(self._start(restarted, self._no_pins))
            observe = self._all
        elif mode == AutoresetMode.SAME_STEP and ended.any():
            restarted, observe = ended, ended
            info = self._same_step_reset(info, self._observe(live), ended)
            ended = np.zeros_like(ended)
        self._prev_done = ended
        if self._renderers is not None:
            for i in np.flatnonzero(live & ~restarted).tolist():
                self._renderers[i].append(self._x[i].tolist(), self._steps[i] * self.config.dt)
        return self._observe(observe), o["reward"], terminated, truncated, info

    def _same_step_reset(self, info: dict[str, Any], obs: np.ndarray,
                         ended: np.ndarray) -> dict[str, Any]:
        """SAME_STEP: move the ended sub-envs' step info to ``final_info``, then restart them."""
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(ended).tolist():
            final_obs[i] = obs[i].copy()
        final_info: dict[str, Any] = {}
        keys = [k for k in info if not k.startswith("_")]
        for key in keys:
            mask = info["_" + key]
            final_info[key], final_info["_" + key] = info[key].copy(), mask & ended
            info["_" + key] = mask & ~ended
        info.update(self._start(ended, self._no_pins))
        info.update({"final_obs": final_obs, "_final_obs": ended.copy(),
                     "final_info": final_info, "_final_info": ended.copy()})
        return info

    # ----------------------------------------------------------------- render
    def render(self) -> tuple[np.ndarray, ...] | None:
        """The sub-envs' frames, one (480, 480, 3) uint8 array each (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        if self._renderers is None:
            from .rendering import Renderer

            self._renderers = [Renderer(self.config) for _ in range(self.num_envs)]
            for i, r in enumerate(self._renderers):
                r.reset(self._x[i].tolist())
        return tuple(r.render(dict(zip(OPTION_KEYS, self._ic[i].tolist())),
                              self._steps[i] * self.config.dt)
                     for i, r in enumerate(self._renderers))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderers is not None:
            for r in self._renderers:
                r.close()
            self._renderers = None
