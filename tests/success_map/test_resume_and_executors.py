"""Resuming, determinism and the executors (in-process, local processes, Ray)."""

from __future__ import annotations

import json
import math

import bench_policies
import numpy as np
import pytest
from map_helpers import SMALL, TINY, interrupt_after, read_csv, run, untimed

from ballcatch_env import BallCatchConfig
from benchmarks.success_map import (
    ChunkFailures,
    ResultStore,
    parse_spec,
)
from benchmarks.success_map import workers as workers_module


# ------------------------------------------------------------------ resume
def test_resume_after_crash_skips_finished_chunks(tmp_path, monkeypatch):
    spec = "bench_policies:crashing"
    full = run(tmp_path / "full", grid=SMALL, controllers=[spec], chunk_cells=2, episodes_per_cell=2)
    n_chunks = math.ceil(18 / 2)
    assert full.chunks_run == n_chunks

    out = tmp_path / "crashed"
    monkeypatch.setenv(bench_policies.CRASH_ENV, "0.5")  # the 6 cells with p_x0 = 0.5 crash
    with pytest.raises(ChunkFailures) as info:
        run(out, grid=SMALL, controllers=[spec], chunk_cells=2, episodes_per_cell=2)
    failed = len(info.value.failures)
    assert 0 < failed < n_chunks
    assert not (out / "episodes.csv").exists()
    stored = ResultStore(out).load()
    assert len(list((out / "cells").glob("*.csv"))) == n_chunks - failed
    assert all(r["p_x0"] != 0.5 for rows in stored.values() for r in rows)

    monkeypatch.delenv(bench_policies.CRASH_ENV)
    resumed = run(out, grid=SMALL, controllers=[spec], chunk_cells=2, episodes_per_cell=2)
    assert resumed.chunks_run == failed
    assert resumed.cells_reused == 18 - sum(len(c.cells) for c, _ in info.value.failures)
    assert untimed(read_csv(out / "episodes.csv")) == untimed(read_csv(tmp_path / "full" / "episodes.csv"))
    # a third run reuses everything
    before = read_csv(out / "episodes.csv")
    again = run(out, grid=SMALL, controllers=[spec], chunk_cells=2, episodes_per_cell=2)
    assert again.chunks_run == 0 and again.cells_reused == 18
    assert read_csv(out / "episodes.csv") == before  # timings included: nothing was recomputed


def test_interrupt_keeps_finished_chunks(tmp_path):
    out = tmp_path / "int"
    with pytest.raises(KeyboardInterrupt):
        run(out, grid=SMALL, chunk_cells=4, on_chunk_done=interrupt_after(3))
    assert len(list((out / "cells").glob("*.csv"))) == 3
    assert not list((out / "cells").glob(".*tmp"))  # no partial files
    resumed = run(out, grid=SMALL, chunk_cells=4)
    assert resumed.chunks_run == math.ceil(18 / 4) - 3 and resumed.cells_reused == 12


def test_changed_config_does_not_reuse_cells(tmp_path):
    out = tmp_path / "cfg"
    base = run(out, grid=SMALL)
    assert base.chunks_run > 0
    for kw in ({"env_kwargs": {"catch_radius": 0.2}}, {"seed": 1}, {"episodes_per_cell": 2},
               {"dynamics": ["nonlinear"]}):
        res = run(out, grid=SMALL, **kw)
        assert res.cells_reused == 0, kw
    bigger = run(out, grid=SMALL, env_kwargs={"catch_radius": 0.2})
    assert bigger.chunks_run == 0
    wide = [r["success"] for r in bigger.rows]
    assert sum(wide) >= sum(r["success"] for r in base.rows)
    # unchanged config after all that: still fully reused, same results
    again = run(out, grid=SMALL)
    assert again.chunks_run == 0 and untimed(again.rows) == untimed(base.rows)


