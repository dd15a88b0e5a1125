"""Both catch rules side by side: ceilings (the nonlinear bracket), catches, median contact speeds,
the contact-speed CDF (hand-built rows and run directories)."""

from __future__ import annotations

import csv
import json
import math

import pytest

from benchmarks.success_map.chunks import CSV_COLUMNS
from benchmarks.success_map.cli import PRESETS
from benchmarks.success_map.rules_table import contact_speed_cdf, format_rules, main, read_run, rule_summary


def _ep(controller, dynamics, cell, success, speed=math.nan, violations=0):
    return {"controller": controller, "dynamics": dynamics, "cell": cell, "success": int(success),
            "catch_speed": speed, "constraint_violations": violations}


def _ceil(dynamics, cell, catchable, bound):
    return {"dynamics": dynamics, "rules": "eq15", "cell": cell, "catchable": int(catchable), "bound": bound}


EPISODES = [
    _ep("intercept", "linear", 0, True, 1.0), _ep("intercept", "linear", 1, True, 3.0),
    _ep("mpc", "linear", 0, True, 5.0), _ep("mpc", "linear", 1, False),
    _ep("intercept", "nonlinear", 0, True, 4.0), _ep("intercept", "nonlinear", 1, False),
    _ep("mpc", "nonlinear", 1, True, 9.0, violations=2),  # broke eq. 15: not a clean catch
    _ep("mpc", "nonlinear", 2, True, 6.0),
]
CEILING = [_ceil("linear", c, c < 2, "exact") for c in range(4)] + [
    _ceil("nonlinear", c, c < 4, "upper") for c in range(4)]


def test_rule_summary_brackets_the_nonlinear_ceiling():
    lin, nl = rule_summary(EPISODES, CEILING)
    assert (lin["bound"], lin["upper"], lin["lower"], lin["width"]) == ("exact", 2, 2, 0)
    by = {c["controller"]: c for c in lin["controllers"]}
    assert by["intercept"]["caught"] == 2 and by["intercept"]["share"] == 1.0
    assert by["intercept"]["median_speed"] == 2.0 and by["mpc"]["caught"] == 1
    # nonlinear: cells 0 (intercept) and 2 (mpc) caught within eq. 15 of 4 the relaxation allows
    assert (nl["bound"], nl["upper"], nl["lower"], nl["width"]) == ("upper", 4, 2, 2)
    by = {c["controller"]: c for c in nl["controllers"]}
    assert by["mpc"]["caught"] == 1 and by["mpc"]["median_speed"] == 7.5  # speeds of all its catches


def test_format_rules_puts_both_rules_side_by_side(tmp_path, assert_png):
    gentle_eps = [dict(r, success=int(r["success"] and r["catch_speed"] <= 2.0)) for r in EPISODES]
    summaries = {"paper": rule_summary(EPISODES, CEILING), "gentle": rule_summary(gentle_eps, CEILING)}
    table = format_rules(summaries)
    assert "paper: caught/ceiling" in table and "gentle: v_med" in table
    assert "[2, 4] (width 2)" in table and "2 (exact)" in table
    line = next(x for x in table.splitlines() if x.startswith("linear") and "intercept" in x)
    assert "2/2 (100.0%)" in line and "1/2 (50.0%)" in line
    assert_png(contact_speed_cdf(summaries, tmp_path / "cdf.png"), min_colours=10)


def _summary(cap=None, **changes):
    """A run's summary.json, as far as check_pair reads it."""
    s = {"grid": {"spec": "p_z0=-1:0:2,p_x0=0:1:2,v_bz=3:3:1"}, "seed": 0, "episodes_per_cell": 1,
         "dynamics": ["linear", "nonlinear"], "controllers": [{"label": "intercept"}, {"label": "mpc"}],
         "env_config": {d: {"dt": 0.05, "catch_speed_max": cap} for d in ("linear", "nonlinear")}}
    return {**s, **changes}


def _write(out, episodes, ceiling, summary=None):
    out.mkdir()
    (out / "summary.json").write_text(json.dumps(summary or _summary(2.0 if out.name == "gentle" else None)))
    with open(out / "episodes.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS, restval="0")
        w.writeheader()
        w.writerows(episodes)
    with open(out / "ceiling.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["dynamics", "rules", "cell", "catchable", "bound"])
        w.writeheader()
        w.writerows(ceiling)


def test_cli_reads_two_runs(tmp_path, capsys):
    _write(tmp_path / "paper", EPISODES, CEILING)
    _write(tmp_path / "gentle", EPISODES[:2], CEILING)
    assert read_run(tmp_path / "paper")[0][0]["catch_speed"] == 1.0
    assert main([str(tmp_path / "paper"), str(tmp_path / "gentle")]) == 0
    assert "nonlinear" in capsys.readouterr().out
    assert (tmp_path / "gentle" / "rules.txt").is_file()
    assert (tmp_path / "gentle" / "contact_speed_cdf.png").is_file()
    assert "catch_speed_max=2.0" in PRESETS["compare-gentle"]["env_kwargs"]


@pytest.mark.parametrize("paper, gentle, says", [
    (_summary(), _summary(2.0, seed=1), "differ in seed"),
    (_summary(), _summary(2.0, grid={"spec": "paper"}), "differ in grid"),
    (_summary(), _summary(2.0, controllers=[{"label": "lqr"}]), "no controller in common"),
    (_summary(), {**_summary(2.0), "env_config": {d: {"dt": 0.02, "catch_speed_max": 2.0}
                                                  for d in ("linear", "nonlinear")}}, "linear env's dt"),
    (_summary(2.0), _summary(), "without a contact-speed cap"),  # the directories swapped
    (_summary(), _summary(), "without a contact-speed cap"),  # two runs of the paper rule
])
def test_two_runs_that_are_not_one_comparison_are_refused(tmp_path, capsys, paper, gentle, says):
    _write(tmp_path / "paper", EPISODES, CEILING, paper)
    _write(tmp_path / "gentle", EPISODES, CEILING, gentle)
    assert main([str(tmp_path / "paper"), str(tmp_path / "gentle")]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.splitlines()) == 1
    assert not (tmp_path / "gentle" / "rules.txt").exists()


def test_a_controller_of_one_rule_only_shows_a_dash_under_the_other(tmp_path, capsys):
    _write(tmp_path / "paper", EPISODES, CEILING)
    _write(tmp_path / "gentle", [r for r in EPISODES if r["controller"] != "mpc"], CEILING,
           _summary(2.0, controllers=[{"label": "intercept"}]))
    assert main([str(tmp_path / "paper"), str(tmp_path / "gentle")]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("linear") and "mpc" in x)
    assert line.split()[-2:] == ["-", "-"] and "/" in line


def test_a_missing_run_is_one_line(tmp_path, capsys):
    _write(tmp_path / "paper", EPISODES, CEILING)
    assert main([str(tmp_path / "paper"), str(tmp_path / "nowhere")]) == 2
    assert "summary.json missing" in capsys.readouterr().err
