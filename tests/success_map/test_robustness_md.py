"""The docs' robustness tables are written from a sweep's robustness.json, command included."""

from __future__ import annotations

import json

from benchmarks.success_map.robustness_md import main, robustness_markdown, sweep_command


def summary():
    rows = []
    for c, ideal, got in (("intercept", 10, (9, 5)), ("intercept+kf", 10, (10, 8))):
        for level, n in zip((0.0, 0.05), got):
            rows.append({"controller": c, "dynamics": "linear", "field": "position_noise_std", "level": level,
                         "episodes": 12, "caught": n + 1, "caught_eq15": n, "ideal_caught_eq15": ideal,
                         "share_of_ideal": n / ideal, "mean_catch_speed": 3.0, "max_eq15_excess": 0.0})
    ideal = {"grid": {"spec": "p_z0=-1:1:3,p_x0=0:1:2,v_bz=3:3:2"}, "seed": 2, "episodes_per_cell": 1,
             "controllers": [{"spec": "intercept"}, {"spec": "intercept+kf"}], "dynamics": ["linear"],
             "env_kwargs": {"world": "mocap"}}
    return {"field": "position_noise_std", "levels": [0.0, 0.05], "ideal": ideal, "results": rows,
            "run": {"workers": 2, "chunks_run": 3, "wall_time_s": 12.5}}


def test_the_table_holds_each_cell_and_the_command_reruns_the_sweep():
    s = summary()
    md = robustness_markdown(s)
    assert "| intercept+kf | 10 | 10 (11), 100 % | 8 (9), 80 % |" in md
    assert "| intercept | 10 | 9 (10), 90 % | 5 (6), 50 % |" in md
    cmd = sweep_command(s)
    assert cmd.startswith("ballcatch-benchmark --sweep position_noise_std=0,0.05 --grid ")
    assert "--controllers intercept,intercept+kf" in cmd and "--env-kwargs world=mocap" in cmd
    assert "--workers 2" in cmd and "--seed 2" in cmd


def test_main_writes_the_page_and_copies_the_figures(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "robustness.json").write_text(json.dumps(summary()))
    (out / "robustness_linear.png").write_bytes(b"png")
    assert main([str(out), "--into", str(tmp_path / "docs"), "--note", "load 9"]) == 0
    page = (tmp_path / "docs" / "position_noise_std.md").read_text()
    assert "Command: `ballcatch-benchmark --sweep" in page and "load 9" in page and "12 s" in page
    assert (tmp_path / "docs" / "position_noise_std_linear.png").read_bytes() == b"png"
    assert main([str(tmp_path / "missing"), "--into", str(tmp_path / "docs")]) == 1
