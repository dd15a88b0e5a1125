"""Run (or resume) a success map from its :class:`.plan.Plan` and write its outputs.

Outputs in ``out``: ``episodes.csv`` (one row per episode), ``summary.json``, ``summary.txt``,
``results.md`` (the table as markdown with the command and the machine, :mod:`.summary`),
``success_map_<plant>.png``, ``success_diff_<plant>.png`` and ``cells/`` (the resume
store, :mod:`.store`: rerunning the same plan skips finished cells; any change of
controller code, plant, env config, grid cell or seeds gives new keys and reruns them).
With ``ceiling=True`` also ``ceiling.csv`` (and its store ``ceiling_cells/``),
``success_gap_<plant>.png``, the ceiling's catchable cells outlined in the maps and the
ceiling columns in the summary (:mod:`.vs_ceiling`).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from ..files import atomic_write, csv_text
from ..markdown import command_line, machine
from .chunks import CSV_COLUMNS, Chunk, Rows
from .executors import LocalPool, check_executor, compile_env_loops, run_chunks
from .plan import Plan
from .plots import plot_difference_maps, plot_gap_map, plot_success_maps, rate_maps
from .store import OutputLock, ResultStore, check_out, clear_stale, mark_stale
from .summary import format_table, json_default, results_markdown, summarize, versions
from .vs_ceiling import (
    attach_ceiling,
    ceiling_masks,
    ceiling_summary,
    clean_catch_maps,
    compute_plan_ceiling,
    gap_cells,
)

__all__ = ["BenchmarkResult", "Execution", "run_benchmark"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Execution:
    """How a plan runs; results never depend on it.

    Attributes
    ----------
    executor : {"local", "ray"}
    workers : int, optional
        Local workers including this process (default all cores; capped at the core count).
    ray_address : str, optional
        Ray cluster for ``executor="ray"``; default a local Ray started for the run.
    """

    executor: str = "local"
    workers: int | None = None
    ray_address: str | None = None


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` produced.

    Attributes
    ----------
    rows : list of dict
        Episode rows in CSV order (``CSV_COLUMNS``).
    summary : dict
        The content of ``summary.json``.
    files : dict
        Output name -> path (``episodes``, ``summary``, ``table``, ``map_<plant>``, ``diff_<plant>``).
    chunks_run : int
        Chunks executed in this call (the rest was reused from the store).
    cells_reused : int
        Grid cells whose results for every controller and plant came from the store.
    episodes_reused : int
        Episodes taken from the store (of ``plan.n_episodes``).
    """

    rows: Rows
    summary: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)
    chunks_run: int = 0
    cells_reused: int = 0
    episodes_reused: int = 0


def run_benchmark(plan: Plan, out: str | Path, execution: Execution | None = None, *, progress: bool = True,
                  plots: bool = True, on_chunk_done: Callable[[Chunk, Rows], None] | None = None,
                  ceiling: bool = False, command: str | None = None) -> BenchmarkResult:
    """Run (or resume) ``plan`` and write its outputs to ``out``.

    Parameters
    ----------
    plan : Plan
    out : str or Path
        Output directory (created; checked before any work; locked for the run).
    execution : Execution, optional
    progress : bool
        Show a progress bar.
    plots : bool
        Write the PNG heatmaps.
    on_chunk_done : callable, optional
        Called with (chunk, rows) after each chunk is stored.
    ceiling : bool
        Also compute the ceiling (rule sets eq15 and free) for the plan's grid, plants,
        seed and env config and join it on the cell (:mod:`.vs_ceiling`).
    command : str, optional
        The command line that asked for the run, for ``results.md`` and ``summary.json``
        (default: this process's, :func:`benchmarks.markdown.command_line`).

    Raises
    ------
    ValueError
        If ``out`` is not a writable directory (before anything runs).
    benchmarks.success_map.store.OutputBusy
        If another run holds ``out``.
    benchmarks.success_map.executors.ChunkFailures
        If chunks raised; the finished ones are stored and a rerun resumes.
    """
    t_start = time.perf_counter()
    if not isinstance(plan, Plan):
        raise TypeError(f"plan must be a Plan (Plan.build(...)), got {type(plan).__name__}")
    execution = execution or Execution()
    workers = check_executor(execution.executor, execution.workers)
    out = check_out(out)
    with OutputLock(out):
        store = ResultStore(out)
        store.remove_temporaries()
        mark_stale(out)
        # Start the worker processes now: they import and build the first controller (they
        # take chunks from the front of the list) while this process plans.
        pool = None
        if execution.executor == "local" and workers > 1 and plan.n_chunks_max > 1:
            first = (plan.controllers[0], plan.configs[0])
            pool = LocalPool(workers, [first], plots=plots)
        try:
            return _MapRun(plan, out, store, execution, workers, pool, progress, plots, on_chunk_done,
                           t_start, ceiling, command or command_line()).run()
        finally:
            if pool is not None:
                pool.close()


