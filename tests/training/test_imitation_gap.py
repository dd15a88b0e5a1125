"""imitation_gap splits the expert's catches an agent loses into broke-eq. 15 and missed."""

from __future__ import annotations

import csv

import pytest

from benchmarks.training.imitation_gap import imitation_gap, main

FIELDS = ["controller", "cell", "p_z0", "p_x0", "v_bz", "success", "constraint_violations", "min_distance",
          "catch_time"]


def _run(path, controller, rows):
    path.mkdir()
    with open(path / "episodes.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        for cell, (start, success, violations, dist, t) in enumerate(rows):
            w.writerow(dict(zip(FIELDS, [controller, cell, *start, success, violations, dist, t])))
    return path


STARTS = [(0.0, 1.0, 2.0), (-6.0, 2.0, 2.0), (4.0, -5.0, 6.0), (-8.0, 8.0, 6.0)]


def test_the_gap_counts_each_kind_and_band(tmp_path, capsys):
    expert = _run(tmp_path / "e", "intercept", [(s, 1, 0, 0.05, 1.4) for s in STARTS[:3]] +
                  [(STARTS[3], 0, 0, 2.0, "nan")])
    agent = _run(tmp_path / "a", "distilled", [(STARTS[0], 1, 0, 0.05, 1.0), (STARTS[1], 1, 2, 0.05, 1.2),
                                               (STARTS[2], 0, 0, 0.3, "nan"), (STARTS[3], 0, 0, 3.0, "nan")])
    g = imitation_gap(expert, "intercept", agent, "distilled")
    assert (g.expert, g.agent, g.broke_eq15, g.missed) == (3, 1, 1, 1)
    assert g.missed_distance[2] == pytest.approx(0.3)
    assert [b[1:] for b in g.bands] == [(1, 1), (0, 0), (1, 0), (1, 0)]
    assert g.by_v_bz == [(2.0, 2, 1), (6.0, 1, 0)]
    assert main([str(expert), "intercept", str(agent), "distilled"]) == 0
    assert "1 caught but broke eq. 15, 1 missed" in capsys.readouterr().out


def test_runs_of_different_grids_or_a_missing_controller_are_refused(tmp_path):
    expert = _run(tmp_path / "e", "intercept", [(s, 1, 0, 0.05, 1.4) for s in STARTS])
    other = _run(tmp_path / "o", "distilled", [(s, 1, 0, 0.05, 1.4) for s in STARTS[:2]])
    with pytest.raises(ValueError, match="different cells"):
        imitation_gap(expert, "intercept", other, "distilled")
    with pytest.raises(ValueError, match="no episodes"):
        imitation_gap(expert, "mpc", expert, "intercept")
    assert main([str(expert), "intercept", str(tmp_path / "none"), "distilled"]) == 2
