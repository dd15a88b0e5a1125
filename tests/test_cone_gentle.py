"""The nonlinear upper bound under the gentle cap: the coupling of a step's velocity and
position increments (controllers.catch.nonlinear.pointmass.couple_share,
controllers.catch.nonlinear.cone item 2) and starts within the radius (item 5)."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch_env import BallCatchConfig, BallCatchEnv, nonlinear_step, start_state
from controllers import InterceptMPC
from controllers.catch.nonlinear.cone import ConeRelaxation
from controllers.catch.nonlinear.pointmass import couple_share

CAP = 2.0
GENTLE = BallCatchConfig(dynamics="nonlinear", p_y0_range=(0.0, 0.0), catch_speed_max=CAP)


def _increments(u: np.ndarray, cfg: BallCatchConfig, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """b = dv / dt and c = 2 (dp - dt v) / dt^2 of one plant step from ``x0`` under ``u``."""
    x1 = nonlinear_step(x0[:, None], u[:, None], cfg.dt, cfg.plant_substeps, cfg.catch_radius)[0][:, 0]
    dt = cfg.dt
    return (x1[3:6] - x0[3:6]) / dt, 2 * (x1[:3] - x0[:3] - dt * x0[3:6]) / dt ** 2


def test_share_is_a_quarter_and_covers_the_plants_steps():
    """P = 1/4 (the exact ODE; RK4 with 5 sub-steps needs 0.2467); on plant steps with
    random inputs |c - b| stays within P times the largest difference of two accelerations."""
    assert couple_share(1) == couple_share(5) == 0.25
    assert couple_share(50) == pytest.approx(0.25, abs=1e-12)
    with pytest.raises(ValueError):
        couple_share(0)
    rng = np.random.default_rng(0)
    cfg = GENTLE
    worst = 0.0
    for _ in range(200):
        x0 = np.zeros(8)
        x0[6:8] = rng.uniform(-cfg.tilt_max, cfg.tilt_max, 2)
        u = np.r_[rng.uniform(0, cfg.thrust_max), rng.uniform(-1, 1, 2) * cfg.body_rate_max]
        b, c = _increments(u, cfg, x0)
        worst = max(worst, np.linalg.norm(c - b) / (2 * cfg.thrust_max))
    assert 0.0 < worst <= couple_share(cfg.plant_substeps)


def test_coupled_bound_rules_out_a_start_that_needs_free_position_increments():
    """4 m below a ball falling at 2 m/s: the relative vz starts at the cap and only grows
    (f >= 0), so the quadrotor coasts at most 2 m/s * 1.5 s = 3 m and cannot catch. The
    decoupled relaxation admitted it (position increments at full thrust, velocity ones at
    zero); the coupled one does not, and it keeps a start the plant does catch."""
    relax = ConeRelaxation(GENTLE, "eq15")
    assert not relax.catchable(start_state(-4.0, 0.0, -2.0)).catchable
    assert relax.catchable(start_state(-2.0, 0.0, 2.0)).catchable  # InterceptMPC catches it


#: Starts (p_z0, p_x0, v_bz) of the paper grid and off it, caught and missed under the cap.
STARTS = [(0.0, 0.0, 2.0), (2.0, 2.0, 4.0), (-2.0, 0.0, 2.0), (4.0, 0.0, 8.0), (0.0, -2.0, 8.0),
          (1.0, 1.0, 3.0), (-1.0, 0.5, 1.0), (3.0, -1.5, 5.0), (-0.5, 0.0, -0.5)]


def test_the_coupled_bound_stays_above_every_gentle_catch():
    """Every start InterceptMPC catches under the cap within eq. 15 the coupled bound admits."""
    env = BallCatchEnv(dynamics="nonlinear", p_y0_range=(0.0, 0.0), catch_speed_max=CAP)
    ctrl = InterceptMPC(env.unwrapped.model)
    relax = ConeRelaxation(env.unwrapped.config, "eq15")
    caught = 0
    for cell in STARTS:
        obs, _ = env.reset(seed=0, options=dict(zip(("p_z0", "p_x0", "v_bz"), cell)))
        ctrl.reset()
        while True:
            obs, _, term, trunc, info = env.step(ctrl.predict(obs)[0])
            if term or trunc:
                break
        if info["is_success"] and info["constraint_violations"] == 0:
            caught += 1
            assert relax.catchable(start_state(*cell)).catchable, cell
    assert caught >= 3


def test_a_start_in_the_ball_faster_than_the_cap_is_not_catchable():
    """At the ball moving 4 m/s apart: the env's first contact is at t = 0 at 4 m/s, a
    collision whatever the inputs, so the bound says uncatchable (2 m/s: catchable)."""
    relax = ConeRelaxation(GENTLE, "eq15")
    assert not relax.catchable(start_state(0.0, 0.0, 4.0)).catchable
    assert relax.catchable(start_state(0.0, 0.0, 2.0)).catchable
    env = BallCatchEnv(dynamics="nonlinear", p_y0_range=(0.0, 0.0), catch_speed_max=CAP)
    for action in ([1.0, 0.0, 0.0], [-1.0, 1.0, -1.0]):
        env.reset(seed=0, options={"p_z0": 0.0, "p_x0": 0.0, "v_bz": 4.0})
        _, _, term, _, info = env.step(np.array(action, dtype=np.float32))
        assert term and info["collision"] and not info["is_success"]
