"""The success map end to end: grids, env kwargs, outputs, episodes, plants, the CLI."""

from __future__ import annotations

import json
import math

import bench_policies
import numpy as np
import pytest
from map_helpers import REQUIRED, SMALL, TINY, check_available, read_csv, run, untimed

from ballcatch_env import BallCatchEnv
from benchmarks.success_map import (
    COLUMNS,
    CSV_COLUMNS,
    PRESETS,
    main,
    parse_env_kwargs,
    parse_grid,
    seed_of,
)
from controllers import LQRController


# ------------------------------------------------------------------ grid parsing
def test_paper_preset_is_the_authors_grid():
    g = parse_grid("paper")
    assert g.name == "paper"
    assert g.p_z0.values.tolist() == list(range(-8, 9, 2))
    assert g.p_x0.values.tolist() == list(range(-8, 9, 2))
    assert g.v_bz.values.tolist() == list(range(-2, 11, 2))  # relative v_z0 in {-10, ..., 2}
    assert g.n_cells == len(g.cells) == 567


def test_default_preset_parses_and_round_trips():
    g = parse_grid("default")
    assert g.name == "default" and g.n_cells == len(g.cells)
    again = parse_grid(g.spec())
    assert again.cells == g.cells and again.name == "custom"
    for name in PRESETS:
        assert parse_grid(name).n_cells > 0


def test_explicit_spec_any_order_ends_included_and_cell_order():
    g = parse_grid(" v_bz=1:1:1 , p_x0=-1:1:3,p_z0=0:2.5:2")
    assert g.p_x0.values.tolist() == [-1.0, 0.0, 1.0]
    assert g.p_z0.values.tolist() == [0.0, 2.5]
    assert g.v_bz.values.tolist() == [1.0]
    assert g.shape == (1, 2, 3)
    cells = g.cells
    assert cells[0] == (0.0, -1.0, 1.0) and cells[1] == (0.0, 0.0, 1.0) and cells[3] == (2.5, -1.0, 1.0)
    for i, (z, x, v) in enumerate(cells):
        iv, iz, ix = g.index(i)
        assert (g.v_bz.values[iv], g.p_z0.values[iz], g.p_x0.values[ix]) == (v, z, x)
    assert parse_grid("p_z0=-1e0:+1.:3,p_x0=.5:.5:1,v_bz=0:0:1").p_z0.values.tolist() == [-1, 0, 1]


@pytest.mark.parametrize("spec", [
    "", "nope", "paper2",
    "p_z0=0:1:2,p_x0=0:1:2",                      # missing v_bz
    "p_z0=0:1:2,p_x0=0:1:2,v_bz=0:1:2,p_z0=0:1:2",  # duplicate
    "p_z0=0:1:2,p_x0=0:1:2,v_by=0:1:2",            # unknown axis
    "p_z0=0:1:0,p_x0=0:1:2,v_bz=0:1:2",            # NUM 0
    "p_z0=0:1:2.5,p_x0=0:1:2,v_bz=0:1:2",          # NUM not an integer
    "p_z0=0:1:-2,p_x0=0:1:2,v_bz=0:1:2",           # negative NUM
    "p_z0=1:0:2,p_x0=0:1:2,v_bz=0:1:2",            # START > STOP
    "p_z0=0:1:1,p_x0=0:1:2,v_bz=0:1:2",            # one value, two ends
    "p_z0=1:1:3,p_x0=0:1:2,v_bz=0:1:2",            # several values, one end
    "p_z0=0:1,p_x0=0:1:2,v_bz=0:1:2",              # two fields
    "p_z0=a:1:2,p_x0=0:1:2,v_bz=0:1:2",            # not a number
    "p_z0=0:inf:2,p_x0=0:1:2,v_bz=0:1:2",
    "p_z0=0:1:2,,p_x0=0:1:2,v_bz=0:1:2",
    "p_z0=0:1:5000,p_x0=0:1:2,v_bz=0:1:2",         # too many values
])
def test_bad_grid_specs_raise_value_error(spec):
    with pytest.raises(ValueError):
        parse_grid(spec)


def test_grid_spec_must_be_a_string():
    with pytest.raises(TypeError):
        parse_grid(3)


def test_env_kwargs_parsing():
    kw = parse_env_kwargs("obs_noise_std=0.01, p_y0_range=(-0.2, 0.2),constraints=paper")
    assert kw == {"obs_noise_std": 0.01, "p_y0_range": (-0.2, 0.2), "constraints": "paper"}
    assert parse_env_kwargs(None) == {} and parse_env_kwargs(" ") == {}
    for bad in ("dt", "=1", "dt=0.1,dt=0.2", "p_y0_range=(0,1", "1x=2"):
        with pytest.raises(ValueError):
            parse_env_kwargs(bad)


