"""The world's per-sub-env arrays and their use by the envs (the single env is a batch of one).

:class:`WorldBatch` holds what :mod:`.world_plant` reads and writes for ``n`` sub-envs,
draws each sub-env's per-episode randomness from its own rng (with its block of initial
conditions, so one generator call serves ``IC_BLOCK`` episodes), and runs the loops of
:mod:`.world_kernels`. :class:`.env.BallCatchEnv` and :class:`.vector_env.BallCatchVectorEnv` both
use it, so a sub-env and a single env with the same seed see the same world.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .config import BallCatchConfig
from .rules import IC_BLOCK, RuleParams, contact_bound
from .world import ON_SUBSTEPS, ROW, WORLD_FIELDS, base_row, steps_of, substep, substep_grid
from .world_kernels import world_loops
from .world_plant import N_WS

__all__ = ["WorldParams", "world_params", "WorldBatch"]


class WorldParams(NamedTuple):
    """The world's scalar parameters, the same for every sub-env (what the loops receive)."""

    dt: float
    h: float  # the plant sub-step dt / substeps
    gravity: float
    radius: float
    contact_d2: float
    substeps: int
    lat: int  # the largest latency in sub-steps (the history's length - 1)
    delay: int  # the largest input delay in sub-steps
    lagged: bool  # some episode may have actuator_tau > 0
    filtered: bool  # lagged or delayed: the applied inputs differ from the command
    noisy: bool  # some channel may have noise
    gusty: bool  # some episode may have gust_std > 0
    obs_noise_std: float
    hover: float  # the thrust before the episode: min(g, f_max)


def _may_be_positive(config: BallCatchConfig, name: str) -> bool:
    high = config.randomize_ranges.get(name, (0.0, 0.0))[1]
    return getattr(config, name) > 0 or high > 0


def _most_steps(config: BallCatchConfig, name: str, h: float) -> int:
    """The largest value of ``name`` (latency or input delay) any episode has, in sub-steps."""
    if name in config.randomize_ranges:
        return substep_grid(name, *config.randomize_ranges[name], h)[1]
    return steps_of(name, getattr(config, name), h)


def world_params(config: BallCatchConfig) -> WorldParams:
    """The :class:`WorldParams` of ``config``."""
    c = config
    h = substep(c.dt, c.plant_substeps)
    lat, delay = _most_steps(c, "latency", h), _most_steps(c, "input_delay", h)
    lagged = _may_be_positive(c, "actuator_tau")
    noisy = c.obs_noise_std > 0 or any(_may_be_positive(c, k) for k in
                                       ("position_noise_std", "velocity_noise_std", "attitude_noise_std"))
    return WorldParams(dt=float(c.dt), h=h, gravity=float(c.gravity), radius=float(c.catch_radius),
                       contact_d2=contact_bound(float(c.catch_radius)), substeps=int(c.plant_substeps),
                       lat=lat, delay=delay, lagged=lagged, filtered=lagged or delay > 0, noisy=noisy,
                       gusty=_may_be_positive(c, "gust_std"), obs_noise_std=float(c.obs_noise_std),
                       hover=float(min(c.gravity, c.thrust_max)))


