"""``intercept+kf`` rows in a noisy, late world do not depend on chunking or the worker count:
each row keeps its own filter (named by handle) and is tightened by its own filter's std, not
by the largest std of the other rows that share its chunk (on the nonlinear plant the rows'
stds differ, and that bound made a row's result depend on its chunk's other cells)."""

from __future__ import annotations

from map_helpers import read_csv, run, untimed

GRID = "p_z0=-1:1:3,p_x0=-3:3:3,v_bz=2:6:2"  # 18 cells, catches and misses on the nonlinear plant
KW = {"grid": GRID, "controllers": ["intercept+kf"], "dynamics": ["nonlinear"],
      "env_kwargs": {"world": "onboard"}, "seed": 4}


def test_intercept_kf_rows_do_not_change_with_chunks_or_workers(tmp_path):
    run(tmp_path / "wide", chunk_cells=18, **KW)
    run(tmp_path / "narrow", chunk_cells=4, **KW)
    run(tmp_path / "pooled", chunk_cells=4, workers=2, **KW)
    want = untimed(read_csv(tmp_path / "wide" / "episodes.csv"))
    assert 0 < sum(r["success"] in ("1", "True") for r in want) < len(want)  # catches and misses
    for name in ("narrow", "pooled"):
        assert untimed(read_csv(tmp_path / name / "episodes.csv")) == want, name