def test_changed_plugin_code_does_not_reuse_cells(tmp_path, monkeypatch):
    src = tmp_path / "src"
    src.mkdir()
    module = src / "bench_tmp_plugin.py"
    module.write_text("from controllers import LQRController as make\n")
    monkeypatch.syspath_prepend(str(src))
    out = tmp_path / "out"
    assert run(out, controllers=["bench_tmp_plugin:make"]).cells_reused == 0
    assert run(out, controllers=["bench_tmp_plugin:make"]).cells_reused == 4
    module.write_text("from controllers import LQRController as make  # edited\n")
    assert run(out, controllers=["bench_tmp_plugin:make"]).cells_reused == 0


# ------------------------------------------------------------------ determinism, executors
def test_same_seed_same_csv_other_seed_other_draws(tmp_path):
    kw = {"grid": SMALL, "episodes_per_cell": 2, "env_kwargs": {"obs_noise_std": 0.05}}
    a = run(tmp_path / "a", seed=7, **kw)
    b = run(tmp_path / "b", seed=7, chunk_cells=5, **kw)  # other chunking: same episodes
    c = run(tmp_path / "c", seed=8, **kw)
    csv_a, csv_b = (untimed(read_csv(tmp_path / d / "episodes.csv")) for d in "ab")
    assert csv_a == csv_b
    assert [r["p_y0"] for r in a.rows] != [r["p_y0"] for r in c.rows]
    assert [r["seed"] for r in a.rows] != [r["seed"] for r in c.rows]
    assert len(b.rows) == len(a.rows) == 36


def test_process_pool_matches_inline(tmp_path):
    kw = {"grid": SMALL, "controllers": ["lqr", "bench_policies:make_lqr"], "chunk_cells": 3}
    inline = run(tmp_path / "one", workers=1, **kw)
    pooled = run(tmp_path / "two", workers=2, **kw)
    assert pooled.chunks_run == inline.chunks_run == 12
    assert untimed(pooled.rows) == untimed(inline.rows)
    assert run(tmp_path / "two", workers=2, **kw).chunks_run == 0  # resumes with a pool, too


def _chunk(n_cells: int, episodes: int = 1):
    from benchmarks.success_map import Chunk

    return Chunk(BallCatchConfig(), tuple((i, 0.0, 0.0, 3.0) for i in range(n_cells)),
                 tuple(tuple(range(i * episodes, (i + 1) * episodes)) for i in range(n_cells)),
                 tuple(f"k{i}" for i in range(n_cells)), controller=parse_spec("lqr"))


def test_take_piece_cuts_the_tail_finer_and_loses_no_cell():
    from collections import deque

    from benchmarks.success_map.executors import MIN_PIECE_EPISODES, take_piece

    queue = deque([_chunk(64) for _ in range(6)])
    pieces = []
    while queue:
        pieces.append(take_piece(queue, workers=2, back=len(pieces) % 2 == 1))
    sizes = [len(p.cells) for p in pieces]
    assert sizes[:2] == [64, 64]  # whole chunks while plenty is queued
    assert min(sizes) >= MIN_PIECE_EPISODES and sizes[-1] < 32  # small pieces at the end
    assert sum(sizes) == 6 * 64
    for p in pieces:  # each cell keeps its seeds and key
        assert all(k == f"k{c[0]}" and s == (c[0],) for c, s, k in zip(p.cells, p.seeds, p.keys))
    # several episodes per cell: the smallest piece still holds MIN_PIECE_EPISODES episodes
    queue = deque([_chunk(16, episodes=4)])
    piece = take_piece(queue, workers=8)
    assert piece.n_episodes == MIN_PIECE_EPISODES and len(queue[0].cells) == 14
    queue = deque([_chunk(3)])
    assert len(take_piece(queue, workers=2).cells) == 3 and not queue  # too small to cut


def test_pieces_of_cut_chunks_match_inline_and_resume(tmp_path):
    kw = {"grid": "p_z0=-2:2:6,p_x0=-1:1:4,v_bz=3:3:1", "controllers": ["lqr"], "chunk_cells": 20}
    inline = run(tmp_path / "one", workers=1, **kw)
    pooled = run(tmp_path / "two", workers=2, **kw)
    assert inline.chunks_run == 2 and pooled.chunks_run > 2  # the 20-cell chunk was cut
    assert untimed(pooled.rows) == untimed(inline.rows)
    assert run(tmp_path / "two", workers=2, **kw).chunks_run == 0


