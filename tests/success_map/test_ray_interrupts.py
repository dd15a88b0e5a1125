"""``ballcatch-benchmark --executor ray`` stopped by SIGTERM or Ctrl-C at any moment: while Ray
starts, just after, and mid-run. Each gives 143 / 130 and the resume line, no Ray stack dump or
check failure, and no Ray process left (gcs_server, raylet, agents, workers).

Slow (a local Ray starts for each case, 20-60 s on a busy machine); skipped without ray. The
"starting" cases skip, saying so, where Ray's start ends before the test sees its processes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from processes import alive, descendants, gone_within

pytest.importorskip("ray", reason="--executor ray needs the optional 'ray' extra")

pytestmark = pytest.mark.slow

GRID = "p_z0=-2:2:9,p_x0=-2:2:9,v_bz=2:6:5"  # 405 cells of MPC: a minute of work on 2 cores
STARTED = "Started a local Ray instance"


def _names(pids: list[int]) -> list[str]:
    names = []
    for p in pids:
        try:
            names.append(Path(f"/proc/{p}/cmdline").read_text().replace("\0", " ")[:80])
        except OSError:
            pass
    return names


def _wait_for(moment: str, proc: subprocess.Popen, err: Path, out: Path) -> None:
    """Until the run is at ``moment``: "starting" (Ray's processes exist, its start has not
    ended), "started" (Ray said it started) or "running" (a chunk is stored)."""
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:
        text = err.read_text()
        if moment == "starting" and STARTED not in text and any("gcs_server" in n for n in
                                                                 _names(descendants(proc.pid))):
            return
        if moment == "starting" and STARTED in text:
            # On a quiet machine Ray's start can end between two polls: that moment was not hit
            # here (the "started" and "running" cases still run); say so, do not pass silently.
            pytest.skip("Ray's start ended before its processes were seen: the 'starting' moment "
                        "cannot be hit on this machine")
        if moment == "started" and STARTED in text:
            return
        if moment == "running" and list(out.glob("cells/*.csv")):
            return
        time.sleep(0.02)
    pytest.fail(f"the run never reached {moment!r}: {proc.poll()=}, stderr {err.read_text()[-2000:]}")


@pytest.mark.parametrize("moment", ["starting", "started", "running"])
@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGTERM", "SIGINT"])
def test_a_ray_run_stops_cleanly_whenever_the_signal_comes(tmp_path, python, subprocess_env, moment, sig,
                                                           status):
    out, err = tmp_path / "out", tmp_path / "stderr"
    cmd = [python, "-m", "benchmarks.success_map", "--grid", GRID, "--controllers", "mpc",
           "--chunk-cells", "4", "--executor", "ray", "--workers", "2", "--out", str(out),
           "--no-progress", "--no-plots"]
    with open(err, "w") as fh:
        proc = subprocess.Popen(cmd, env=subprocess_env, stdout=subprocess.DEVNULL, stderr=fh,
                                start_new_session=True)
    try:
        _wait_for(moment, proc, err, out)
        below = descendants(proc.pid)
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # Ctrl-C reaches the whole group, Ray's processes included
        else:
            proc.send_signal(sig)  # `kill PID`: the driver alone
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    text = err.read_text()
    assert proc.returncode == status, text
    assert "rerun the same command to resume" in text, text
    for bad in ("Traceback", "Check failed", "SIGTERM received", "Fatal Python error"):
        assert bad not in text, text
    left = [p for p in below if alive(p)] if not gone_within(below, 15.0) else []
    assert not left, _names(left)
