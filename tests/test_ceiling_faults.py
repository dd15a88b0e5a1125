"""The ceiling job's faults: a stored row missing a field, concurrent runs into one OUT, the
result files' mode, --workers beyond the cores, --out FILE, and how its CLI ends on SIGINT and
SIGTERM (130 / 143, the resume line, no worker left)."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from processes import children, gone_within

import benchmarks.success_map.ceiling_job as job_module
from benchmarks.ceiling.__main__ import main as ceiling_main
from benchmarks.figures.cli import main as figures_main
from benchmarks.success_map.store import OutputBusy, OutputLock

SMALL = "p_z0=-2:2:3,p_x0=-1:1:3,v_bz=0:4:2"
KW = {"grid": SMALL, "rules": ["eq15"], "env_kwargs": {"p_y0_range": (0, 0)}, "workers": 1, "progress": False}


def test_a_stored_row_missing_a_field_is_recomputed(tmp_path, caplog):
    rows = job_module.compute_ceiling(tmp_path, **KW)
    files = sorted((tmp_path / "ceiling_cells").glob("*.csv"))
    head, *rest = files[0].read_text().splitlines(keepends=True)
    i = head.rstrip("\n").split(",").index("bound")
    files[0].write_text(",".join(c for j, c in enumerate(head.rstrip("\n").split(",")) if j != i) + "\n"
                        + "".join(rest))
    again = job_module.compute_ceiling(tmp_path, **KW)  # was: KeyError on every rerun
    assert again == rows
    assert "damaged result file" in caplog.text and "recomputed" in caplog.text
    assert ceiling_main(["--grid", SMALL, "--rules", "eq15", "--env-kwargs", "p_y0_range=(0,0)",
                         "--out", str(tmp_path), "--workers", "1", "--no-progress"]) == 0


def test_a_second_run_into_the_same_out_is_refused_while_one_runs(tmp_path):
    with OutputLock(tmp_path, job_module.LOCK_NAME):
        with pytest.raises(OutputBusy):
            job_module.compute_ceiling(tmp_path, **KW)
    with OutputLock(tmp_path):  # the success map's own lock (ballcatch-benchmark --ceiling) is apart
        job_module.compute_ceiling(tmp_path, **KW)


def test_result_files_get_the_umasks_mode_through_unique_temporary_files(tmp_path, monkeypatch):
    names = []
    real = job_module.atomic_write
    monkeypatch.setattr(job_module, "atomic_write", lambda p, t: names.append(Path(p).name) or real(p, t))
    old = os.umask(0o022)
    try:
        job_module.compute_ceiling(tmp_path, **KW)
    finally:
        os.umask(old)
    assert "ceiling.csv" in names  # through atomic_write: a unique temporary name, not .ceiling.csv.tmp
    for p in [tmp_path / "ceiling.csv", *(tmp_path / "ceiling_cells").glob("*.csv")]:
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p


def test_workers_are_capped_at_the_cores(tmp_path, monkeypatch, caplog):
    seen = []
    monkeypatch.setattr(job_module, "run_chunks", lambda chunks, store, executor, workers, *a, **k:
                        seen.append(workers))
    monkeypatch.setattr(job_module.ResultStore, "load", lambda self: {})
    with pytest.raises(KeyError):  # nothing computed (the stub): the CSV cannot be assembled
        job_module.compute_ceiling(tmp_path, **{**KW, "workers": 100})
    assert seen == [os.cpu_count() or 1]
    assert "more than the" in caplog.text


def test_out_that_is_a_file_is_one_line(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert ceiling_main(["--grid", SMALL, "--out", str(f), "--workers", "1", "--no-progress"]) == 2
    assert figures_main(["--only", "2", "--out", str(f), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("is not a directory") == 2 and "Traceback" not in err


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_ceiling_run_stops_at_once_and_leaves_no_worker(tmp_path, subprocess_env, sig, status):
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.ceiling", "--grid", "paper", "--rules",
                             "eq15,free", "--out", str(out), "--workers", "2", "--no-progress"],
                            env=subprocess_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline and not list(out.glob("ceiling_cells/*.csv")):
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate(timeout=30)
    kids = children(proc.pid)
    assert kids  # the workers (and multiprocessing's resource tracker)
    t0 = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert time.monotonic() - t0 < 10.0
    assert "rerun the same command to resume" in err and "Traceback" not in err
    assert gone_within(kids, 10.0)


def test_a_closed_stdout_gives_141_without_a_traceback(tmp_path, subprocess_env):
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.ceiling", "--grid", SMALL, "--rules", "eq15",
                             "--out", str(tmp_path / "out"), "--workers", "1", "--no-progress"],
                            env=subprocess_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # `| head -0`: the reader is gone before the report
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert proc.returncode == 141, err
    assert "BrokenPipeError" not in err and "Traceback" not in err