def test_heatmaps_drawn_by_the_pool(tmp_path, assert_png):
    res = run(tmp_path / "p", workers=2, controllers=["lqr", "bench_policies:make_lqr"], chunk_cells=1)
    for name in ("map_linear", "diff_linear"):
        assert_png(res.files[name], min_colours=10)
    assert json.loads((tmp_path / "p" / "summary.json").read_text())["run"]["workers"] == 2


def test_pool_close_after_release_waits_for_the_processes():
    import os

    from benchmarks.success_map.executors import LocalPool

    pool = LocalPool(2, [])
    pid = pool.submit(os.getpid).result()
    assert pid != os.getpid()
    pool.release()
    pool.release()  # idempotent
    pool.close()
    with pytest.raises(ProcessLookupError):  # exited and reaped
        os.kill(pid, 0)


def test_warm_up_hands_its_terminal_set_to_this_process(monkeypatch):
    import time

    from ballcatch_env import linear_model
    from benchmarks.success_map.executors import LocalPool

    sets_module = workers_module.set_cache()
    cache = workers_module.ControllerCache()
    monkeypatch.setattr(workers_module, "CACHE", cache)
    mpc, config = parse_spec("mpc").resolve(), BallCatchConfig()
    pool = LocalPool(2, [(mpc, config)])
    try:
        deadline = time.monotonic() + 120
        while not cache.pending_sets and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        pool.close()
    assert cache.pending_sets
    sets_module.clear_admissible_sets()
    handed = cache.pending_sets
    shared = cache.get(mpc, config)._shortcut_set  # adopts the handed-over sets first
    assert not cache.pending_sets
    assert len(sets_module.cached_admissible_sets()) == handed  # built from them: nothing computed here
    sets_module.clear_admissible_sets()
    from controllers import MPCController

    fresh = MPCController(linear_model(config))._shortcut_set
    np.testing.assert_array_equal(shared.H, fresh.H)
    np.testing.assert_array_equal(shared.h, fresh.h)


def test_heatmaps_drawn_here_when_the_pool_broke(tmp_path, monkeypatch):
    from concurrent.futures.process import BrokenProcessPool

    from benchmarks.success_map.executors import LocalPool

    def broken(self, fn, *args):
        raise BrokenProcessPool("a worker died")

    monkeypatch.setattr(LocalPool, "submit", broken)
    res = run(tmp_path / "b", workers=2, controllers=["lqr", "bench_policies:make_lqr"], chunk_cells=1)
    assert res.files["map_linear"].is_file() and res.files["diff_linear"].is_file()


def test_cli_entry_point_relays_the_status_and_freezes_the_heap(monkeypatch, capsys):
    import gc

    from benchmarks.success_map import cli

    monkeypatch.setattr("sys.argv", ["ballcatch-benchmark", "--grid", "p_z0=1:0:2"])
    try:
        assert cli() == 2
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
    assert "grid" in capsys.readouterr().err


def test_interrupt_with_worker_processes_keeps_finished_chunks(tmp_path):
    out = tmp_path / "int2"
    with pytest.raises(KeyboardInterrupt):
        run(out, grid=SMALL, chunk_cells=2, workers=2, on_chunk_done=interrupt_after(2))
    assert len(list((out / "cells").glob("*.csv"))) == 2
    assert run(out, grid=SMALL, chunk_cells=2, workers=2).chunks_run == 9 - 2


def test_ray_executor_on_local_ray(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        res = run(tmp_path / "ray", grid=TINY, controllers=["lqr", "bench_policies:make_lqr"],
                  chunk_cells=2, executor="ray")
        assert ray.is_initialized()  # an existing Ray is left running
    finally:
        ray.shutdown()
    inline = run(tmp_path / "inline", grid=TINY, controllers=["lqr", "bench_policies:make_lqr"],
                 chunk_cells=2)
    assert res.chunks_run == 4
    assert untimed(res.rows) == untimed(inline.rows)
    assert res.summary["run"]["executor"] == "ray"
