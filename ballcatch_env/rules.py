"""The task's rules, written once: start state, catch, eq. 15 cost, failure, reward, termination.

These plain-Python scalar functions are the only definition of the rules. The single env
calls them directly (or compiled), the vector env's batch loops in :mod:`.kernels` call
them per sub-env, interpreted or compiled by numba (``kernels`` registers them with numba
when it compiles; this module never imports numba). The same source therefore gives the
same numbers in every path, to the last bit.

A rule that changes (the reward, say) is changed here and nowhere else.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .config import BallCatchConfig
from .model import linear_model
from .options import ConstraintMode

__all__ = ["start_state", "initial_state", "draw_initial", "RuleParams", "rule_params",
           "segment_contact", "segment_closest", "contact_fraction", "contact_bound", "eq15_cost",
           "outside_failure_bound", "outcome",
           "MODE_COUNT", "MODE_TERMINATE", "MODE_PENALIZE", "VIOLATION_TOL"]

#: Initial conditions are drawn from np_random in blocks of this many episodes, so that the
#: vector env can reset many sub-envs per step without a generator call for each.
IC_BLOCK = 64

# A state-constraint violation is counted beyond this margin, so that a controller
# holding a bound exactly (up to solver round-off) is not charged with violating it.
VIOLATION_TOL = 1e-6
MODE_COUNT, MODE_TERMINATE, MODE_PENALIZE = (mode.code for mode in ConstraintMode)


class RuleParams(NamedTuple):
    """The scalar parameters of one env step, by name (what the compiled kernels receive)."""

    dt: float
    gravity: float
    catch_radius: float
    contact_d2: float  # contact_bound(catch_radius): the catch test on squared distances
    catch_speed_max: float  # inf where the config says None
    v_max: float
    tilt_max: float
    position_limit: float
    velocity_limit: float
    angle_limit: float
    velocity_cost: float
    catch_bonus: float
    failure_penalty: float
    constraint_penalty: float
    mode: int  # MODE_COUNT, MODE_TERMINATE or MODE_PENALIZE
    nonlinear: bool
    substeps: int
    u_off0: float
    u_off1: float
    u_off2: float
    u_scale0: float
    u_scale1: float
    u_scale2: float


def rule_params(config: BallCatchConfig) -> RuleParams:
    """The :class:`RuleParams` of ``config`` (the action map is the model's)."""
    c = config
    model = linear_model(c)  # the one action map: u = action_offset + action_scale * a
    off, scale = model.action_offset.tolist(), model.action_scale.tolist()
    return RuleParams(
        dt=float(c.dt), gravity=float(c.gravity), catch_radius=float(c.catch_radius),
        contact_d2=contact_bound(float(c.catch_radius)),
        catch_speed_max=math.inf if c.catch_speed_max is None else float(c.catch_speed_max),
        v_max=float(c.v_max), tilt_max=float(c.tilt_max),
        position_limit=float(c.position_limit), velocity_limit=float(c.velocity_limit),
        angle_limit=float(c.angle_limit), velocity_cost=float(c.velocity_cost),
        catch_bonus=float(c.catch_bonus), failure_penalty=float(c.failure_penalty),
        constraint_penalty=float(c.constraint_penalty), mode=ConstraintMode(c.constraint_mode).code,
        nonlinear=c.dynamics == "nonlinear", substeps=int(c.plant_substeps),
        u_off0=off[0], u_off1=off[1], u_off2=off[2],
        u_scale0=scale[0], u_scale1=scale[1], u_scale2=scale[2])


# ----------------------------------------------------------------------- start state
def draw_initial(ranges, r0, r1, r2, r3):
    """(p_z0, p_x0, v_bz, p_y0) from four uniforms in [0, 1) and ``ranges`` (4, 2).

    Rows of ``ranges`` are the config's p_z0, p_x0, v_bz and p_y0 ranges (``OPTION_KEYS``
    order). Works on floats and on arrays of uniforms.
    """
    return (ranges[0, 0] + (ranges[0, 1] - ranges[0, 0]) * r0,
            ranges[1, 0] + (ranges[1, 1] - ranges[1, 0]) * r1,
            ranges[2, 0] + (ranges[2, 1] - ranges[2, 0]) * r2,
            ranges[3, 0] + (ranges[3, 1] - ranges[3, 0]) * r3)


def initial_state(p_z0, p_x0, v_bz, p_y0):
    """The start state as an 8-tuple: at rest and level, the ball thrown up at ``v_bz``.

    x0 = (p_x0, p_y0, p_z0, 0, 0, -v_bz, 0, 0): the quadrotor is still, so the relative
    vertical speed is minus the ball's upward speed.
    """
    return (p_x0, p_y0, p_z0, 0.0, 0.0, -v_bz, 0.0, 0.0)


def start_state(p_z0: float | np.ndarray, p_x0: float | np.ndarray, v_bz: float | np.ndarray,
                p_y0: float | np.ndarray = 0.0) -> np.ndarray:
    """:func:`initial_state` as an array, for any broadcastable inputs.

    Parameters
    ----------
    p_z0, p_x0, p_y0 : float or array
        Initial relative position components in m (broadcast together).
    v_bz : float or array
        The ball's absolute initial vertical speed in m/s, up positive.

    Returns
    -------
    ndarray, shape (..., 8), float64
    """
    args = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (p_z0, p_x0, v_bz, p_y0)))
    comps = np.broadcast_arrays(*initial_state(*args))
    return np.stack(comps, axis=-1).astype(np.float64)


