"""A Kalman filter over the relative state, for observations that are noisy and late.

:class:`BallStateEstimator` tracks one episode. It knows what a controller designer knows:
the nominal model ``env.unwrapped.model`` (its plant, ``model.dynamics``: the Euler model
x+ = A x + B u, or the thrust direction f R(theta, phi) e3 integrated by RK4 at the
config's ``plant_dt``), the sensor's datasheet (noise std per channel, latency) and,
optionally, a nominal quadratic drag coefficient of the ball. It never reads an env.

What it is told. ``env.unwrapped.model`` is the ideal world's model (no noise, no latency,
no drag): on its own it makes the filter a pass-through. The sensor's spec comes from
``sensor``, a config such as ``env.unwrapped.config`` (its noise stds and latency: the
calibrated sensor; under ``randomize`` the config holds the nominal values, never an
episode's draw), or from the explicit arguments. The ball's drag coefficient is not read
from the config's ``ball_drag`` (in a sweep or an explicit field that is the true value):
it defaults to the nominal value of the config's named world (``WORLD_PRESETS[world]``:
a tennis ball's 0.02 in ``"mocap"`` and ``"onboard"``, 0 in ``"ideal"``).

Timing. Control step k happens at t_k = k dt. Its observation is the state at
tau_k = t_k - latency: with tau_k = (j + alpha) dt (0 <= alpha < 1) that is x_j advanced by
the fraction alpha of step j under the input u_j (on the linear plant the Euler step is a
straight segment, so this is the linear interpolation between x_j and x_{j+1}; on the
nonlinear plant the RK4 sub-steps up to that time). Before the episode (tau_k <= 0) the
observation is the starting state x_0. The filter keeps x_j and its covariance, updates it
with the observation (an extended Kalman filter where alpha > 0 or the plant is
nonlinear), and predicts the present state x_k through the inputs u_j..u_{k-1} that were
applied (:meth:`BallStateEstimator.apply`).

Ball drag. With ``ball_drag = c > 0`` the ball accelerates by -g e3 - c |v_b| v_b, so the
relative state gets + c |v_b| v_b. The ball's absolute velocity v_b is not in the relative
state; the filter carries it beside the state: v_b(0) = -v(0) (the quadrotor starts at
rest, the env's starting rule), then the ballistic model with drag.

Exact channels. A channel with noise std 0 is taken as measured exactly where the
observation is of x_j itself (alpha = 0): with no noise and no latency the estimate is the
observation, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ballcatch_env import BallCatchConfig, LinearModel, thrust_acceleration
from ballcatch_env.checks import is_integer, is_real
from ballcatch_env.world import WORLD_PRESETS

__all__ = ["BallStateEstimator", "EstimatorSettings", "sensor_std"]

#: alpha below this (in steps) counts as 0: a latency that is a whole number of steps.
_FRACTION_TOL = 1e-9


def sensor_std(config: BallCatchConfig) -> np.ndarray:
    """Per-channel noise std (8,) of the observation as ``config`` specifies it.

    ``obs_noise_std`` (every channel) combined with ``position_noise_std``,
    ``velocity_noise_std`` and ``attitude_noise_std`` (independent noises: variances add,
    as the env draws them).
    """
    def field(name: str) -> float:
        return float(getattr(config, name, 0.0) or 0.0)

    base = field("obs_noise_std")
    parts = (field("position_noise_std"), field("velocity_noise_std"), field("attitude_noise_std"))
    pos, vel, ang = (math.hypot(base, p) for p in parts)
    return np.array([pos] * 3 + [vel] * 3 + [ang] * 2)


def _nonnegative(name: str, value: Any) -> float:
    if not is_real(value):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class EstimatorSettings:
    """What the filter assumes: the designer's knowledge, validated.

    Attributes
    ----------
    noise_std : ndarray (8,)
        Observation noise std per channel (m, m/s, rad).
    latency : float
        Age of each observation, s.
    ball_drag : float
        Nominal quadratic drag coefficient of the ball (1/m); 0 for a ball in vacuum.
    accel_std : float
        Process noise: std of an unmodelled acceleration (m/s^2) on each axis (thrust
        error, drag error, the hover linearization), constant over a step and independent
        between steps: a step of dt adds (accel_std dt)^2 to the velocity's variance.
    rate_std : float
        Process noise: std of an unmodelled body rate (rad/s) on each angle, likewise:
        (rate_std dt)^2 per step on the angle's variance.
    """

    noise_std: np.ndarray
    latency: float
    ball_drag: float
    accel_std: float
    rate_std: float


class BallStateEstimator:
    """Kalman filter of the relative state of one episode (see the module docstring).

    Parameters
    ----------
    model : LinearModel
        ``env.unwrapped.model``: the nominal model; its config gives the plant and dt.
    sensor : BallCatchConfig, optional
        The sensor's spec and the named world, e.g. ``env.unwrapped.config``; default
        ``model.config`` (the ideal world: exact, immediate observations).
    latency : float, optional
        Sensing latency in s the designer knows; default ``sensor.latency``.
    noise_std : float or array_like (8,), optional
        Observation noise std per channel; default :func:`sensor_std` of ``sensor``.
    ball_drag : float, optional
        Nominal ball drag coefficient (1/m); default the nominal value of
        ``sensor.world`` (module docstring). Drag acts relative to the nominal mean
        ``sensor.wind``.
    accel_std, rate_std : float
        Process noise (see :class:`EstimatorSettings`); both > 0.

    Use: ``x_hat = est.update(z)`` with step k's observation, then ``est.apply(u)`` with
    the physical input applied at step k; :attr:`std` is the std of ``x_hat``.
    """

    def __init__(self, model: LinearModel, sensor: BallCatchConfig | None = None,
                 latency: float | None = None, noise_std: Any = None, ball_drag: float | None = None,
                 accel_std: float = 1.0, rate_std: float = 0.1) -> None:
        if not isinstance(model, LinearModel) or model.config is None:
            raise TypeError(f"model must be a LinearModel with its config (env.unwrapped.model), "
                            f"got {type(model).__name__}")
        c = model.config if sensor is None else sensor
        if not isinstance(c, BallCatchConfig):
            raise TypeError(f"sensor must be a BallCatchConfig (e.g. env.unwrapped.config), "
                            f"got {type(c).__name__}")
        if (c.dt, c.dynamics) != (model.dt, model.dynamics):
            raise ValueError(f"sensor config (dt {c.dt}, {c.dynamics}) is not the model's env "
                             f"(dt {model.dt}, {model.dynamics})")
        latency = _nonnegative("latency", c.latency if latency is None else latency)
        nominal_drag = float(WORLD_PRESETS[c.world].get("ball_drag", 0.0))
        drag = _nonnegative("ball_drag", nominal_drag if ball_drag is None else ball_drag)
        self._wind = np.array(c.wind, dtype=np.float64)
        self.sensor = c
        if noise_std is None:
            std = sensor_std(c)
        else:
            try:
                std = np.broadcast_to(np.asarray(noise_std, dtype=np.float64), (8,)).copy()
            except (TypeError, ValueError):
                raise ValueError(f"noise_std must be a number or 8 numbers, got {noise_std!r}") from None
            if not (np.isfinite(std).all() and (std >= 0).all()):
                raise ValueError(f"noise_std must be finite and >= 0, got {std}")
        for name, v in (("accel_std", accel_std), ("rate_std", rate_std)):
            if not _nonnegative(name, v) > 0:
                raise ValueError(f"{name} must be > 0, got {v!r}")
        self.model = model
        self.settings = EstimatorSettings(std, latency, drag, float(accel_std), float(rate_std))
        self._dt = float(model.dt)
        self._nonlinear = model.dynamics == "nonlinear"
        self._substeps = c.plant_substeps
        self._R = np.diag(std ** 2)
        self._exact = std == 0.0
        self._Q = _process_noise(self._dt, float(accel_std), float(rate_std))
        self.reset()

    # ------------------------------------------------------------------ episode state
    def reset(self) -> None:
        """Forget the episode: the next :meth:`update` is its first observation."""
        self._x: np.ndarray | None = None  # estimate of x_j
        self._P = np.zeros((8, 8))
        self._vb = np.zeros(3)  # ball's absolute velocity at step j
        self._j = 0
        self._inputs: list[np.ndarray] = []
        self._k = 0  # the step of the next observation
        self._awaiting_input = False
        self.state: np.ndarray | None = None
        self.std: np.ndarray | None = None

    def fresh(self) -> BallStateEstimator:
        """A new estimator with the same settings and no episode."""
        s = self.settings
        return BallStateEstimator(self.model, self.sensor, s.latency, s.noise_std, s.ball_drag, s.accel_std,
                                  s.rate_std)

    def model_error_margin(self, steps: int = 2, k: float = 2.0) -> float:
        """Position error (m) a constant unmodelled acceleration builds up over ``steps`` steps.

        ``k * accel_std * (steps * dt)^2 / 2``: what a plan's predicted position may be off
        by when it commits ``steps`` steps ahead, with ``accel_std`` the designer's bound on
        what the nominal model leaves out (drag, thrust error). A margin on the catch radius
        for planners whose catch sits at the edge of what is feasible (2 steps, k = 2,
        1 m/s^2, dt = 0.05 s: 1 cm).
        """
        if not is_integer(steps, numpy_scalars=False) or steps < 1:
            raise ValueError(f"steps must be a positive integer, got {steps!r}")
        k = _nonnegative("k", k)
        return k * self.settings.accel_std * (steps * self._dt) ** 2 / 2

    @property
    def steps(self) -> int:
        """Observations taken in this episode."""
        return self._k

    # ------------------------------------------------------------------ the model
    def _advance(self, x: np.ndarray, vb: np.ndarray, u: np.ndarray, frac: float,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x and v_b after ``frac`` of a step under u; and the Jacobian of x' in x."""
        dt = self._dt
        air = vb - self._wind
        drag = self.settings.ball_drag * np.linalg.norm(air) * air  # relative acceleration from drag
        vb_new = vb + frac * dt * (np.array([0.0, 0.0, -self.model.gravity]) - drag)
        if not self._nonlinear:
            nominal = self.model.step(x, u)
            x_new = x + frac * (nominal - x)
            x_new[3:6] += frac * dt * drag
            return x_new, vb_new, np.eye(8) + frac * (self.model.A - np.eye(8))
        n = max(1, int(round(frac * self._substeps)))
        h = frac * dt / n
        y = x.copy()
        for _ in range(n):
            k1 = _rates(y, u, drag)
            k2 = _rates(y + 0.5 * h * k1, u, drag)
            k3 = _rates(y + 0.5 * h * k2, u, drag)
            k4 = _rates(y + h * k3, u, drag)
            y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y, vb_new, np.eye(8) + frac * dt * _jacobian(x, u)

    def _predict(self, x: np.ndarray, P: np.ndarray, vb: np.ndarray, u: np.ndarray, frac: float = 1.0,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x_new, vb_new, F = self._advance(x, vb, u, frac)
        Q = self._Q if frac == 1.0 else _process_noise(frac * self._dt, self.settings.accel_std,
                                                        self.settings.rate_std)
        return x_new, F @ P @ F.T + Q, vb_new

    def _timing(self, k: int) -> tuple[int, float]:
        """(j, alpha): observation k is of x_j advanced by alpha of a step."""
        tau = k - self.settings.latency / self._dt
        if tau <= _FRACTION_TOL:
            return 0, 0.0
        j = int(math.floor(tau + _FRACTION_TOL))
        alpha = tau - j
        return j, (0.0 if alpha < _FRACTION_TOL else alpha)

    # ------------------------------------------------------------------ the filter
    def update(self, z: Any) -> np.ndarray:
        """Take step k's observation (8,); returns the estimate of the present state x_k.

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value, or when the input of the last step
            was not given (:meth:`apply`).
        """
        z = np.asarray(z, dtype=np.float64)
        if z.shape != (8,) or not np.isfinite(z).all():
            raise ValueError(f"observation must be 8 finite numbers, got shape {z.shape}")
        if self._awaiting_input:
            raise ValueError("apply(u) the input of the last step before the next update")
        j, alpha = self._timing(self._k)
        if self._x is None:  # first observation: a flat prior, the estimate is the measurement
            self._x, self._P = z.copy(), self._R.copy()
            self._vb = -self._x[3:6].copy()
        else:
            while self._j < j:
                self._x, self._P, self._vb = self._predict(self._x, self._P, self._vb, self._inputs[self._j])
                self._j += 1
            self._correct(z, alpha)
        if self._j == 0:  # the quadrotor starts at rest: v_b(0) = -v(0)
            self._vb = -self._x[3:6].copy()
        x, P, vb = self._x, self._P, self._vb
        for i in range(self._j, self._k):
            x, P, vb = self._predict(x, P, vb, self._inputs[i])
        self.state = x
        self.std = np.sqrt(np.clip(np.diag(P), 0.0, None))
        self._k += 1
        self._awaiting_input = True
        return x.copy()

    def _correct(self, z: np.ndarray, alpha: float) -> None:
        x, P = self._x, self._P
        if alpha > 0.0:
            h, _, H = self._advance(x, self._vb, self._inputs[self._j], alpha)
        else:
            h, H = x, np.eye(8)
        S = H @ P @ H.T + self._R
        # S may be singular: channels measured exactly (no noise) of a state known exactly in
        # some direction (the process noise moves each axis along one direction only); the
        # pseudo-inverse leaves those directions alone instead of dividing by round-off.
        K = (np.linalg.pinv(S, rcond=1e-12, hermitian=True) @ H @ P).T
        IKH = np.eye(8) - K @ H
        x = x + K @ (z - h)
        P = IKH @ P @ IKH.T + K @ self._R @ K.T
        if alpha == 0.0 and self._exact.any():  # measured exactly: the estimate is the measurement
            e = self._exact
            x[e] = z[e]
            P[e, :] = 0.0
            P[:, e] = 0.0
        self._x, self._P = x, 0.5 * (P + P.T)

    def apply(self, u: Any) -> None:
        """Record the physical input u = [f, w_theta, w_phi] applied after the last update."""
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (3,) or not np.isfinite(u).all():
            raise ValueError(f"input must be 3 finite numbers, got shape {u.shape}")
        if not self._awaiting_input:
            raise ValueError("apply(u) follows an update(z): no observation is waiting for its input")
        self._inputs.append(np.clip(u, self.model.u_min, self.model.u_max))
        self._awaiting_input = False

    def predicted_observation(self) -> np.ndarray | None:
        """The next observation's expected value (noise-free), None before the first update."""
        if self._x is None:
            return None
        j, alpha = self._timing(self._k)
        x, vb = self._x, self._vb
        for i in range(self._j, min(j, len(self._inputs))):
            x, vb, _ = self._advance(x, vb, self._inputs[i], 1.0)
        if alpha > 0.0 and j < len(self._inputs):
            x = self._advance(x, vb, self._inputs[j], alpha)[0]
        return x

    def __repr__(self) -> str:
        s = self.settings
        return (f"BallStateEstimator(dynamics={self.model.dynamics!r}, latency={s.latency:g} s, "
                f"noise_std={np.round(s.noise_std, 6).tolist()}, ball_drag={s.ball_drag:g})")


def _process_noise(dt: float, accel_std: float, rate_std: float) -> np.ndarray:
    """Q of a step of length dt: an unmodelled acceleration (std ``accel_std``, m/s^2) on
    each axis and an unmodelled body rate (std ``rate_std``, rad/s) on each angle, each
    constant over the step and independent between steps (the discrete white-noise
    acceleration model): the position moves by a dt^2 / 2, the velocity by a dt, the angle
    by w dt."""
    Q = np.zeros((8, 8))
    qa = accel_std ** 2
    for i in range(3):
        Q[i, i] = qa * dt ** 4 / 4
        Q[i, i + 3] = Q[i + 3, i] = qa * dt ** 3 / 2
        Q[i + 3, i + 3] = qa * dt ** 2
    Q[6, 6] = Q[7, 7] = (rate_std * dt) ** 2
    return Q


def _rates(x: np.ndarray, u: np.ndarray, drag: np.ndarray) -> np.ndarray:
    """Time derivative of the relative state on the nonlinear plant, plus the drag term."""
    ax, ay, az = thrust_acceleration(u[0], x[6], x[7])
    return np.array([x[3], x[4], x[5], ax + drag[0], ay + drag[1], az + drag[2], u[1], u[2]])


def _jacobian(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """d(rates)/dx of the nonlinear plant (the drag term's dependence on x is left out)."""
    f, th, ph = u[0], x[6], x[7]
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    J = np.zeros((8, 8))
    J[0:3, 3:6] = np.eye(3)
    J[3:6, 6] = f * np.array([cp * ct, 0.0, -cp * st])
    J[3:6, 7] = f * np.array([-sp * st, -cp, -sp * ct])
    return J
