"""``--ceiling``: the ceiling joined with the map, impossible catches, outlines and the gap figure."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
from map_helpers import read_csv, run

from benchmarks.success_map import main, parse_grid
from benchmarks.success_map.ceiling_job import read_ceiling
from benchmarks.success_map.plots import outline_segments
from benchmarks.success_map.summary import format_table
from benchmarks.success_map.vs_ceiling import attach_ceiling, ceiling_masks, clean_catch_maps, gap_cells

# 2 x 3 x 2 cells: catches and misses for every controller, catchable and uncatchable cells
GRID = "p_z0=-0.5:0.5:2,p_x0=-0.6:0.6:3,v_bz=0:3:2"
ALL = ["intercept", "mpc", "lqr", "ppo"]


@pytest.fixture(scope="module")
def ceiling_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ceil")
    res = run(out, grid=GRID, controllers=ALL, dynamics=["linear", "nonlinear"], ceiling=True)
    return out, res


def test_no_controller_catches_where_the_ceiling_says_impossible(ceiling_run):
    out, res = ceiling_run
    ceiling = read_ceiling(out / "ceiling.csv")
    assert len(ceiling) == 12 * 2 * 2
    assert {(r["dynamics"], r["bound"]) for r in ceiling} == {("linear", "exact"), ("nonlinear", "upper")}
    by = {(r["dynamics"], r["rules"], r["cell"]): r for r in ceiling}
    records = {(r["controller"], r["dynamics"]): r for r in res.summary["results"]}
    assert set(records) == {(c, d) for c in ALL for d in ("linear", "nonlinear")}
    for (c, d), rec in records.items():
        assert rec["ceiling"]["caught_where_impossible"] == 0, (c, d)
    # the check itself, from the CSVs: every catch is in a cell its ceiling calls catchable
    for r in read_csv(out / "episodes.csv"):
        key = (r["dynamics"], int(r["cell"]))
        assert float(r["p_y0"]) == by[(*key[:1], "eq15", key[1])]["p_y0"]  # the same start
        if r["success"] == "1":
            assert by[(r["dynamics"], "free", int(r["cell"]))]["catchable"]
            if r["constraint_violations"] == "0":
                assert by[(r["dynamics"], "eq15", int(r["cell"]))]["catchable"]
    # the shares are counts of caught cells over catchable ones
    lin = records[("intercept", "linear")]["ceiling"]
    n_eq15 = sum(by[("linear", "eq15", c)]["catchable"] for c in range(12))
    assert lin["eq15"]["catchable"] == n_eq15 and 0 < lin["eq15"]["caught"] <= n_eq15
    assert lin["eq15"]["share"] == pytest.approx(lin["eq15"]["caught"] / n_eq15)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ceiling"]["linear"]["eq15"] == {"catchable": n_eq15, "bound": "exact"}
    table = (out / "summary.txt").read_text()
    assert "eq.15/ceiling" in table and "impossible" in table
    assert f"{lin['eq15']['caught']}/{n_eq15}" in table


def test_an_impossible_catch_is_counted_and_logged(ceiling_run, caplog):
    out, res = ceiling_run
    ceiling = read_ceiling(out / "ceiling.csv")
    caught = {(r["dynamics"], r["cell"]) for r in res.rows if r["controller"] == "mpc" and r["success"]}
    assert caught
    broken = [{**r, "catchable": False} if (r["dynamics"], r["cell"]) in caught else r for r in ceiling]
    with caplog.at_level(logging.ERROR):
        records = attach_ceiling(res.summary["results"], res.rows, broken)
    mpc = [r for r in records if r["controller"] == "mpc"]
    assert sum(r["ceiling"]["caught_where_impossible"] for r in mpc) >= len(caught)
    assert "ceiling calls uncatchable" in caplog.text


def test_outlines_and_the_gap_figure(ceiling_run, assert_png):
    out, res = ceiling_run
    grid = parse_grid(GRID)
    for d in ("linear", "nonlinear"):
        assert_png(out / f"success_map_{d}.png")
        assert_png(out / f"success_gap_{d}.png", min_colours=10)
    # the gap: catchable within eq15 and caught within eq15 by no controller, from the CSVs alone
    ceiling = read_ceiling(out / "ceiling.csv")
    rows = read_csv(out / "episodes.csv")
    for d in ("linear", "nonlinear"):
        catchable = {r["cell"] for r in ceiling
                     if r["dynamics"] == d and r["rules"] == "eq15" and r["catchable"]}
        clean = {int(r["cell"]) for r in rows if r["dynamics"] == d and r["success"] == "1"
                 and r["constraint_violations"] == "0"}
        typed = [{**r, "cell": int(r["cell"]), "success": int(r["success"]),
                  "constraint_violations": int(r["constraint_violations"])} for r in rows]
        gap = gap_cells(ceiling_masks(ceiling, grid)[(d, "eq15")], clean_catch_maps(typed, grid), ALL, d)
        assert {c for c in range(grid.n_cells) if gap[grid.index(c)]} == catchable - clean
        assert res.summary["ceiling"][d]["eq15_uncaught_by_any"] == len(catchable - clean)


def test_outline_segments_are_the_border_of_the_cells():
    grid = parse_grid("p_z0=0:2:3,p_x0=0:3:4,v_bz=0:0:1")  # 1 m cells
    one = np.zeros((3, 4), dtype=bool)
    one[1, 2] = True
    segs = outline_segments(one, grid)
    assert len(segs) == 4
    xs = sorted({x for seg in segs for x, _ in seg})
    zs = sorted({z for seg in segs for _, z in seg})
    assert xs == [1.5, 2.5] and zs == [0.5, 1.5]
    two = one.copy()
    two[1, 3] = True  # a 2-cell block at the grid's edge: 6 border edges, the shared one left out
    assert len(outline_segments(two, grid)) == 6
    assert outline_segments(np.zeros((3, 4), dtype=bool), grid) == []


def test_cli_ceiling_flag_writes_the_ceiling_and_prints_its_columns(tmp_path, capsys):
    assert main(["--grid", "p_z0=-0.5:0.5:2,p_x0=0:0.3:2,v_bz=3:3:1", "--controllers", "lqr", "--ceiling",
                 "--out", str(tmp_path / "c"), "--workers", "1", "--no-progress", "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "eq.15/ceiling" in text and "all/free ceiling" in text
    assert (tmp_path / "c" / "ceiling.csv").is_file()
    records = json.loads((tmp_path / "c" / "summary.json").read_text())["results"]
    assert "ceiling" not in format_table([{k: v for k, v in r.items() if k != "ceiling"} for r in records])
