"""Every console script of pyproject.toml ends the same way: Ctrl-C 130, SIGTERM 143, each with
its one "interrupted" line and nothing left running, and a stdout that cannot be written (its
reader left, or it was closed) without a traceback.

The scripts are read from pyproject.toml, so a new script fails
:func:`test_every_console_script_has_a_run_here` until it gets a :data:`RUNS` entry.

Ctrl-C is sent as a terminal sends it: SIGINT to the whole process group (the script's workers
included). SIGTERM goes to the script's process alone, as ``kill PID`` sends it.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from processes import alive, descendants, gone_within

ROOT = Path(__file__).resolve().parents[1]


def _scripts() -> dict[str, str]:
    """pyproject.toml's ``[project.scripts]``: name -> ``module:attr`` (tomllib is Python 3.11+)."""
    text = (ROOT / "pyproject.toml").read_text()
    table = re.search(r"^\[project\.scripts\]\n(.*?)(?=^\[|\Z)", text, re.M | re.S)
    assert table, "pyproject.toml has no [project.scripts]"
    return dict(re.findall(r'^\s*"?([\w.-]+)"?\s*=\s*"([^"]+)"', table.group(1), re.M))


SCRIPTS = _scripts()

GRID = "p_z0=-2:2:5,p_x0=-2:2:5,v_bz=2:6:3"  # 75 cells: many seconds of work
TINY = "p_z0=-1:0:2,p_x0=0:1:2,v_bz=3:3:1"  # 4 cells
_TRAIN = ("--set", "n_envs=2", "--set", "n_steps=256", "--set", "batch_size=128", "--set", "n_epochs=2",
          "--set", "eval_freq=512", "--set", "eval_episodes=4", "--set", "policy_kwargs={net_arch: [8, 8]}")


@dataclass(frozen=True)
class Run:
    """How to run one script in the tests; ``{out}`` stands for the run's output directory.

    ``long``: arguments of a run of many seconds that starts worker processes where the script
    has any; ``ready``: a glob under ``{out}`` that matches once that run is at work;
    ``quick``: arguments of a run of a few seconds that prints to stdout at its end;
    ``earlier``: files of an earlier run put into ``{out}`` before the long run, which replaces
    that run whole: none of them may be left with the earlier run's content after an interrupt
    (``ready`` must not be one of them).
    """

    long: tuple[str, ...]
    ready: str
    quick: tuple[str, ...]
    earlier: tuple[str, ...] = ()


RUNS: dict[str, Run] = {
    "ballcatch-benchmark": Run(
        ("--grid", GRID, "--controllers", "mpc", "--chunk-cells", "4", "--workers", "2", "--out", "{out}",
         "--no-progress", "--no-plots"), "cells/*.csv",
        ("--grid", TINY, "--controllers", "lqr", "--workers", "1", "--out", "{out}", "--no-progress",
         "--no-plots")),
    "ballcatch-ceiling": Run(
        ("--grid", "paper", "--rules", "eq15,free", "--workers", "2", "--out", "{out}", "--no-progress"),
        "ceiling_cells/*.csv",
        ("--grid", TINY, "--rules", "eq15", "--workers", "1", "--out", "{out}", "--no-progress")),
    "ballcatch-figures": Run(("--out", "{out}", "--no-progress"), "*.png",
                             ("--only", "4", "--out", "{out}", "--no-progress")),
    "ballcatch-train": Run(("--timesteps", "10000000", "--out", "{out}", "--no-progress", *_TRAIN,
                            "--set", "vec_env=subproc", "--overwrite"), "evaluations.csv",
                           ("--timesteps", "512", "--out", "{out}", "--no-progress", *_TRAIN),
                           earlier=("model.zip", "model_vecnormalize.pkl", "best_model.zip", "run.json",
                                    "progress.csv", "config.yaml")),
}


def _command(name: str, args: tuple[str, ...], out: Path) -> list[str]:
    """What the installed script runs (``module:attr`` called, its result the status), on this
    checkout."""
    module, attr = SCRIPTS[name].split(":")
    code = f"import sys; from {module} import {attr} as entry; sys.argv[0] = {name!r}; sys.exit(entry())"
    return [sys.executable, "-c", code, *(a.replace("{out}", str(out)) for a in args)]


def test_every_console_script_has_a_run_here():
    assert set(RUNS) == set(SCRIPTS), "give each console script of pyproject.toml a RUNS entry"


@pytest.mark.parametrize("name", sorted(SCRIPTS))
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_script_exits_with_the_signals_status_and_leaves_nothing_running(
        tmp_path, subprocess_env, name, sig, status):
    out = tmp_path / "out"
    run = RUNS[name]
    if run.earlier:
        out.mkdir()
        for f in run.earlier:
            (out / f).write_text("earlier run")
    proc = subprocess.Popen(_command(name, run.long, out), env=subprocess_env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while proc.poll() is None and time.monotonic() < deadline and not list(out.glob(run.ready)):
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate(timeout=30)
        time.sleep(0.5)  # inside the next piece of work
        below = descendants(proc.pid)
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # Ctrl-C: the terminal signals the whole foreground group
        else:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == status, err
    assert f"{name}: interrupted" in err and "Traceback" not in err, err
    assert gone_within(below, 10.0), [p for p in below if alive(p)]
    mixed = [f for f in run.earlier if (out / f).is_file() and (out / f).read_bytes() == b"earlier run"]
    assert not mixed, mixed  # a file of the earlier run beside this run's


def _closed(how: str) -> dict:
    if how == "reader left":
        return {"stdout": subprocess.PIPE}
    return {"preexec_fn": lambda: os.close(1)}  # `cmd >&-`: no stdout at all


@pytest.mark.parametrize("name", sorted(SCRIPTS))
@pytest.mark.parametrize("how, status", [("reader left", 141), ("closed", 0)])
def test_a_stdout_that_cannot_be_written_ends_without_a_traceback(tmp_path, subprocess_env, name, how,
                                                                  status):
    out = tmp_path / "out"
    proc = subprocess.Popen(_command(name, RUNS[name].quick, out), env=subprocess_env, stderr=subprocess.PIPE,
                            **_closed(how))
    if proc.stdout is not None:
        proc.stdout.close()  # `| head -c0`: the reader is gone before the script prints
    err = proc.stderr.read().decode()
    proc.wait(timeout=300)
    assert proc.returncode == status, err
    assert "Traceback" not in err and "Error" not in err, err
    assert any(out.iterdir())  # the run itself was done
