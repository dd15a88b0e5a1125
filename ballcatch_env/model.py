"""The paper's discrete linear model (eq. 7-10) with its bounds and action mapping.

This is what every controller plans with, whatever plant the env runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import BallCatchConfig

__all__ = ["LinearModel", "linear_model", "STATE_NAMES", "INPUT_NAMES"]

STATE_NAMES = ("px", "py", "pz", "vx", "vy", "vz", "theta", "phi")
INPUT_NAMES = ("f", "w_theta", "w_phi")
N_STATES = 8
N_INPUTS = 3


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class LinearModel:
    """Discrete-time model x+ = A x + B u of the relative quadrotor-ball state.

    Attributes
    ----------
    A : ndarray, shape (8, 8)
    B : ndarray, shape (8, 3)
    dt : float
        Sampling time in s.
    u_min, u_max : ndarray, shape (3,)
        Input box [f, w_theta, w_phi] in physical units (m/s^2, rad/s).
    x_min, x_max : ndarray, shape (8,)
        State constraints (eq. 15); +-inf where a state is unconstrained.
    constraints : str
        The constraint preset the bounds come from ("physical" or "paper").
    gravity : float
        g in m/s^2, as in the config the model was built from.
    config : BallCatchConfig or None
        The config the model was built from (``linear_model`` sets it): the plant
        (``config.dynamics``), the catch radius, the episode length, the failure bounds.
        Controllers read these here, never from the env.
    action_offset, action_scale : ndarray, shape (3,)
        The action map u = action_offset + action_scale * a (see :meth:`to_physical`).
    """

    A: np.ndarray
    B: np.ndarray
    dt: float
    u_min: np.ndarray
    u_max: np.ndarray
    x_min: np.ndarray
    x_max: np.ndarray
    constraints: str = "physical"
    gravity: float = 9.81
    config: BallCatchConfig | None = field(default=None, repr=False)
    action_scale: np.ndarray = field(init=False, repr=False)
    action_offset: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name, shape in (("A", (8, 8)), ("B", (8, 3)), ("u_min", (3,)), ("u_max", (3,)),
                            ("x_min", (8,)), ("x_max", (8,))):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
            object.__setattr__(self, name, _readonly(arr))
        if not (np.all(np.isfinite(self.u_min)) and np.all(np.isfinite(self.u_max))):
            raise ValueError("u_min and u_max must be finite")
        if np.any(self.u_min >= self.u_max):
            raise ValueError(f"u_min {self.u_min} must lie below u_max {self.u_max}")
        if np.any(self.x_min >= self.x_max):
            raise ValueError("x_min must lie below x_max")
        object.__setattr__(self, "action_scale", _readonly((self.u_max - self.u_min) / 2))
        object.__setattr__(self, "action_offset", _readonly((self.u_max + self.u_min) / 2))

    @property
    def dynamics(self) -> str:
        """The plant the model's env runs: ``"linear"`` (this model exactly) or ``"nonlinear"``."""
        return self.config.dynamics if self.config is not None else "linear"

    @property
    def n_states(self) -> int:
        return N_STATES

    @property
    def n_inputs(self) -> int:
        return N_INPUTS

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step x+ = A x + B u; x (..., 8), u (..., 3)."""
        return np.asarray(x) @ self.A.T + np.asarray(u) @ self.B.T

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        """Map normalized actions in [-1, 1]^3 to physical inputs in [u_min, u_max].

        The map is affine and applied as is: clip beforehand if ``action`` may leave
        the box. Works on (3,) and (n, 3) arrays; returns float64.
        """
        return self.action_offset + self.action_scale * np.asarray(action, dtype=np.float64)

    def to_normalized(self, u: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_physical`: physical inputs to normalized actions."""
        return (np.asarray(u, dtype=np.float64) - self.action_offset) / self.action_scale

    def clip_input(self, u: np.ndarray) -> np.ndarray:
        """Clip physical inputs to [u_min, u_max]."""
        return np.clip(u, self.u_min, self.u_max)

    def state_violation(self, x: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Boolean mask (..., 8) of state components outside [x_min, x_max]."""
        x = np.asarray(x)
        return (x < self.x_min - tol) | (x > self.x_max + tol)

    def __repr__(self) -> str:
        def block(name: str, m: np.ndarray) -> str:
            rows = np.array2string(np.atleast_2d(m), precision=4, suppress_small=True,
                                   max_line_width=120)
            return f"{name} =\n{rows}\n"

        return (
            f"LinearModel: dt = {self.dt} s, constraints = {self.constraints!r}\n"
            f"states {', '.join(STATE_NAMES)}; inputs {', '.join(INPUT_NAMES)}\n\n"
            + block("A", self.A) + block("B", self.B)
            + block("u_min", self.u_min) + block("u_max", self.u_max)
            + block("x_min", self.x_min) + block("x_max", self.x_max)
        )


def linear_model(config: BallCatchConfig | None = None) -> LinearModel:
    """Build the paper's Euler-discretized model (eq. 7) for ``config``.

    Every Euler term carries ``config.dt`` (the paper writes eq. 7 with a unit step).
    """
    c = config if config is not None else BallCatchConfig()
    dt, g = c.dt, c.gravity
    A = np.eye(8)
    A[0:3, 3:6] = dt * np.eye(3)
    A[3, 6] = dt * g  # v_x += dt * g * theta  (hover linearization, eq. 6a)
    A[4, 7] = -dt * g  # v_y -= dt * g * phi   (eq. 6b)
    B = np.zeros((8, 3))
    B[5, 0] = dt  # v_z += dt * f (gravity cancels in the relative frame)
    B[6, 1] = dt
    B[7, 2] = dt
    inf = np.inf
    x_max = np.array([inf, inf, inf, c.v_max, c.v_max, inf, c.tilt_max, c.tilt_max])
    u_max = np.array([c.thrust_max, c.body_rate_max, c.body_rate_max])
    u_min = np.array([c.thrust_min, -c.body_rate_max, -c.body_rate_max])
    return LinearModel(A=A, B=B, dt=dt, u_min=u_min, u_max=u_max, x_min=-x_max, x_max=x_max,
                       constraints=c.constraints, gravity=g, config=c)
