"""``--preset compare``: a bundle of flags, explicit flags override it, missing eq15 agents are skipped."""

from __future__ import annotations

import json

import pytest
from map_helpers import read_csv

from benchmarks.success_map import main
from benchmarks.success_map.cli import PRESETS, parse_args

QUICK = "p_z0=-0.5:0.5:2,p_x0=0:0.3:2,v_bz=3:3:1"


def test_the_preset_is_its_flags_and_explicit_flags_override_each():
    args = parse_args(["--preset", "compare"])
    compare = PRESETS["compare"]
    assert (args.grid, args.dynamics, args.env_kwargs, args.ceiling) == (
        "paper", "linear,nonlinear", "p_y0_range=(0,0)", True)
    assert args.implicit_controllers == ["intercept", "mpc", "lqr", "ppo-eq15", "ppo-free", "distilled",
                                         "distilled+filter", "lagrangian", "lagrangian+filter"]
    assert compare["controllers"] == ",".join(args.implicit_controllers)
    args = parse_args(["--preset", "compare", "--grid", "default", "--dynamics", "linear",
                       "--controllers", "mpc", "--env-kwargs", "constraint_mode=terminate"])
    assert (args.grid, args.dynamics, args.env_kwargs, args.ceiling) == (
        "default", "linear", "constraint_mode=terminate", True)
    assert args.implicit_controllers is None and args.controllers == "mpc"
    plain = parse_args([])
    assert (plain.grid, plain.ceiling) == ("default", False)
    assert plain.implicit_controllers == ["mpc", "lqr", "ppo"]


def test_compare_skips_absent_eq15_agents_with_a_warning(tmp_path, capsys, free_agents_only):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "cmp"
    assert main(["--preset", "compare", "--grid", QUICK, "--out", str(out), "--workers", "1",
                 "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "warning: leaving out ppo-eq15" in captured.err and "linear-eq15.zip" in captured.err
    for name in ("distilled", "distilled+filter", "lagrangian", "lagrangian+filter"):
        assert f"warning: leaving out {name}:" in captured.err
    rows = read_csv(out / "episodes.csv")
    assert {r["controller"] for r in rows} == {"intercept", "mpc", "lqr", "ppo-free"}
    assert {r["dynamics"] for r in rows} == {"linear", "nonlinear"}
    assert {float(r["p_y0"]) for r in rows} == {0.0}
    summary = json.loads((out / "summary.json").read_text())
    assert all(r["ceiling"]["caught_where_impossible"] == 0 for r in summary["results"])
    for d in ("linear", "nonlinear"):
        assert (out / f"success_map_{d}.png").is_file() and (out / f"success_gap_{d}.png").is_file()
    assert "eq.15/ceiling" in captured.out


def test_an_explicit_ppo_eq15_without_its_agents_is_an_error(tmp_path, capsys, free_agents_only):
    assert main(["--preset", "compare", "--grid", QUICK, "--controllers", "mpc,ppo-eq15",
                 "--out", str(tmp_path / "x"), "--workers", "1", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "linear-eq15.zip" in err and "error" in err
    assert not (tmp_path / "x" / "cells").exists()


def test_compare_runs_the_shipped_learned_agents_alone_and_filtered(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "cmp_learned"
    assert main(["--preset", "compare", "--grid", QUICK, "--dynamics", "linear", "--out", str(out),
                 "--workers", "1", "--no-progress", "--no-plots"]) == 0
    ran = {r["controller"] for r in read_csv(out / "episodes.csv")}
    assert {"distilled", "distilled+filter", "lagrangian", "lagrangian+filter"} <= ran
    summary = json.loads((out / "summary.json").read_text())
    filtered = [r for r in summary["results"] if r["controller"].endswith("+filter")]
    assert filtered and all(r["clean_successes"] == r["successes"] for r in filtered)