@dataclass
class _MapRun:
    """One call of :func:`run_benchmark`, with the lock on ``out`` held."""

    plan: Plan
    out: Path
    store: ResultStore
    execution: Execution
    workers: int
    pool: LocalPool | None
    progress: bool
    plots: bool
    on_chunk_done: Callable[[Chunk, Rows], None] | None
    t_start: float
    ceiling: bool = False
    command: str = ""

    def run(self) -> BenchmarkResult:
        plan, episodes = self.plan, set(range(self.plan.episodes_per_cell))
        stored = self.store.load()
        chunks = plan.chunks({k for k, rows in stored.items() if {r["episode"] for r in rows} >= episodes})
        recomputed = {cell[0] for ch in chunks for cell in ch.cells}
        stats = {"chunks_run": 0, "cells_reused": plan.grid.n_cells - len(recomputed),
                 "episodes_reused": plan.n_episodes - sum(ch.n_episodes for ch in chunks)}
        logger.info("%d episode(s) and %d complete cell(s) reused from %s, %d chunk(s) to run",
                    stats["episodes_reused"], stats["cells_reused"], self.store.dir, len(chunks))
        if chunks and self.execution.executor == "local":
            stats["compile_s"] = round(compile_env_loops(plan.configs), 3)
        t_exec = time.perf_counter()
        ex = self.execution
        stats["chunks_run"] = run_chunks(chunks, self.store, ex.executor, self.workers, ex.ray_address,
                                         self.progress, self.on_chunk_done, self.pool, stored=stored)
        stats["execute_s"] = round(time.perf_counter() - t_exec, 3)
        ceiling = None
        if self.ceiling:
            t_ceiling = time.perf_counter()
            ceiling = compute_plan_ceiling(plan, self.out, self.workers, self.progress, ex.executor,
                                           ex.ray_address)
            stats["ceiling_s"] = round(time.perf_counter() - t_ceiling, 3)
        rows = _collect_rows(plan, stored)
        summary, files = self.write_outputs(rows, stats, ceiling)
        return BenchmarkResult(rows, summary, files, stats["chunks_run"], stats["cells_reused"],
                               stats["episodes_reused"])

    def write_outputs(self, rows: Rows, stats: dict[str, Any], ceiling: Rows | None = None,
                      ) -> tuple[dict[str, Any], dict[str, Path]]:
        """The tables and maps, each file atomically; the STALE marker goes after the last."""
        plan, out = self.plan, self.out
        files: dict[str, Path] = {"episodes": out / "episodes.csv", "summary": out / "summary.json",
                                  "table": out / "summary.txt", "markdown": out / "results.md"}
        masks = None if ceiling is None else ceiling_masks(ceiling, plan.grid)
        # The heatmaps are drawn in the (warm, otherwise idle) worker processes, if any,
        # while this process writes the tables.
        figures = _start_figures(rows, plan, out, self.pool, masks) if self.plots else []
        atomic_write(files["episodes"], csv_text(CSV_COLUMNS, rows))
        results = summarize(rows, plan.grid, plan.labels, plan.dynamics)
        extra: dict[str, Any] = {}
        if ceiling is not None:
            files["ceiling"] = out / "ceiling.csv"
            results = attach_ceiling(results, rows, ceiling)
            extra["ceiling"] = ceiling_summary(ceiling, masks, _gaps(rows, plan, masks))
        atomic_write(files["table"], format_table(results) + "\n")
        summary = {"benchmark": "ballcatch success map", **plan.to_dict(), "results": results, **extra,
                   "run": {"executor": self.execution.executor, "workers": self.workers,
                           "chunk_cells": plan.chunk_cells, "command": self.command, "machine": machine(),
                           **stats},
                   "versions": versions()}
        files.update(_finish_figures(figures))
        if self.pool is not None:
            self.pool.release()  # the processes wind down while the summary is written
        summary["run"]["wall_time_s"] = round(time.perf_counter() - self.t_start, 3)
        atomic_write(files["markdown"], results_markdown(summary, self.command))
        atomic_write(files["summary"], json.dumps(summary, indent=2, default=json_default) + "\n")
        clear_stale(out)
        logger.info("success map written to %s in %.1f s", out, time.perf_counter() - self.t_start)
        return summary, files