# -------------------------------------------------------------------------- per step
def segment_contact(px, py, pz, nx, ny, nz, radius):
    """Closest approach to the origin of the segment p -> n, and its first contact.

    Returns ``(distance, hit, s_hit)``: min over s in [0, 1] of |p + s (n - p)|, whether
    that is within ``radius``, and the fraction s of the segment at first contact (0
    where there is none).
    """
    d2, a, b, c0 = segment_closest(px, py, pz, nx, ny, nz)
    dist = math.sqrt(d2)
    hit = dist <= radius
    s_hit = contact_fraction(a, b, c0, radius) if hit else 0.0
    return dist, hit, s_hit


def segment_closest(px, py, pz, nx, ny, nz):
    """``(d2, a, b, c0)``: the squared closest approach of the segment p -> n to the origin.

    With d = n - p: a = |d|^2, b = p.d, c0 = |p|^2, what :func:`contact_fraction` needs.
    """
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
    return q0 * q0 + q1 * q1 + q2 * q2, a, b, c0


def contact_fraction(a, b, c0, radius):
    """The first s in [0, 1] with |p + s d| = radius on a segment that comes within it.

    ``a, b, c0`` as :func:`segment_closest` returns them; 0 where p is already inside.
    """
    r2 = radius * radius
    if not c0 > r2:
        return 0.0
    disc = b * b - a * (c0 - r2)
    s_hit = (-b - math.sqrt(disc if disc > 0.0 else 0.0)) / (a if a > 0.0 else 1.0)
    return 0.0 if s_hit < 0.0 else (1.0 if s_hit > 1.0 else s_hit)


def contact_bound(radius: float) -> float:
    """The largest float ``d2`` with ``sqrt(d2) <= radius``.

    ``d2 <= contact_bound(radius)`` is then exactly :func:`segment_contact`'s test
    ``sqrt(d2) <= radius`` (sqrt is correctly rounded and monotone), without the root:
    the nonlinear plant tests every sub-step so and takes one root per step.
    """
    if not radius >= 0.0:
        raise ValueError(f"catch radius must be >= 0, got {radius}")
    d2 = radius * radius
    while math.sqrt(d2) > radius:
        d2 = math.nextafter(d2, -math.inf)
    while math.sqrt(math.nextafter(d2, math.inf)) <= radius:
        d2 = math.nextafter(d2, math.inf)
    return d2


def eq15_cost(vx, vy, theta, phi, v_max, tilt_max):
    """The paper's state constraints (eq. 15) on one state: ``(violation, cost)``.

    ``violation``: some |vx|, |vy| > v_max or |theta|, |phi| > tilt_max by more than
    ``VIOLATION_TOL``. ``cost``: the largest normalized excess, max over the four of
    (|value| - bound) / bound, where the step violates, else 0 (the quantity
    constrained-RL methods consume as ``info["cost"]``).
    """
    ev = max(abs(vx), abs(vy)) - v_max
    et = max(abs(theta), abs(phi)) - tilt_max
    violation = ev > VIOLATION_TOL or et > VIOLATION_TOL
    cost = max(ev / v_max, et / tilt_max) if violation else 0.0
    return violation, cost


def outside_failure_bound(p: RuleParams, px, py, pz, vx, vy, vz, theta, phi):
    """Whether a state lies outside the failure bound (position, velocity, angle limits)."""
    pl, vl, al = p.position_limit, p.velocity_limit, p.angle_limit
    return (abs(px) > pl or abs(py) > pl or abs(pz) > pl or abs(vx) > vl or abs(vy) > vl
            or abs(vz) > vl or abs(theta) > al or abs(phi) > al)


def outcome(p: RuleParams, px, py, pz, vx, vy, vz, theta, phi, contact, contact_speed):
    """Success, failure, cost and reward of a step that ended in state x.

    ``contact``: the step's path came within the catch radius, at relative speed
    ``contact_speed``. Returns ``(success, collision, violation, cost, out, failed,
    reward)``:

    - success: contact at |v| <= catch_speed_max, and, under ``"terminate"``, no eq. 15
      violation in the step;
    - collision: contact too fast (above catch_speed_max);
    - failed: no success, and the failure bound crossed, a collision, or (under
      ``"terminate"``) an eq. 15 violation. A catch wins over the failure bound;
    - reward: -dt (|p| + velocity_cost |v|), + catch_bonus on success, - failure_penalty
      on failure, and under ``"penalize"`` - constraint_penalty * cost.
    """
    violation, cost = eq15_cost(vx, vy, theta, phi, p.v_max, p.tilt_max)
    out = outside_failure_bound(p, px, py, pz, vx, vy, vz, theta, phi)
    broke = violation and p.mode == MODE_TERMINATE
    collision = contact and contact_speed > p.catch_speed_max
    success = contact and not collision and not broke
    failed = not success and (out or contact or broke)
    reward = -p.dt * (math.sqrt(px * px + py * py + pz * pz)
                      + p.velocity_cost * math.sqrt(vx * vx + vy * vy + vz * vz))
    if success:
        reward += p.catch_bonus
    elif failed:
        reward -= p.failure_penalty
    if p.mode == MODE_PENALIZE:
        reward -= p.constraint_penalty * cost
    return success, collision, violation, cost, out, failed, reward
