"""The choice among catching plans (gentler first, margins where the episode allows) and the gentle
ceiling's exactness on the linear plant."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch_env import BallCatchConfig, BallCatchEnv, linear_model, start_state
from controllers import InterceptMPC
from controllers.catch.linear.planner import RADIUS_MARGIN_GENTLE, LinearCatchPlanner
from controllers.catch.linear.scan import linear_catchability
from controllers.catch.nonlinear.planner import NonlinearCatchPlanner
from controllers.catch.types import CatchChoice

NONLINEAR = linear_model(BallCatchConfig(dynamics="nonlinear", p_y0_range=(0.0, 0.0)))


def _contact_speed(planner: NonlinearCatchPlanner, x: np.ndarray, k: int) -> tuple[bool, float]:
    """Whether the gentle program of catch step k catches from x, and its planned |v(k)|."""
    radius = planner.config.catch_radius
    boxes = planner.lim.boxes(x, k, middle=True)
    prog = planner._program(k)
    res = prog.solve(x, boxes, None, planner._aim * radius)
    caught = res.ok and res.x[prog.t] + planner._aim * radius <= planner.accept * radius
    return caught, float(res.x[prog.w])


def test_nonlinear_planner_takes_the_gentler_of_two_catches(monkeypatch):
    planner = NonlinearCatchPlanner(NONLINEAR)
    x = start_state(-2.0, 0.5, 3.0)
    catching = {}
    for k in range(8, 31):
        caught, speed = _contact_speed(planner, x, k)
        if caught:
            catching[k] = speed
    assert len(catching) >= 2
    fast, slow = max(catching, key=catching.get), min(catching, key=catching.get)
    assert catching[fast] > catching[slow] + 0.5
    for order in ([fast, slow], [slow, fast]):
        monkeypatch.setattr(planner, "_candidates", lambda x, steps, order=order: iter(order))
        planner.reset()
        plan = planner.plan(x, 30)
        assert plan.status == "catch" and plan.catch_step == slow
    touch = NonlinearCatchPlanner(NONLINEAR, choice="touch")
    monkeypatch.setattr(touch, "_candidates", lambda x, steps: iter([fast, slow]))
    assert touch.plan(x, 30).catch_step == fast  # the earlier rule: the first catch


def test_choice_is_a_str_enum_and_bad_choices_are_named():
    assert CatchChoice("touch") is CatchChoice.TOUCH and CatchChoice.GENTLE == "gentle"
    with pytest.raises(ValueError, match="choice must be one of"):
        InterceptMPC(linear_model(BallCatchConfig()), choice="soft")
    with pytest.raises(ValueError, match="choice must be one of"):
        NonlinearCatchPlanner(NONLINEAR, choice="soft")


def test_linear_gentle_plan_keeps_the_radius_margin_where_it_can():
    """Same start: the gentle plan's contact point sits 3 cm inside the radius, the touch plan's
    on its edge; both catch in the env."""
    config = BallCatchConfig(p_y0_range=(0.0, 0.0))
    env = BallCatchEnv(**config.to_dict())
    for choice, inside in (("gentle", True), ("touch", False)):
        ctrl = InterceptMPC(env.model, choice=choice)
        obs, _ = env.reset(options={"p_z0": -4.0, "p_x0": 2.0, "v_bz": 6.0})
        while True:
            obs, _, term, trunc, info = env.step(ctrl.predict(obs)[0])
            if term or trunc:
                break
        assert info["is_success"]
        margin = config.catch_radius - info["distance"]
        assert (margin >= RADIUS_MARGIN_GENTLE - 1e-3) is inside, (choice, info["distance"])


def test_linear_touch_choice_is_the_earlier_planner():
    """``choice="touch"`` plans exactly as before the gentle rule (no margin solve at all)."""
    model = linear_model(BallCatchConfig(p_y0_range=(0.0, 0.0)))
    touch = LinearCatchPlanner(model, choice="touch")
    assert touch._margined is None
    x = start_state(-2.0, 0.0, 3.0)
    plan = touch.plan(x, 30)
    assert plan.status == "catch"


def _paper_cells(every: int) -> list[tuple[float, float, float]]:
    z, x, v = np.meshgrid(np.linspace(-8, 8, 9), np.linspace(-8, 8, 9), np.linspace(-2, 10, 7), indexing="ij")
    return [tuple(c) for c in np.c_[z.ravel(), x.ravel(), v.ravel()][::every]]


def test_gentle_ceiling_is_exact_on_the_linear_plant():
    """Every cell the capped ceiling calls catchable is caught, at <= 2 m/s within eq. 15, by
    replaying its inputs through the env."""
    config = BallCatchConfig(p_y0_range=(0.0, 0.0), catch_speed_max=2.0)
    env = BallCatchEnv(**config.to_dict())
    catchable = 0
    for cell in _paper_cells(every=4):  # 142 cells, every v_bz
        r = linear_catchability(config, start_state(*cell), "eq15")
        if not r.catchable:
            continue
        catchable += 1
        env.reset(options=dict(zip(("p_z0", "p_x0", "v_bz"), cell)))
        step = 0
        for u in r.inputs:
            step += 1
            _, _, term, trunc, info = env.step(env.model.to_normalized(u).astype(np.float32))
            if term or trunc:
                break
        assert info["is_success"] and step == len(r.inputs), cell
        assert info["catch_speed"] <= 2.0 and info["constraint_violations"] == 0, cell
    assert catchable >= 5


def test_a_start_at_the_ball_at_exactly_the_cap_is_catchable():
    """The env catches a start inside the radius moving at exactly catch_speed_max in step 1,
    whatever the input; the ceiling agrees (a paper-grid cell, p_z0 = p_x0 = 0, v_bz = -2)."""
    config = BallCatchConfig(p_y0_range=(0.0, 0.0), catch_speed_max=2.0)
    x0 = start_state(0.0, 0.0, -2.0)
    r = linear_catchability(config, x0, "eq15")
    assert r.catchable and r.earliest_catch_time == 0.0
    env = BallCatchEnv(**config.to_dict())
    env.reset(options={"p_z0": 0.0, "p_x0": 0.0, "v_bz": -2.0})
    _, _, term, _, info = env.step(env.model.to_normalized(r.inputs[0]).astype(np.float32))
    assert term and info["is_success"] and info["catch_speed"] == 2.0
    faster = BallCatchConfig(p_y0_range=(0.0, 0.0), catch_speed_max=1.9)
    assert not linear_catchability(faster, x0, "eq15").catchable  # a collision in step 1
