"""The catches-against-compute figure reads a success-map run's summary.json."""

from __future__ import annotations

import json

import pytest

from benchmarks.figures.catch_compute import catch_points, main, merge_summaries, plot_catch_vs_compute


def _record(controller, dynamics, clean, ms, ceiling=None):
    r = {"controller": controller, "dynamics": dynamics, "cells": 567, "clean_successes": clean,
         "compute_ms_mean": ms}
    if ceiling is not None:
        r["ceiling"] = {"eq15": {"caught": clean, "catchable": ceiling, "share": clean / ceiling}}
    return r


SUMMARY = {"grid": {"spec": "p_z0=-8:8:9,p_x0=-8:8:9,v_bz=-2:10:7"},
           "results": [_record("intercept", "linear", 249, 2.07, 249),
                       _record("distilled", "linear", 54, 0.05),
                       _record("intercept", "nonlinear", 225, 4.7, 229),
                       _record("distilled+filter", "nonlinear", 107, 36.0)]}


def test_points_per_plant_in_run_order():
    pts = catch_points(SUMMARY)
    assert list(pts) == ["linear", "nonlinear"]
    assert [(p.controller, p.clean_successes, p.compute_ms) for p in pts["linear"]] == [
        ("intercept", 249, 2.07), ("distilled", 54, 0.05)]


def test_a_record_without_compute_or_an_empty_run_is_refused():
    bad = {"results": [{"controller": "mpc", "dynamics": "linear", "cells": 1, "clean_successes": 0}]}
    with pytest.raises(ValueError, match="compute_ms_mean"):
        catch_points(bad)
    with pytest.raises(ValueError, match="no results"):
        catch_points({"results": []})


def test_the_cli_draws_into_the_run_directory(tmp_path, capsys):
    (tmp_path / "summary.json").write_text(json.dumps(SUMMARY))
    assert main([str(tmp_path)]) == 0
    png = tmp_path / "catch_vs_compute.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot_catch_vs_compute(SUMMARY, tmp_path / "x" / "f.png").is_file()
    assert main([str(tmp_path / "missing")]) == 2
    assert "error" in capsys.readouterr().err


def test_runs_of_one_grid_merge_and_of_two_grids_are_refused(tmp_path):
    one = {"grid": SUMMARY["grid"], "results": SUMMARY["results"][:2]}
    two = {"grid": SUMMARY["grid"], "results": SUMMARY["results"][2:]}
    assert merge_summaries([one, two])["results"] == SUMMARY["results"]
    with pytest.raises(ValueError, match="different grids"):
        merge_summaries([one, {"grid": {"spec": "p_z0=0:1:2"}, "results": []}])
    for name, s in (("a", one), ("b", two)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps(s))
    assert main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "both.png")]) == 0
    assert (tmp_path / "both.png").is_file()
