"""The ceiling package: catchable(), the cached grid computation, the CLI, and the consistency of
every controller with the exact ceiling (no catch where it says impossible)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from ballcatch_env import BallCatchConfig, BallCatchEnv, BallCatchVectorEnv
from benchmarks.ceiling import catchable
from benchmarks.ceiling.__main__ import main as ceiling_main
from benchmarks.success_map.ceiling_job import CSV_COLUMNS, CeilingChunk, compute_ceiling, read_ceiling
from benchmarks.success_map.grid import parse_grid
from controllers import InterceptMPC, LQRController, MPCController

CONFIG = BallCatchConfig(p_y0_range=(0.0, 0.0))
SMALL = "p_z0=-2:2:3,p_x0=-1:1:3,v_bz=0:4:2"


def test_catchable_result():
    r = catchable(CONFIG, p_z0=-0.5, p_x0=0.3, v_bz=3.0)
    assert r.catchable and r.bound == "exact"
    assert 0 < r.earliest_catch_time <= CONFIG.episode_duration
    assert r.inputs.shape[1] == 3 and len(r.inputs) == int(np.ceil(r.earliest_catch_time / CONFIG.dt + 1e-9))
    assert np.all(r.inputs >= [0, -3, -3]) and np.all(r.inputs <= [30, 3, 3])
    gone = catchable(CONFIG, p_z0=1.0, p_x0=0.0, v_bz=-1.0)
    assert not gone.catchable and gone.earliest_catch_time is None and gone.inputs is None


def test_free_rules_contain_eq15():
    for z, x, v in parse_grid(SMALL).cells:
        if catchable(CONFIG, z, x, v, rules="eq15").catchable:
            assert catchable(CONFIG, z, x, v, rules="free").catchable


def test_bad_input():
    with pytest.raises(ValueError, match="rules"):
        catchable(CONFIG, -1.0, 0.0, 3.0, rules="physical")
    with pytest.raises(ValueError, match="p_x0"):
        catchable(CONFIG, -1.0, float("nan"), 3.0)
    with pytest.raises(TypeError, match="BallCatchConfig"):
        catchable({"dt": 0.05}, -1.0, 0.0, 3.0)
    with pytest.raises(ValueError, match="rules"):
        compute_ceiling("unused", grid=SMALL, rules=["eq16"])


def test_nonlinear_cell_gets_the_upper_bound():
    r = catchable(CONFIG.replace(dynamics="nonlinear"), 0.3, 0.0, 3.0)
    assert r.catchable and r.bound == "upper"
    assert not catchable(CONFIG.replace(dynamics="nonlinear"), 1.0, 0.0, -1.0).catchable


def test_grid_csv_cache_and_resume(tmp_path, monkeypatch):
    rows = compute_ceiling(tmp_path, grid=SMALL, rules=["eq15", "free"], env_kwargs={"p_y0_range": (0, 0)},
                           workers=1, progress=False)
    with (tmp_path / "ceiling.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert tuple(table[0]) == CSV_COLUMNS and len(table) == 2 * 18
    typed = read_ceiling(tmp_path / "ceiling.csv")
    for row, cell in zip(typed[:18], parse_grid(SMALL).cells):
        direct = catchable(CONFIG, *cell)
        assert (row["p_z0"], row["p_x0"], row["v_bz"]) == cell and row["rules"] == "eq15"
        assert row["catchable"] == direct.catchable
        assert row["earliest_catch_time"] == direct.earliest_catch_time
    calls = []
    monkeypatch.setattr(CeilingChunk, "run", lambda *a: calls.append(a) or [])
    again = compute_ceiling(tmp_path, grid=SMALL, rules=["eq15", "free"], env_kwargs={"p_y0_range": (0, 0)},
                            workers=1, progress=False)
    assert calls == [] and again == rows


def test_cell_p_y0_is_the_seeded_episode_draw(tmp_path):
    rows = compute_ceiling(tmp_path, grid=SMALL, rules=["free"], seed=3, workers=1, progress=False)
    env = BallCatchEnv()
    for c, (row, cell) in enumerate(zip(rows, parse_grid(SMALL).cells)):
        _, info = env.reset(seed=3 * 1_000_000 + c, options=dict(zip(("p_z0", "p_x0", "v_bz"), cell)))
        assert row["seed"] == 3 * 1_000_000 + c and row["p_y0"] == info["p_y0"]
    assert len({r["p_y0"] for r in rows}) > 1


def test_cli(tmp_path, capsys):
    assert ceiling_main(["--grid", SMALL, "--rules", "eq15", "--env-kwargs", "p_y0_range=(0,0)",
                         "--out", str(tmp_path), "--workers", "1", "--no-progress"]) == 0
    assert "catchable" in capsys.readouterr().out and (tmp_path / "ceiling.csv").is_file()
    assert ceiling_main(["--grid", SMALL, "--rules", "eq16", "--out", str(tmp_path)]) == 2


def run_episodes(controller, grid):
    """One episode per cell on the vector env; returns (caught, caught within eq. 15) per cell."""
    cells = np.array(grid.cells)
    env = BallCatchVectorEnv(num_envs=len(cells), p_y0_range=(0.0, 0.0), use_numba=False)
    obs, _ = env.reset(seed=0, options={"p_z0": cells[:, 0], "p_x0": cells[:, 1], "v_bz": cells[:, 2]})
    active = np.ones(len(cells), dtype=bool)
    caught, clean = np.zeros(len(cells), bool), np.zeros(len(cells), bool)
    controller.reset()
    for t in range(env.max_episode_steps):
        idx = np.flatnonzero(active)
        actions = np.zeros((len(cells), 3), dtype=np.float32)
        actions[idx], _ = controller.predict(obs[idx], episode_start=np.full(len(idx), t == 0))
        obs, _, term, trunc, info = env.step(actions)
        ended = idx[(term | trunc)[idx]]
        caught[ended] = info["is_success"][ended]
        clean[ended] = info["is_success"][ended] & (info["constraint_violations"][ended] == 0)
        active[ended] = False
        if not active.any():
            break
    return caught, clean


def test_no_controller_catches_where_the_ceiling_says_impossible():
    grid = parse_grid("p_z0=-4:4:5,p_x0=-3:3:3,v_bz=0:6:2")
    eq15 = np.array([catchable(CONFIG, *c).catchable for c in grid.cells])
    free = np.array([catchable(CONFIG, *c, rules="free").catchable for c in grid.cells])
    model = BallCatchVectorEnv(num_envs=1, p_y0_range=(0.0, 0.0)).model
    totals = {}
    for name, ctrl in (("lqr", LQRController(model)), ("mpc", MPCController(model)),
                       ("intercept", InterceptMPC(model))):
        caught, clean = run_episodes(ctrl, grid)
        assert not np.any(caught & ~free), name
        assert not np.any(clean & ~eq15), name
        totals[name] = int(clean.sum())
    assert totals["intercept"] == int(eq15.sum()) > totals["mpc"] > 0
