"""The ceiling on the success map's pipeline survives what the map survives: a damaged or torn
chunk file, kill -9 mid-run, a second run on the same --out; its rows do not depend on the
worker count, the chunk size or the executor (local or Ray)."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time

import pytest

from benchmarks.ceiling.__main__ import main as ceiling_main
from benchmarks.success_map.ceiling_job import COLUMNS, LOCK_NAME, STORE_NAME, CeilingChunk, compute_ceiling
from benchmarks.success_map.store import OutputLock, ResultStore

SMALL = "p_z0=-2:2:3,p_x0=-1:1:3,v_bz=0:4:2"
KW = {"grid": SMALL, "rules": ["eq15", "free"], "env_kwargs": {"p_y0_range": (0, 0)}, "workers": 1,
      "progress": False, "chunk_cells": 6}


def _cut_mid_row(text: str) -> str:
    return text[: len(text) // 2]


def _drop_trailer(text: str) -> str:
    return "".join(text.splitlines(keepends=True)[:-1])


def _flip_catchable(text: str) -> str:
    head, first, *rest = text.splitlines(keepends=True)
    i = head.strip().split(",").index("catchable")
    fields = first.rstrip("\n").split(",")
    fields[i] = "0" if fields[i] == "1" else "1"
    return head + ",".join(fields) + "\n" + "".join(rest)


def _counting_runs(monkeypatch) -> list[int]:
    """Patch CeilingChunk.run to record the cells of each chunk it runs."""
    calls: list[int] = []
    real = CeilingChunk.run

    def run(self, stop=None):
        calls.append(len(self.cells))
        return real(self, stop)

    monkeypatch.setattr(CeilingChunk, "run", run)
    return calls


def _garbage(text: str) -> str:
    return "\xff\xfe junk"


@pytest.mark.parametrize("damage", [_cut_mid_row, _drop_trailer, _flip_catchable, _garbage])
def test_a_damaged_chunk_file_is_moved_aside_and_its_cells_recomputed(tmp_path, caplog, monkeypatch, damage):
    first = compute_ceiling(tmp_path, **KW)
    files = sorted((tmp_path / "ceiling_cells").glob("*.csv"))
    assert len(files) == 6  # 2 rule sets x 18 cells in chunks of 6
    victim = files[2]
    victim.write_text(damage(victim.read_text()), encoding="utf-8", errors="surrogateescape")
    calls = _counting_runs(monkeypatch)
    with caplog.at_level(logging.WARNING):
        again = compute_ceiling(tmp_path, **KW)
    assert calls == [6] and again == first
    assert str(victim) in caplog.text and "recomputed" in caplog.text
    aside = list((tmp_path / "ceiling_cells" / "damaged").iterdir())
    assert len(aside) == 1 and aside[0].name.startswith(victim.name)


def test_a_rerun_reuses_every_cell_and_a_changed_config_none(tmp_path, monkeypatch):
    first = compute_ceiling(tmp_path, **KW)
    calls = _counting_runs(monkeypatch)
    assert compute_ceiling(tmp_path, **KW) == first and calls == []
    other = compute_ceiling(tmp_path, **{**KW, "env_kwargs": {"p_y0_range": (0, 0), "catch_radius": 0.12}})
    assert sum(calls) == 36 and len(other) == 36
    assert sum(r["catchable"] for r in other) >= sum(r["catchable"] for r in first)  # a larger sphere


def test_rows_do_not_depend_on_workers_or_chunk_size(tmp_path):
    one = compute_ceiling(tmp_path / "a", **KW)
    two = compute_ceiling(tmp_path / "b", **{**KW, "workers": 2, "chunk_cells": 5})
    assert two == one
    assert (tmp_path / "a" / "ceiling.csv").read_text() == (tmp_path / "b" / "ceiling.csv").read_text()


def test_a_second_run_on_the_same_out_is_refused_in_one_line(tmp_path, capsys):
    with OutputLock(tmp_path, LOCK_NAME):
        assert ceiling_main(["--grid", SMALL, "--rules", "eq15", "--out", str(tmp_path), "--workers", "1",
                             "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "another run" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "ceiling.csv").exists()


def test_a_killed_run_resumes_with_its_finished_chunks(tmp_path, subprocess_env, monkeypatch):
    out = tmp_path / "out"
    grid = "p_z0=-3:3:7,p_x0=-1.5:1.5:7,v_bz=0:6:3"  # 147 cells: 7 chunks of 24 and a rest
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.ceiling", "--grid", grid, "--rules", "eq15",
                             "--env-kwargs", "p_y0_range=(0,0)", "--out", str(out), "--workers", "1",
                             "--no-progress"], env=subprocess_env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 180
    while proc.poll() is None and time.monotonic() < deadline and not list(out.glob("ceiling_cells/*.csv")):
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate(timeout=30)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    stored = len(ResultStore(out, STORE_NAME, COLUMNS).load())
    assert 0 < stored < 147
    calls = _counting_runs(monkeypatch)
    kw = {"grid": grid, "rules": ["eq15"], "env_kwargs": {"p_y0_range": (0, 0)}, "workers": 1,
          "progress": False}
    resumed = compute_ceiling(out, **kw)  # the dead run's lock went with it
    assert sum(calls) == 147 - stored
    assert resumed == compute_ceiling(tmp_path / "fresh", **kw)


def test_ray_executor_gives_the_local_rows(tmp_path):
    ray = pytest.importorskip("ray")
    local = compute_ceiling(tmp_path / "local", **{**KW, "rules": ["eq15"]})
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = compute_ceiling(tmp_path / "ray", **{**KW, "rules": ["eq15"]}, executor="ray")
        assert ray.is_initialized()  # an existing Ray is left running
    finally:
        ray.shutdown()
    assert on_ray == local