def _collect_rows(plan: Plan, stored: dict[str, Rows]) -> Rows:
    """Every episode's row in plan order (plant, controller, cell, episode), labelled.

    ``stored`` holds the rows the store had at the start and those this run stored (in
    memory: the store is read once per run). ``episodes.csv`` is this second pass over
    the rows, written from memory: it needs the plan's order, which chunks finishing in any
    order and rows reused from an earlier run do not have, and it leaves out ``cell_key``.
    """
    rows: Rows = []
    for d in plan.dynamics:
        for spec in plan.controllers:
            for key in plan.cell_keys(spec, d):
                by_episode = {r["episode"]: r for r in stored[key]}
                for e in range(plan.episodes_per_cell):
                    row = {c: by_episode[e][c] for c in CSV_COLUMNS}
                    row["controller"] = spec.label
                    rows.append(row)
    return rows


Figure = tuple[str, Callable[[], "Path | None"], "Future | None"]


def _gaps(rows: Rows, plan: Plan, masks: dict[tuple[str, str], Any]) -> dict[str, Any]:
    """Per plant, the eq15-catchable cells no controller caught within eq. 15."""
    clean = clean_catch_maps(rows, plan.grid)
    return {d: gap_cells(masks[(d, "eq15")], clean, plan.labels, d) for d in plan.dynamics}


def _start_figures(rows: Rows, plan: Plan, out: Path, pool: LocalPool | None,
                   masks: dict[tuple[str, str], Any] | None = None) -> list[Figure]:
    """The heatmaps per plant, as (name, draw here, future of the pool drawing it or None)."""
    maps = rate_maps(rows, plan.grid)
    gaps = None if masks is None else _gaps(rows, plan, masks)
    jobs = []
    for d in plan.dynamics:
        outline = None if masks is None else masks[(d, "eq15")]
        figures = [(f"map_{d}", plot_success_maps, (maps, plan.grid, plan.labels, d,
                                                     out / f"success_map_{d}.png", outline)),
                   (f"diff_{d}", plot_difference_maps, (maps, plan.grid, plan.labels, d,
                                                        out / f"success_diff_{d}.png"))]
        if gaps is not None:
            figures.append((f"gap_{d}", plot_gap_map, (gaps[d], outline, plan.grid, d,
                                                       out / f"success_gap_{d}.png")))
        for name, fn, args in figures:
            future = None
            if pool is not None:
                try:
                    future = pool.submit(fn, *args)
                except (BrokenProcessPool, RuntimeError):  # a crashed or closed pool: draw here
                    pass
            jobs.append((name, partial(fn, *args), future))
    return jobs


def _finish_figures(jobs: list[Figure]) -> dict[str, Path]:
    files = {}
    for name, draw, future in jobs:
        try:
            path = draw() if future is None else future.result()
        except BrokenProcessPool:
            path = draw()
        if path is not None:
            files[name] = path
    return files