class WorldBatch:
    """The world's state for ``n`` sub-envs and the loops that step and restart them.

    Parameters
    ----------
    config : BallCatchConfig
        A config whose world is not ideal.
    n : int
        Number of sub-envs.
    compiled : bool
        Run :func:`.world_kernels.world_loops` compiled (else interpreted).
    obs_low, obs_high : ndarray (8,)
        The observation space's bounds (noisy observations are clipped to them).
    """

    def __init__(self, config: BallCatchConfig, n: int, compiled: bool,
                 obs_low: np.ndarray, obs_high: np.ndarray) -> None:
        self.params = w = world_params(config)
        self._loops = world_loops(compiled)
        self._block = IC_BLOCK
        self.ws = np.zeros((n, N_WS))
        self.rs = np.zeros((n, 4), dtype=np.int64)
        self.hist = np.zeros((n, w.lat + 1, 8))
        self.queue = np.zeros((n, w.delay + w.substeps + 1, 3))  # see world_kernels' rerun
        rnd = config.randomize
        self._base = base_row({k: getattr(config, k) for k in WORLD_FIELDS})
        self._ridx = np.array([ROW.index(name) for name, _, _ in rnd], dtype=np.int64)
        # Continuous entries: low and high (s); those on the sub-step grid: its counts and h.
        grid = [substep_grid(name, lo, hi, w.h) if name in ON_SUBSTEPS else (lo, hi)
                for name, lo, hi in rnd]
        self._rlo = np.array([float(g[0]) for g in grid], dtype=np.float64)
        self._rhi = np.array([float(g[1]) for g in grid], dtype=np.float64)
        self._rgrid = np.array([w.h if name in ON_SUBSTEPS else 0.0 for name, _, _ in rnd])
        self._wblocks = np.zeros((n, IC_BLOCK, max(1, len(rnd))))
        self._sblocks = np.zeros((n, IC_BLOCK, 4), dtype=np.int64)
        self._lo = np.asarray(obs_low, dtype=np.float64)
        self._hi = np.asarray(obs_high, dtype=np.float64)

    def refill(self, i: int, rng: np.random.Generator) -> None:
        """Draw sub-env i's next ``IC_BLOCK`` episodes of world randomness from ``rng``.

        Called right after that sub-env's block of initial conditions is drawn: the
        randomized fields' uniforms (if any), then the noise generators' seeds.
        """
        if self._ridx.size:
            self._wblocks[i] = rng.random((self._block, self._ridx.size))
        self._sblocks[i] = rng.integers(1, 2**32, size=(self._block, 4), dtype=np.int64)

    def reset(self, done: np.ndarray, pos: np.ndarray, x: np.ndarray, obs: np.ndarray) -> None:
        """Start the world of the sub-envs ``done`` (after :func:`.kernels.reset_batch`)."""
        self._loops.reset(self.params, done, pos, x, obs, self.ws, self.rs, self.hist, self.queue,
                                self._base, self._wblocks, self._sblocks, self._ridx, self._rlo,
                                self._rhi, self._rgrid, self._lo, self._hi)

    def step(self, p: RuleParams, x: np.ndarray, a: np.ndarray, live: np.ndarray, steps: np.ndarray,
             violations: np.ndarray, max_steps: int, x_new: np.ndarray, obs: np.ndarray,
             fo: np.ndarray, bo: np.ndarray) -> int:
        """:func:`.kernels.world_step_batch` on these arrays; returns its bad index or -1."""
        return self._loops.step(p, self.params, x, a, live, steps, violations, max_steps, x_new,
                                      obs, fo, bo, self.ws, self.rs, self.hist, self.queue, self._lo,
                                      self._hi)

    def true_values(self, i: int) -> dict[str, Any]:
        """Sub-env i's true world parameters this episode (``info["world"]`` of a single env).

        Floats, and ``wind`` a (3,) array (so that gymnasium's vector envs stack it to (n, 3)).
        """
        row = dict(zip(ROW, self.ws[i, :len(ROW)].tolist()))
        out: dict[str, Any] = {k: row[k] for k in ROW if not k.startswith("wind")}
        out["wind"] = np.array([row["wind_x"], row["wind_y"], row["wind_z"]])
        return out

    def true_arrays(self, mask: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`true_values` of every sub-env as arrays with gymnasium's ``_key`` masks."""
        cols = self.ws[:, :len(ROW)].T.copy()  # one pass over the rows; each column contiguous
        out: dict[str, np.ndarray] = {}
        for j, k in enumerate(ROW):
            if not k.startswith("wind"):
                out[k], out["_" + k] = cols[j], mask.copy()
        w0 = ROW.index("wind_x")
        out["wind"], out["_wind"] = cols[w0:w0 + 3].T, mask.copy()
        return out
