"""Configuration of the quadrotor-ball system: one frozen, validated dataclass.

Every physical parameter of the project lives here, with its unit. The env, the
controllers' model and the benchmarks all read it, so a value changed here changes
everywhere at once.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from .checks import is_real
from .options import ConstraintMode, ConstraintPreset, Dynamics
from .world import WORLD_FIELDS, WORLD_NAMES, resolve_world, world_active

__all__ = ["BallCatchConfig", "CONSTRAINT_PRESETS", "CONSTRAINT_MODES", "DYNAMICS", "WORLD_NAMES"]

CONSTRAINT_PRESETS = ConstraintPreset.values()
DYNAMICS = Dynamics.values()
CONSTRAINT_MODES = ConstraintMode.values()
#: Documented limits: beyond them a config is refused (the work per step or episode, or
#: float32 observations, would blow up).
MAX_EPISODE_STEPS = 1_000_000
MAX_PLANT_SUBSTEPS = 1000
MAX_MAGNITUDE = 1e6
_RANGE_FIELDS = ("p_z0_range", "p_x0_range", "p_y0_range", "v_bz_range")
_FLAGS = ("observe_time",)
_CHOICES = {"constraints": ConstraintPreset, "dynamics": Dynamics, "constraint_mode": ConstraintMode}


@dataclass(frozen=True)
class BallCatchConfig:
    """Parameters of the relative quadrotor-ball system and of the episode.

    All fields are keyword arguments of ``gym.make("BallCatch-v0", ...)``.

    Parameters
    ----------
    dt : float
        Control step in s (the MPC's discretization step; paper eq. 7 with units).
    gravity : float
        Gravitational acceleration g in m/s^2 (enters the hover linearization g*theta).
    thrust_max : float
        Upper bound f_max of the mass-normalized thrust f, in m/s^2.
    body_rate_max : float
        Bound on |w_theta| and |w_phi| in rad/s (eq. 16b-c).
    tilt_max : float
        Bound on |theta| and |phi| in rad (eq. 15c-d), a state constraint.
    v_max : float
        Bound on the relative horizontal speeds |v_x|, |v_y| in m/s (eq. 15a-b).
    constraints : {"physical", "paper"}
        ``"physical"``: 0 <= f <= f_max (rotors cannot pull). ``"paper"``: eq. 16a as
        literally as a finite actuator box allows: -2 f_max <= f <= f_max. Eq. 16a
        bounds f from above only; the lower bound is finite for the box but far below
        anything the LQR asks for near the target, and not -f_max, which would make the
        set symmetric in a way the one-sided eq. 16a is not.
    dynamics : {"linear", "nonlinear"}
        Plant of the env. ``"linear"``: the paper's Euler model x+ = A x + B u (eq. 7).
        ``"nonlinear"``: relative acceleration f * R(theta, phi) e3 (eq. 3, yaw 0),
        angles integrating the rates, RK4 at ``plant_dt``, inputs held over ``dt``.
        The controllers' model is the linear one either way.
    plant_dt : float
        RK4 sub-step of the nonlinear plant in s; ``dt`` is split into
        ``ceil(dt / plant_dt)`` equal sub-steps (at most ``MAX_PLANT_SUBSTEPS`` = 1000).
    catch_radius : float
        The ball counts as caught when the relative distance falls to this (m).
    episode_duration : float
        Episode length in s; the episode truncates after ``round(duration / dt)`` steps
        (at most ``MAX_EPISODE_STEPS`` = 1e6). ``thrust_max``, ``position_limit`` and
        ``velocity_limit`` are at most ``MAX_MAGNITUDE`` = 1e6.
    p_z0_range, p_x0_range, p_y0_range : tuple of float
        (low, high) in m from which the initial relative position is drawn uniformly.
    v_bz_range : tuple of float
        (low, high) in m/s for the ball's absolute initial vertical speed (up positive).
    obs_noise_std : float
        Standard deviation of additive Gaussian observation noise on every channel
        (physical units): the all-channel shorthand. A channel with its own std below
        gets sqrt(obs_noise_std^2 + std^2).
    position_limit : float
        Failure bound: |p_i| > position_limit (m) terminates the episode.
    velocity_limit : float
        Failure bound: |v_i| > velocity_limit (m/s) terminates the episode.
    angle_limit : float
        Failure bound: |theta| or |phi| > angle_limit (rad) terminates the episode.
    catch_bonus : float
        Reward added on a catch.
    failure_penalty : float
        Reward subtracted when the failure bound terminates the episode.
    velocity_cost : float
        Weight of the relative speed in the per-step cost (s); see the env's reward.
    constraint_mode : {"count", "terminate", "penalize"}
        What the env does with a step that breaks the paper's state constraints (eq. 15):
        ``"count"`` only counts it in info; ``"terminate"`` ends the episode as a failure
        (minus ``failure_penalty``; safe-control-gym's ``done_on_violation``);
        ``"penalize"`` subtracts ``constraint_penalty`` times the step's cost
        (``info["cost"]``, the largest normalized excess) from the reward.
    constraint_penalty : float
        Weight of the step's eq. 15 cost in the reward under ``"penalize"``.
    catch_speed_max : float or None
        A contact counts as a catch only at a relative speed |v| <= this (m/s); a faster
        contact is a collision: not a success, the episode ends as a failure. None (the
        paper): any speed.
    world : {"ideal", "mocap", "onboard"}
        Named world preset (:data:`.world.WORLD_PRESETS`, sources in docs/world.md); the
        fields below left at None take the preset's value, those given override it.
        ``"ideal"`` (default) is the paper's world: every field below off.
    position_noise_std, velocity_noise_std, attitude_noise_std : float
        Std of independent Gaussian noise on the observed px, py, pz (m), vx, vy, vz
        (m/s) and theta, phi (rad).
    latency : float
        The observation is the state this many s old (exact at the nonlinear plant's
        sub-steps, linear interpolation within the linear plant's Euler step); a multiple
        of the plant sub-step dt / plant_substeps.
    ball_drag : float
        Quadratic drag k (1/m) on the ball: a_ball = -g e3 - k |v_b - w| (v_b - w), w the
        air velocity. The env then carries the ball's absolute velocity as hidden state.
    thrust_gain : float
        True thrust = thrust_gain x the (lagged, delayed) commanded thrust.
    actuator_tau : float
        Time constant (s) of a first-order lag of thrust and body rates behind the
        command, sampled at the plant sub-step; 0: none.
    input_delay : float
        The command acts this many s after it is sent (a multiple of the plant sub-step).
    quad_drag : float
        Linear drag (1/s) on the quadrotor relative to the air: a = -quad_drag (v_q - w).
    wind : tuple of 3 float
        Mean air velocity (m/s).
    gust_std, gust_tau : float
        Stationary std (m/s) and correlation time (s) of an Ornstein-Uhlenbeck gust added
        to the wind per axis, updated per control step, acting through both drags.
    randomize : mapping
        Field -> (low, high), drawn uniformly per episode from the env's seeded rng
        (:data:`.world.RANDOMIZABLE` fields: the numeric ones, the wind per component
        ``wind_x``, ``wind_y``, ``wind_z``; ``latency`` and ``input_delay`` uniformly among
        the multiples of the plant sub-step within the range); ``info["world"]`` on reset
        reports the episode's true values. Stored as a sorted tuple of (field, low, high).
    observe_time : bool
        Append the time left in the episode (s) to the observation, which then has 9
        entries (the 8 states, then the clock; bounds [0, episode length]). The episode
        truncates at a fixed step, so the best action depends on the time left: without it
        the problem is not Markov for a policy (Pardo et al. 2018).
    """

    dt: float = 0.05
    gravity: float = 9.81
    thrust_max: float = 30.0
    body_rate_max: float = 3.0
    tilt_max: float = math.pi / 6
    v_max: float = 6.0
    constraints: str = "physical"
    dynamics: str = "linear"
    plant_dt: float = 0.01
    catch_radius: float = 0.1
    episode_duration: float = 1.5
    p_z0_range: tuple[float, float] = (-2.0, 2.0)
    p_x0_range: tuple[float, float] = (-2.0, 2.0)
    p_y0_range: tuple[float, float] = (-0.5, 0.5)
    v_bz_range: tuple[float, float] = (-2.0, 6.0)
    obs_noise_std: float = 0.0
    position_limit: float = 20.0
    velocity_limit: float = 40.0
    angle_limit: float = math.pi / 2
    catch_bonus: float = 10.0
    failure_penalty: float = 10.0
    velocity_cost: float = 0.1
    constraint_mode: str = "count"
    constraint_penalty: float = 1.0
    catch_speed_max: float | None = None
    world: str = "ideal"
    position_noise_std: float | None = None
    velocity_noise_std: float | None = None
    attitude_noise_std: float | None = None
    latency: float | None = None
    ball_drag: float | None = None
    thrust_gain: float | None = None
    actuator_tau: float | None = None
    input_delay: float | None = None
    quad_drag: float | None = None
    wind: tuple[float, float, float] | None = None
    gust_std: float | None = None
    gust_tau: float | None = None
    randomize: Any = None
    observe_time: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in WORLD_FIELDS or f.name == "world":
                continue
            if f.name in _RANGE_FIELDS:
                self._check_range(f.name, value)
            elif f.name in _CHOICES:
                allowed = _CHOICES[f.name].values()
                if not isinstance(value, str):
                    raise TypeError(f"{f.name} must be a str, one of {allowed}, got {type(value).__name__} "
                                    f"{value!r}")
                _CHOICES[f.name].parse(value, f.name)
            elif f.name in _FLAGS:
                if not isinstance(value, bool):
                    raise TypeError(f"{f.name} must be a bool, got {type(value).__name__}")
            elif not (f.name == "catch_speed_max" and value is None):
                self._check_number(f.name, value)
        positive = ("dt", "gravity", "thrust_max", "body_rate_max", "tilt_max", "v_max",
                    "plant_dt", "catch_radius", "episode_duration", "position_limit",
                    "velocity_limit", "angle_limit")
        if self.catch_speed_max is not None:
            positive += ("catch_speed_max",)
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("obs_noise_std", "catch_bonus", "failure_penalty", "velocity_cost",
                     "constraint_penalty"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.tilt_max >= self.angle_limit:
            raise ValueError(
                f"tilt_max ({self.tilt_max}) must be below angle_limit ({self.angle_limit})"
            )
        steps = self.episode_duration / self.dt
        if not steps <= MAX_EPISODE_STEPS:
            raise ValueError(f"episode_duration / dt = {steps:.3g} steps; at most {MAX_EPISODE_STEPS}")
        if self.max_episode_steps < 1:
            raise ValueError(
                f"episode_duration ({self.episode_duration}) must cover at least one dt ({self.dt})"
            )
        if not self.dt / self.plant_dt <= MAX_PLANT_SUBSTEPS:
            raise ValueError(f"plant_dt ({self.plant_dt}) gives {self.dt / self.plant_dt:.3g} RK4 "
                             f"sub-steps per dt ({self.dt}); at most {MAX_PLANT_SUBSTEPS}")
        for name in ("thrust_max", "position_limit", "velocity_limit"):
            if getattr(self, name) > MAX_MAGNITUDE:
                raise ValueError(f"{name} ({getattr(self, name)}) is beyond {MAX_MAGNITUDE:g}: the "
                                 "observations would overflow float32")
        if self.tilt_max >= math.pi / 2:
            raise ValueError(f"tilt_max must be below pi/2, got {self.tilt_max}")
        for name, limit in (("p_z0_range", self.position_limit),
                            ("p_x0_range", self.position_limit),
                            ("p_y0_range", self.position_limit),
                            ("v_bz_range", self.velocity_limit)):
            if max(abs(v) for v in getattr(self, name)) > limit:
                raise ValueError(f"{name} {getattr(self, name)} reaches past the failure bound {limit}")
        world = resolve_world(self.world, {k: getattr(self, k) for k in WORLD_FIELDS}, self.dt,
                              self.plant_substeps)
        for name, value in world.items():
            object.__setattr__(self, name, value)

    @property
    def world_active(self) -> bool:
        """Whether the world differs from the ideal one (then the env runs the world's plant)."""
        return world_active({k: getattr(self, k) for k in WORLD_FIELDS}, self.obs_noise_std)

    @property
    def randomize_ranges(self) -> dict[str, tuple[float, float]]:
        """``randomize`` as a dict field -> (low, high)."""
        return {name: (low, high) for name, low, high in self.randomize}

    def nominal(self) -> BallCatchConfig:
        """This config in the ideal world: what a controller designer's model is built from."""
        return self.replace(world="ideal", obs_noise_std=0.0, **{k: None for k in WORLD_FIELDS})

    @staticmethod
    def _check_number(name: str, value: Any) -> None:
        if not is_real(value, numpy_scalars=False):
            raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")

    def _check_range(self, name: str, value: Any) -> None:
        if not isinstance(value, (tuple, list)) or len(value) != 2:
            raise TypeError(f"{name} must be a (low, high) pair, got {value!r}")
        for v in value:
            self._check_number(name, v)
        if value[0] > value[1]:
            raise ValueError(f"{name} must have low <= high, got {tuple(value)}")
        # Normalize lists to tuples so the frozen config stays hashable.
        object.__setattr__(self, name, (float(value[0]), float(value[1])))

    @property
    def thrust_min(self) -> float:
        """Lower thrust bound implied by the ``constraints`` preset (m/s^2)."""
        return 0.0 if self.constraints == "physical" else -2.0 * self.thrust_max

    @property
    def max_episode_steps(self) -> int:
        """Number of control steps in an episode."""
        return int(round(self.episode_duration / self.dt))

    @property
    def plant_substeps(self) -> int:
        """Number of RK4 sub-steps of the nonlinear plant per control step."""
        return max(1, math.ceil(self.dt / self.plant_dt - 1e-9))

    def replace(self, **changes: Any) -> BallCatchConfig:
        """Return a copy with some fields changed (validated again).

        A new ``world`` preset gives its values to every world field not in ``changes``.
        """
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise TypeError(f"unknown BallCatchConfig field(s): {sorted(unknown)}")
        current = asdict(self)
        if "world" in changes:
            current.update(dict.fromkeys(WORLD_FIELDS))
        return BallCatchConfig(**{**current, **changes})

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the fields (JSON-serializable)."""
        return asdict(self)
