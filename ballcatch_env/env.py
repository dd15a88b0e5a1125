"""The ``BallCatch-v0`` environment: a quadrotor catching a vertically thrown ball."""

from __future__ import annotations

import logging
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import kernels
from .config import BallCatchConfig
from .dynamics import transition
from .model import LinearModel, linear_model
from .rules import IC_BLOCK, VIOLATION_TOL, draw_initial, initial_state, rule_params
from .world_batch import WorldBatch

__all__ = ["BallCatchEnv", "OPTION_KEYS", "IC_BLOCK", "VIOLATION_TOL", "observation_bound", "observation_box",
           "observation_limit", "time_left", "parse_action", "parse_options", "option_limits",
           "config_ranges"]

logger = logging.getLogger(__name__)

OPTION_KEYS = ("p_z0", "p_x0", "v_bz", "p_y0")


#: Noise allowance of :func:`observation_limit` in standard deviations of ``obs_noise_std``
#: (a Gaussian draw beyond 12 of them has a probability of about 4e-33).
NOISE_SIGMAS = 12.0


def observation_limit(config: BallCatchConfig) -> float:
    """Largest |x_i| an env of ``config`` observes: the largest :func:`observation_bound` as
    the float32 the observation is (rounding is monotonic, so no float32 observation of a
    value within the bound exceeds it), plus ``NOISE_SIGMAS`` times ``obs_noise_std``.
    Controllers accept observations up to it."""
    bound = float(observation_bound(config).astype(np.float32).max())
    return bound + NOISE_SIGMAS * float(config.obs_noise_std)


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


def observation_box(config: BallCatchConfig, episode_steps: int) -> spaces.Box:
    """The observation space of one env: the 8 states within :func:`observation_bound`, and
    with ``observe_time`` the time left, in [0, ``episode_steps * dt``] s, as a 9th entry."""
    high = observation_bound(config)
    low = -high
    if config.observe_time:
        low = np.append(low, 0.0)
        high = np.append(high, episode_steps * config.dt)
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


def time_left(steps: Any, episode_steps: int, dt: float) -> Any:
    """Time left in the episode (s) after ``steps`` control steps of ``episode_steps``: the clock
    entry of an ``observe_time`` observation (float32, as the observation holds it)."""
    return np.float32((episode_steps - np.asarray(steps)) * dt)


def parse_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Validate an action array: right shape, finite. Returns float64, not yet clipped."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"action must be a numeric array of shape {shape}: {exc}") from None
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action must be finite, got {action!r}")
    return a


def option_value(key: str, value: Any, limits: dict[str, float]) -> float:
    """One reset option as a finite float inside the failure bound, or a clear error."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"reset option {key!r} must be a real number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:
        raise ValueError(f"reset option {key!r} is too large for a float: {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"reset option {key!r} must be finite, got {value}")
    if abs(value) > limits[key]:
        raise ValueError(f"reset option {key!r}={value} lies outside the failure bound "
                         f"+-{limits[key]}")
    return value


def parse_options(options: dict[str, Any] | None, limits: dict[str, float],
                  allowed: tuple[str, ...] = OPTION_KEYS) -> dict[str, Any]:
    """Validate reset options: a dict of known keys (values are checked by :func:`option_value`)."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options must be a dict, got {type(options).__name__}")
    unknown = set(options) - set(allowed)
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: {allowed}")
    return {k: v for k, v in options.items() if k in OPTION_KEYS}


def option_limits(config: BallCatchConfig) -> dict[str, float]:
    """The failure bound on each reset option (|p_*0| <= position_limit, |v_bz| <= velocity_limit)."""
    c = config
    return {"p_z0": c.position_limit, "p_x0": c.position_limit, "p_y0": c.position_limit,
            "v_bz": c.velocity_limit}


def config_ranges(config: BallCatchConfig) -> np.ndarray:
    """The sampling ranges (4, 2) in ``OPTION_KEYS`` order, as :func:`.rules.draw_initial` takes them."""
    c = config
    return np.array([c.p_z0_range, c.p_x0_range, c.v_bz_range, c.p_y0_range], dtype=np.float64)