@pytest.mark.parametrize("kwargs, exc", [
    ({"controllers": []}, ValueError),
    ({"controllers": "lqr"}, TypeError),
    ({"controllers": ["lqr", "lqr"]}, ValueError),
    ({"controllers": ["pid"]}, ValueError),
    ({"dynamics": ["quadratic"]}, ValueError),
    ({"dynamics": "linear"}, TypeError),
    ({"episodes_per_cell": 0}, ValueError),
    ({"seed": -1}, ValueError),
    ({"env_kwargs": {"dynamics": "linear"}}, ValueError),
    ({"env_kwargs": {"catch_radius": -1.0}}, ValueError),
    ({"env_kwargs": {"no_such_field": 1}}, TypeError),
    ({"grid": "p_z0=-30:0:2,p_x0=0:1:2,v_bz=0:0:1"}, ValueError),  # past the failure bound
    ({"chunk_cells": 0}, ValueError),
    ({"executor": "dask"}, ValueError),
    ({"workers": 0}, ValueError),
])
def test_bad_benchmark_arguments_raise_before_running(tmp_path, kwargs, exc):
    with pytest.raises(exc):
        run(tmp_path / "out", **kwargs)
    assert not (tmp_path / "out" / "episodes.csv").exists()


# ------------------------------------------------------------------ end to end
def test_tiny_map_outputs(tmp_path):
    out = tmp_path / "tiny"
    res = run(out, controllers=["lqr", "bench_policies:make_lqr"], episodes_per_cell=2, seed=3)
    rows = read_csv(out / "episodes.csv")
    assert list(rows[0]) == CSV_COLUMNS and set(REQUIRED) <= set(rows[0])
    assert len(rows) == 2 * 4 * 2
    assert {r["controller"] for r in rows} == {"lqr", "bench_policies:make_lqr"}
    # seeds: recorded, derived from the base seed and the cell/episode index
    first = [r for r in rows if r["controller"] == "lqr"]
    assert [int(r["seed"]) for r in first] == [seed_of(3, c, e, 2) for c in range(4) for e in range(2)]
    for r in rows:
        assert r["success"] in ("0", "1")
        if r["success"] == "1":
            assert float(r["catch_time"]) > 0 and float(r["min_distance"]) <= 0.1
            assert r["outcome"] == "caught"
        else:
            assert math.isnan(float(r["catch_time"])) and float(r["min_distance"]) > 0.1
        assert float(r["compute_ms_max"]) >= float(r["compute_ms_mean"]) > 0
        assert int(r["fallbacks"]) == 0 and 1 <= int(r["steps"]) <= 30
    # the plug-in is the same LQR: identical episodes
    plug = [r for r in rows if r["controller"] != "lqr"]
    anon = lambda rs: untimed([{**r, "controller": ""} for r in rs])  # noqa: E731
    assert anon(first) == anon(plug)
    assert 0 < sum(int(r["success"]) for r in first) < len(first)  # the tiny grid is not trivial

    summary = json.loads((out / "summary.json").read_text())
    assert summary["grid"]["spec"] == parse_grid(TINY).spec()
    assert summary["episodes_per_cell"] == 2 and summary["seed"] == 3
    assert "numpy" in summary["versions"] and "gymnasium" in summary["versions"]
    by = {r["controller"]: r for r in summary["results"]}
    assert by["lqr"]["cells"] == 4 and by["lqr"]["episodes"] == 8
    assert by["lqr"]["successes"] == sum(int(r["success"]) for r in first)
    assert by["lqr"]["success_rate"] == pytest.approx(by["lqr"]["successes"] / 8)
    clean = sum(r["success"] == "1" and r["constraint_violations"] == "0" for r in first)
    assert by["lqr"]["clean_successes"] == clean <= by["lqr"]["successes"]
    caught = [float(r["catch_time"]) for r in first if r["success"] == "1"]
    assert by["lqr"]["mean_catch_time"] == pytest.approx(np.mean(caught))
    for name in ("success_map_linear.png", "success_diff_linear.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert res.files["map_linear"] == out / "success_map_linear.png"


def test_episodes_match_single_env_rollouts(tmp_path):
    """The batched chunk runner reproduces hand-run single-env episodes exactly."""
    res = run(tmp_path / "m", grid=SMALL, episodes_per_cell=2, seed=5, chunk_cells=4,
              env_kwargs={"obs_noise_std": 0.01})
    assert 0 < sum(r["success"] for r in res.rows) < len(res.rows)
    env = BallCatchEnv(obs_noise_std=0.01)
    lqr = LQRController(env.model)
    for r in res.rows:
        obs, info = env.reset(seed=r["seed"], options={k: r[k] for k in ("p_z0", "p_x0", "v_bz")})
        assert info["p_y0"] == r["p_y0"]
        dmin, steps = np.inf, 0
        while True:
            obs, _, term, trunc, info = env.step(lqr.predict(obs)[0])
            steps += 1
            dmin = min(dmin, info["distance"])
            if term or trunc:
                break
        assert r["success"] == int(info["is_success"]) and r["steps"] == steps
        assert r["min_distance"] == pytest.approx(dmin, rel=1e-12)
        assert r["constraint_violations"] == info["constraint_violations"]
        if info["is_success"]:
            assert r["catch_time"] == pytest.approx(info["catch_time"], rel=1e-12)
            assert r["catch_speed"] == pytest.approx(info["catch_speed"], rel=1e-12)


def test_nonlinear_and_both_plants(tmp_path):
    res = run(tmp_path / "nl", grid=SMALL, dynamics=["linear", "nonlinear"])
    assert {r["dynamics"] for r in res.rows} == {"linear", "nonlinear"}
    assert len(res.rows) == 2 * 18
    lin = [r["success"] for r in res.rows if r["dynamics"] == "linear"]
    nl = [r["success"] for r in res.rows if r["dynamics"] == "nonlinear"]
    assert lin != nl  # the plants differ
    assert {(r["controller"], r["dynamics"]) for r in res.summary["results"]} == {
        ("lqr", "linear"), ("lqr", "nonlinear")}
    assert (tmp_path / "nl" / "success_map_nonlinear.png").is_file()


# ------------------------------------------------------------------ CLI
def test_cli_runs_and_reports(tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(["--grid", TINY, "--controllers", "lqr", "--policy", "bench_policies:make_lqr",
                 "--dynamics", "linear,nonlinear", "--episodes-per-cell", "2", "--out", str(out),
                 "--workers", "1", "--no-progress", "--env-kwargs", "p_y0_range=(-0.1,0.1)"])
    assert code == 0
    text = capsys.readouterr().out
    assert "lqr" in text and "nonlinear" in text and "bench_policies:make_lqr" in text
    rows = read_csv(out / "episodes.csv")
    assert len(rows) == 2 * 2 * 4 * 2
    assert all(abs(float(r["p_y0"])) <= 0.1 for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_kwargs"] == {"p_y0_range": [-0.1, 0.1]}
    assert main(["--grid", TINY, "--controllers", "lqr", "--out", str(out), "--workers", "1",
                 "--no-progress", "--dynamics", "linear,nonlinear", "--episodes-per-cell", "2",
                 "--policy", "bench_policies:make_lqr", "--env-kwargs", "p_y0_range=(-0.1,0.1)"]) == 0
    out_text = capsys.readouterr().out
    # 2 controllers x 2 plants x 4 cells x 2 episodes, all 4 grid cells complete
    assert "0 chunk(s) run; reused 32 of 32 episode(s), 4 of 4 cell(s) complete" in out_text


def test_cli_default_controllers_leave_out_unavailable_ones(tmp_path, capsys):
    assert main(["--grid", TINY, "--out", str(tmp_path / "d"), "--workers", "1", "--no-progress",
                 "--no-plots"]) == 0
    captured = capsys.readouterr()
    ran = {r["controller"] for r in read_csv(tmp_path / "d" / "episodes.csv")}
    assert "lqr" in ran
    for spec in ("mpc", "ppo"):
        try:
            check_available(spec)
            assert spec in ran
        except ImportError:
            assert spec not in ran and f"leaving out {spec}" in captured.err


def test_cli_chunk_failure_exits_1(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(bench_policies.CRASH_ENV, "1.0")
    assert main(["--grid", TINY, "--controllers", "bench_policies:crashing", "--chunk-cells", "1",
                 "--out", str(tmp_path / "f"), "--workers", "1", "--no-progress"]) == 1
    assert "rerun resumes" in capsys.readouterr().err
    assert len(list((tmp_path / "f" / "cells").glob("*.csv"))) == 2  # the p_x0 = 0 cells


@pytest.mark.parametrize("argv", [["--grid", "p_z0=1:0:2"], ["--controllers", "pid"],
                                  ["--env-kwargs", "dt"], ["--controllers", ""]])
def test_cli_bad_input_exits_2(tmp_path, capsys, argv):
    assert main([*argv, "--out", str(tmp_path / "bad"), "--no-progress", "--workers", "1"]) == 2
    assert "error" in capsys.readouterr().err


def test_columns_are_complete():
    assert set(REQUIRED) <= set(COLUMNS) and "cell_key" not in CSV_COLUMNS