class BallCatchEnv(gym.Env):
    r"""A quadrotor catches a ball thrown straight up, in the relative frame of the paper.

    ## Description
    The state is the quadrotor's position and velocity relative to the ball,
    p = p_quad - p_ball and v = v_quad - v_ball, plus pitch and roll. Gravity acts on
    both bodies and cancels, so x = 0, u = 0 is the quadrotor falling with the ball,
    thrust off. The quadrotor must bring |p| below the catch radius (0.1 m).

    ## Observation Space
    ``Box(-high, high, (8,), float32)``, physical units; equal to the true state in the
    ideal world (model-based controllers read x from it); noisy and late in another world
    (see World). ``high`` is the failure bound plus one step of motion
    (``observation_bound``); a noisy observation is clipped to it.
    With ``observe_time=True``: ``(9,)``, the 9th entry the time left in the episode,
    ``(max_episode_steps - steps) * dt`` s, in [0, ``max_episode_steps * dt``] (never noisy);
    the model-based controllers read the first 8 entries.

    | Num | Observation | Unit |
    |-----|-------------|------|
    | 0-2 | relative position px, py, pz | m |
    | 3-5 | relative velocity vx, vy, vz | m/s |
    | 6   | pitch theta | rad |
    | 7   | roll phi | rad |
    | 8   | time left (only with ``observe_time``) | s |

    ## Action Space
    ``Box(-1, 1, (3,), float32)``, mapped affinely to [u_min, u_max] by
    ``env.unwrapped.model.to_physical``. Actions outside the box are clipped; NaN,
    inf or a wrong shape raise ValueError.

    | Num | Action | Physical range |
    |-----|--------|----------------|
    | 0   | mass-normalized thrust f | [0, f_max] m/s^2 (``"paper"``: [-2 f_max, f_max]) |
    | 1   | pitch rate w_theta | [-w_max, w_max] rad/s |
    | 2   | roll rate w_phi | [-w_max, w_max] rad/s |

    ## Dynamics
    ``dynamics="linear"`` (default): x+ = A x + B u, the paper's eq. 7 with step dt.
    ``dynamics="nonlinear"``: relative acceleration f R(theta, phi) e3, RK4 at
    ``plant_dt``, inputs held over dt (compiled with numba where it is installed).

    ## World
    ``world="ideal"`` (default) is the paper's world. The fields ``world`` ("mocap",
    "onboard"), ``position_noise_std``, ``velocity_noise_std``, ``attitude_noise_std``,
    ``latency``, ``ball_drag``, ``thrust_gain``, ``actuator_tau``, ``input_delay``,
    ``quad_drag``, ``wind``, ``gust_std``, ``gust_tau`` and ``randomize`` add sensing noise
    and latency, air drag, actuator errors and wind to both plants (docs/world.md).
    ``randomize`` draws any of the numeric ones per episode (the wind per component,
    ``wind_x``, ``wind_y``, ``wind_z``; latency and input delay among the multiples of the
    plant sub-step within their range). The ball's absolute velocity is then hidden state;
    ``model`` stays the ideal world's.

    ## Reward
    Per step, with x the state after the step:

    | term | when |
    |------|------|
    | ``-dt * (abs(p) + velocity_cost * abs(v))`` | every step |
    | ``+ catch_bonus`` | a catch (success) |
    | ``- failure_penalty`` | a failure: failure bound, collision, or eq. 15 under ``"terminate"`` |
    | ``- constraint_penalty * cost`` | every step under ``constraint_mode="penalize"`` |

    ## Constraints (eq. 15) and ``info["cost"]``
    The paper's state constraints |vx|, |vy| <= v_max, |theta|, |phi| <= tilt_max.
    ``info["cost"]`` is the step's largest normalized excess, max of
    (|value| - bound) / bound over the four, where the new state breaks them by more
    than 1e-6, else 0 (Safety-Gymnasium's per-step ``cost``).

    | ``constraint_mode`` | a step that breaks eq. 15 | convention |
    |------|------|------|
    | ``"count"`` (default) | counted in info, nothing else | the paper's env |
    | ``"terminate"`` | ends the episode as a failure | safe-control-gym ``done_on_violation`` |
    | ``"penalize"`` | reward minus ``constraint_penalty * cost`` | safe-control-gym constraint penalty |

    ## Starting State
    The quadrotor starts at rest and level, the ball moving up at v_bz:
    x0 = [p_x0, p_y0, p_z0, 0, 0, -v_bz, 0, 0] (``rules.initial_state``), each drawn
    uniformly from the config's range, or pinned with
    ``reset(options={"p_z0": .., "p_x0": .., "v_bz": .., "p_y0": ..})``. Pinned values
    may lie outside the sampling ranges (not outside the failure bound). The uniforms
    come from ``np_random`` in blocks of ``IC_BLOCK`` episodes (same seed, same initial
    conditions; the vector env reproduces them).

    ## Episode End

    | end | when | info |
    |-----|------|------|
    | terminated, success | within ``catch_radius`` in the step, at <= ``catch_speed_max`` | ``is_success`` |
    | terminated, failure | a contact faster than ``catch_speed_max`` | ``collision`` |
    | terminated, failure | the new state lies beyond the failure bound | ``out_of_bounds`` |
    | terminated, failure | the step breaks eq. 15, under ``"terminate"`` | ``constraint_violation`` |
    | truncated | ``episode_duration`` is reached (1.5 s = 30 steps by default) | |

    The catch test is the closest approach within the step (each plant sub-step for the
    nonlinear plant), so a fly-through between samples counts; ``catch_speed_max`` None
    means any speed. The failure bound: |p_i| > position_limit, |v_i| > velocity_limit or
    |theta|, |phi| > angle_limit after a step that did not catch. Truncation comes from
    the registration's ``max_episode_steps`` and from the env itself.

    ## Info
    Every step: ``is_success`` (bool), ``distance`` (closest approach within the step,
    m), ``cost`` (see above), ``constraint_violation`` (the new state breaks eq. 15 by
    more than 1e-6), ``constraint_violations`` (count of such steps so far),
    ``collision`` (a contact too fast to count), ``out_of_bounds`` (failure bound
    crossed). On any contact ``contact_speed`` (m/s); on a catch also ``catch_speed``
    (m/s) and ``catch_time`` (s since reset). Reset info holds the initial condition
    ``p_z0, p_x0, v_bz, p_y0``, and outside the ideal world ``world``: the episode's true
    world parameters (``randomize`` draws included).

    ## Arguments
    Every field of :class:`BallCatchConfig` is a keyword argument, e.g.
    ``gym.make("BallCatch-v0", dt=0.02, dynamics="nonlinear", constraint_mode="terminate")``;
    plus ``render_mode`` (``"rgb_array"`` or ``"human"``). The registration's
    ``max_episode_steps=30`` is 1.5 s at the default dt; with another ``dt`` or
    ``episode_duration`` pass the matching ``max_episode_steps=round(episode_duration / dt)``
    to ``gym.make`` (the env itself always truncates at ``episode_duration``).

    ## Rendering
    ``render_mode="rgb_array"``: a 480x480 3D view (headless) of the quadrotor (two arms
    tilted by theta and phi, a rotor circle at each end), the ball with the catch radius
    drawn to scale around it, and both trails (:mod:`ballcatch_env.rendering`).
    ``"human"``: the same frames in a window where there is a display, a log line where
    there is none.

    ## Limits
    Refused with a ValueError naming the field: more than 1000 plant sub-steps per
    ``dt``, more than 1e6 steps per episode, ``thrust_max`` or failure bounds beyond 1e6.
    Observations are float32; actions outside the box are clipped; NaN, inf or a wrong
    shape raise ValueError.

    ## Version History
    * v0: the only version (what changed within it: ``CHANGELOG.md``).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        self.config = BallCatchConfig(**config)
        self.model: LinearModel = linear_model(self.config.nominal())  # the prior, never the true world
        self.render_mode = render_mode
        self.observation_space = observation_box(self.config, self.config.max_episode_steps)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self._obs_low = self.observation_space.low[:8].astype(np.float64)
        self._obs_high = self.observation_space.high[:8].astype(np.float64)
        self._limits = option_limits(self.config)
        self._ranges = config_ranges(self.config)
        self._params = rule_params(self.config)
        if kernels.AVAILABLE:
            # The compiled transition takes the parameters as a structured record.
            self._step_params = kernels.params_record(self._params)
            self._transition = kernels.loops(True).transition
        else:
            self._step_params, self._transition = self._params, transition
        self._x: list[float] | None = None
        self._steps = 0
        self._violations = 0
        self._initial: dict[str, float] = {}
        self._renderer = None
        self._ic_block: np.ndarray | None = None
        self._ic_pos = IC_BLOCK
        self._world: WorldBatch | None = None
        if self.config.world_active:  # the world's plant: the vector env's loops over one sub-env
            self._world = WorldBatch(self.config, 1, kernels.AVAILABLE, self._obs_low,
                                     self._obs_high)
            self._wx, self._wx_next = np.zeros((1, 8)), np.zeros((1, 8))
            self._wa, self._wobs = np.zeros((1, 3)), np.zeros((1, 8), dtype=np.float32)
            self._wcount = np.zeros((2, 1), dtype=np.int64)  # steps, violations
            self._wlive = np.ones(1, dtype=bool)

    # ------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        pinned = {k: option_value(k, v, self._limits)
                  for k, v in parse_options(options, self._limits).items()}
        if seed is not None or self._ic_block is None:
            self._ic_block, self._ic_pos = None, IC_BLOCK
        if self._ic_pos == IC_BLOCK:
            self._ic_block, self._ic_pos = self.np_random.random((IC_BLOCK, 4)), 0
            if self._world is not None:
                self._world.refill(0, self.np_random)
        drawn = draw_initial(self._ranges, *self._ic_block[self._ic_pos].tolist())
        self._ic_pos += 1
        ic = dict(zip(OPTION_KEYS, (float(v) for v in drawn)))
        ic.update(pinned)
        self._x = list(initial_state(ic["p_z0"], ic["p_x0"], ic["v_bz"], ic["p_y0"]))
        self._steps = 0
        self._violations = 0
        self._initial = ic
        if self._renderer is not None:
            self._renderer.reset(self._x)
        if self._world is None:
            return self._observe(), dict(ic)
        self._wx[0] = self._x
        self._world.reset(self._wlive, np.array([self._ic_pos]), self._wx, self._wobs)
        return self._with_clock(self._wobs[0].copy()), {**ic, "world": self._world.true_values(0)}

    def _observe(self) -> np.ndarray:
        return self._with_clock(np.array(self._x, dtype=np.float32))

    def _with_clock(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` with the time left appended where ``observe_time`` asks for it."""
        c = self.config
        if c.observe_time:
            return np.append(obs, time_left(self._steps, c.max_episode_steps, c.dt))
        return obs

    def _world_step(self, a0: float, a1: float, a2: float) -> tuple:
        """The world's step: the vector env's loop on this env's one row; transition's outputs.

        The contact's time in the step (r[10]) is 0: ``_catch_time`` holds the catch time.
        """
        self._wa[0] = (a0, a1, a2)
        self._wcount[:, 0] = (self._steps, self._violations)
        fo, bo = np.zeros((len(kernels.FLOAT_ROWS), 1)), np.zeros((len(kernels.BOOL_ROWS), 1), dtype=bool)
        self._world.step(self._params, self._wx, self._wa, self._wlive, self._wcount[0], self._wcount[1],
                         self.config.max_episode_steps, self._wx_next, self._wobs, fo, bo)
        self._wx, self._wx_next = self._wx_next, self._wx
        self._catch_time = float(fo[1, 0])  # steps * dt + the contact's time in the step
        return (*self._wx[0].tolist(), fo[0, 0], bo[0, 0], 0.0, fo[2, 0], bo[1, 0], bo[2, 0],
                bo[3, 0], fo[4, 0], bo[4, 0], bo[5, 0] and not bo[1, 0], fo[5, 0])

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
        if self._world is None:
            r = self._transition(self._step_params, *self._x, a0, a1, a2)
        else:
            r = self._world_step(a0, a1, a2)
        (dist, contact, t_contact, speed, success, collision, violation, cost, out, failed,
         reward) = r[8:]
        t_prev = self._steps * self._params.dt
        self._x = list(r[:8])
        self._steps += 1
        self._violations += bool(violation)
        info = {"is_success": bool(success), "distance": float(dist), "cost": float(cost),
                "constraint_violation": bool(violation),
                "constraint_violations": self._violations, "collision": bool(collision),
                "out_of_bounds": bool(out)}
        if contact:
            info["contact_speed"] = float(speed)
            if success:
                info["catch_speed"] = float(speed)
                info["catch_time"] = (t_prev + float(t_contact) if self._world is None
                                      else self._catch_time)
        if self._renderer is not None:
            self._renderer.append(self._x, self._steps * self._params.dt)
            if self.render_mode == "human":
                self.render()
        truncated = self._steps >= self.config.max_episode_steps
        obs = self._observe() if self._world is None else self._with_clock(self._wobs[0].copy())
        return obs, float(reward), bool(success or failed), truncated, info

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
        self._ic_block = None
        self._ic_pos = IC_BLOCK
