"""Where chunks run (in-process, local processes, Ray) and where their results are kept.

:class:`ResultStore` keeps one small CSV per finished chunk under ``<out>/cells/``,
written atomically (temporary file + ``os.replace``) as soon as the chunk finishes, so
an interrupted run loses no finished chunk. Each row carries its cell's key, a hash of
everything the cell's result depends on; a rerun reuses exactly the cells whose key it
finds, whatever chunk they were stored with.

:func:`run_chunks` executes chunks with ``executor="local"`` (a
``ProcessPoolExecutor`` of ``workers - 1`` spawned processes plus a worker thread in
this process)
or ``executor="ray"`` (Ray tasks on the cluster at ``ray_address``).
"""

from __future__ import annotations

import csv
import dataclasses
import gc
import hashlib
import io
import logging
import multiprocessing
import os
import re
import sys
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from .episodes import COLUMNS, Chunk, format_value, parse_row, run_chunk, share_sets

__all__ = ["EXECUTORS", "ChunkFailures", "LocalPool", "ResultStore", "check_executor", "run_chunks"]

logger = logging.getLogger(__name__)

EXECUTORS = ("local", "ray")
Rows = list[dict[str, Any]]


class ChunkFailures(RuntimeError):
    """Some chunks raised; the others finished and are stored.

    Attributes
    ----------
    failures : list of (Chunk, str)
        Each failed chunk with its error text.
    """

    def __init__(self, failures: list[tuple[Chunk, str]]) -> None:
        self.failures = failures
        first = failures[0][1].strip().splitlines()
        super().__init__(f"{len(failures)} chunk(s) failed; the finished ones are stored and a rerun "
                         f"resumes. First error: {first[-1] if first else '?'}")


class ResultStore:
    """Per-chunk CSV files of finished episodes under ``<out_dir>/cells``.

    Parameters
    ----------
    out_dir : str or Path
        The benchmark's output directory.
    """

    def __init__(self, out_dir: str | os.PathLike) -> None:
        self.dir = Path(out_dir) / "cells"

    def load(self) -> dict[str, Rows]:
        """Stored rows grouped by cell key. Unreadable files are skipped with a warning."""
        cells: dict[str, Rows] = {}
        if not self.dir.is_dir():
            return cells
        for path in sorted(self.dir.glob("*.csv")):
            try:
                with path.open(newline="") as fh:
                    rows = [parse_row(r) for r in csv.DictReader(fh)]
            except (OSError, ValueError, csv.Error) as exc:
                logger.warning("skipping unreadable result file %s: %s", path, exc)
                continue
            for row in rows:
                cells.setdefault(row["cell_key"], []).append(row)
        return cells

    def chunk_path(self, chunk: Chunk) -> Path:
        """File of a chunk: controller, plant and a hash of its cell keys."""
        label = re.sub(r"[^\w.-]+", "_", chunk.controller)[-40:]
        digest = hashlib.sha256("\n".join(chunk.keys).encode()).hexdigest()[:16]
        return self.dir / f"{label}-{chunk.dynamics}-{digest}.csv"

    def write(self, chunk: Chunk, rows: Rows) -> Path:
        """Write a finished chunk's rows atomically; returns the file."""
        self.dir.mkdir(parents=True, exist_ok=True)
        path = self.chunk_path(chunk)
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(COLUMNS)
        for row in rows:
            writer.writerow([format_value(row[c]) for c in COLUMNS])
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with tmp.open("w", newline="") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        return path


def _warm_up(warm: list[tuple[str, str, str]], plots: bool) -> dict[str, Any]:
    from .episodes import warm_up

    if plots:
        from .plots import warm_up as warm_up_plots

        warm_up_plots()
    sets = warm_up(warm)
    # What the imports and controllers made lives as long as the process: keep it out of
    # the collector's passes, during the chunks and at the process's exit (which the
    # main process waits for; with matplotlib and scipy loaded it took ~0.3 s).
    gc.freeze()
    return sets


def _share_warm_up_sets(future: Future) -> None:
    if not future.cancelled() and future.exception() is None:
        share_sets(future.result())


def _run_chunk_task(chunk: Chunk, sys_path: list[str] | None = None) -> Rows:
    """Worker entry point; ``sys_path`` entries are added so plug-in modules import on Ray."""
    for p in sys_path or []:
        if p not in sys.path:
            sys.path.append(p)
    return run_chunk(chunk)


def _run_inline(chunk: Chunk) -> tuple[Chunk, Rows | None, str | None]:
    import traceback

    try:
        return chunk, run_chunk(chunk), None
    except Exception:  # noqa: BLE001 - reported per chunk, the run goes on
        return chunk, None, traceback.format_exc()


#: The smallest piece :func:`take_piece` cuts from a chunk, in episodes.
MIN_PIECE_EPISODES = 8


def take_piece(queue: deque[Chunk], workers: int, back: bool = False) -> Chunk:
    """Take the next unit of work from one end of ``queue``: a chunk, or its first cells.

    Guided self-scheduling: a chunk is cut down to about ``1 / (2 * workers)`` of the
    cells still queued (never below :data:`MIN_PIECE_EPISODES` episodes) and the rest
    is put back at the same end. Early on that is more than a chunk, so whole chunks go
    out; towards the end the pieces shrink, and the workers finish together. Each cell
    keeps its own seeds and key, so results and resuming do not depend on the cut.
    """
    chunk = queue.pop() if back else queue.popleft()
    n = len(chunk.cells)
    per_cell = max(1, chunk.n_episodes // max(n, 1))
    smallest = -(-MIN_PIECE_EPISODES // per_cell)
    queued = n + sum(len(c.cells) for c in queue)
    k = max(smallest, -(-queued // (2 * workers)))
    if n < k + smallest:  # too small to leave a worthwhile rest
        return chunk
    rest = dataclasses.replace(chunk, cells=chunk.cells[k:], seeds=chunk.seeds[k:], keys=chunk.keys[k:])
    (queue.append if back else queue.appendleft)(rest)
    return dataclasses.replace(chunk, cells=chunk.cells[:k], seeds=chunk.seeds[:k], keys=chunk.keys[:k])


class LocalPool:
    """The spawned half of the local executor, started early so that it warms up meanwhile.

    ``workers - 1`` processes (spawn context: clean workers without forked threads,
    with this process's ``sys.path``), each sent a warm-up task that imports the
    benchmark and builds the controllers of ``warm`` (see
    :func:`benchmarks.episodes.warm_up`), so that their start-up overlaps with this
    process's own imports and planning.

    Parameters
    ----------
    workers : int
        Total local workers including this process (>= 2).
    warm : list of (spec, dynamics, env_kwargs JSON)
        Controllers to build ahead.
    plots : bool
        Also import matplotlib ahead (:func:`benchmarks.plots.warm_up`): the heatmaps
        are drawn in these processes (:meth:`submit`) while this one writes the tables.
    """

    def __init__(self, workers: int, warm: list[tuple[str, str, str]], plots: bool = False) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 2:
            raise ValueError(f"a LocalPool needs workers >= 2, got {workers!r}")
        self.workers = workers
        self._stopper: threading.Thread | None = None
        self.executor = ProcessPoolExecutor(max_workers=workers - 1,
                                            mp_context=multiprocessing.get_context("spawn"))
        for _ in range(workers - 1):
            # The terminal sets the warm-up computes go to this process too, so that it
            # need not compute them again when it builds the same controller.
            self.executor.submit(_warm_up, warm, plots).add_done_callback(_share_warm_up_sets)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run ``fn(*args)`` in one of the processes (``fn`` and ``args`` must pickle)."""
        return self.executor.submit(fn, *args)

    def release(self) -> None:
        """Let the processes stop in the background once their current task is done."""
        if self._stopper is None:
            self._stopper = threading.Thread(target=self.executor.shutdown, name="ballcatch-pool-stop",
                                             kwargs={"wait": True, "cancel_futures": True}, daemon=True)
            self._stopper.start()

    def close(self) -> None:
        """Cancel queued work and stop the processes (after their current task); waits for them."""
        self.release()
        self._stopper.join()

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _local(chunks: list[Chunk], workers: int, pool: LocalPool | None = None,
           ) -> Iterator[tuple[Chunk, Rows | None, str | None]]:
    """``workers - 1`` spawned processes plus a thread of this process, taking chunks in order.

    This process would otherwise sit idle while it waits for results; working in a
    thread saves one interpreter start and starts on a chunk while the spawned workers
    are still importing. The spawned processes take chunks from the front of the list,
    the thread from the back: chunks come grouped by controller, so each side builds
    few controllers (the spawned ones need not import torch for a PPO at the end of
    the list, say). Each is handed one chunk at a time, so the last chunks spread
    evenly; near the end they are cut into smaller pieces (:func:`take_piece`), so that
    no worker is left with a long last chunk while the others idle. A given ``pool`` is
    used (and left open); otherwise one is started here.
    """
    queue = deque(chunks)
    own = pool is None and workers > 1
    if own:
        pool = LocalPool(workers, [])
    if pool is not None:
        workers = pool.workers
    procs = pool.executor if pool is not None else None
    thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ballcatch-chunk")
    pending: dict[Any, tuple[Chunk, bool]] = {}  # future -> (chunk, runs in a spawned process)
    try:
        while queue or pending:
            in_procs = sum(p for _, p in pending.values())
            while queue and procs is not None and in_procs < workers - 1:
                chunk = take_piece(queue, workers, back=False)
                pending[procs.submit(_run_chunk_task, chunk)] = (chunk, True)
                in_procs += 1
            if queue and in_procs == len(pending):
                # see the docstring; a lone worker takes the chunks whole, in order
                chunk = take_piece(queue, workers, back=True) if procs is not None else queue.popleft()
                pending[thread.submit(_run_inline, chunk)] = (chunk, False)
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                chunk, spawned = pending.pop(fut)
                exc = fut.exception()
                if exc is not None:
                    yield chunk, None, f"{type(exc).__name__}: {exc}"
                elif spawned:
                    yield chunk, fut.result(), None
                else:
                    yield fut.result()
    finally:
        if own:
            pool.close()
        thread.shutdown(wait=True, cancel_futures=True)


def _ray(chunks: list[Chunk], address: str | None) -> Iterator[tuple[Chunk, Rows | None, str | None]]:
    try:
        import ray
    except ImportError as exc:
        raise ImportError("--executor ray needs the optional 'ray' extra: "
                          "pip install 'ballcatch[ray]'") from exc
    started = False
    pending: dict[Any, Chunk] = {}
    if not ray.is_initialized():
        ray.init(address=None if address in (None, "", "local") else address,
                 include_dashboard=False, log_to_driver=False)
        started = True
    try:
        task = ray.remote(num_cpus=1)(_run_chunk_task)
        paths = [p for p in sys.path if p]
        pending.update({task.remote(c, paths): c for c in chunks})
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                chunk = pending.pop(ref)
                try:
                    yield chunk, ray.get(ref), None
                except Exception as exc:  # noqa: BLE001 - RayTaskError wraps the worker's error
                    yield chunk, None, f"{type(exc).__name__}: {exc}"
    finally:
        for ref in pending:
            ray.cancel(ref)
        if started:
            ray.shutdown()


def check_executor(executor: str, workers: int | None) -> int:
    """Validate ``executor`` and ``workers``; returns the worker count (default: all cores)."""
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    return workers


def run_chunks(
    chunks: Iterable[Chunk],
    store: ResultStore,
    executor: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    on_chunk_done: Callable[[Chunk, Rows], None] | None = None,
    pool: LocalPool | None = None,
) -> int:
    """Run chunks and store each as soon as it finishes.

    Parameters
    ----------
    chunks : iterable of Chunk
    store : ResultStore
    executor : {"local", "ray"}
    workers : int, optional
        Local worker processes; default ``os.cpu_count()``. This process is one of
        them (a worker thread): ``workers - 1`` processes are spawned.
    ray_address : str, optional
        Ray cluster address; None or ``"local"`` starts a local Ray (unless one is
        already initialized in this process).
    progress : bool
        Show a tqdm bar over cells.
    on_chunk_done : callable, optional
        Called as ``on_chunk_done(chunk, rows)`` after each chunk is stored.
    pool : LocalPool, optional
        Already started worker processes for ``executor="local"`` (their count
        overrides ``workers``); left open.

    Returns
    -------
    int
        Number of chunks run and stored.

    Raises
    ------
    ChunkFailures
        After all other chunks finished, if some chunks raised.
    """
    chunks = list(chunks)
    workers = check_executor(executor, workers)
    if not chunks:
        return 0
    if executor == "ray":
        results = _ray(chunks, ray_address)
    else:
        results = _local(chunks, min(workers, len(chunks)), pool)
    failures: list[tuple[Chunk, str]] = []
    stored = 0
    with tqdm(total=sum(len(c.cells) for c in chunks), unit="cell", disable=not progress,
              desc="success map", leave=False) as bar:
        for chunk, rows, error in results:
            if error is not None:
                logger.error("chunk of %d cell(s) (%s, %s) failed:\n%s", len(chunk.cells),
                             chunk.controller, chunk.dynamics, error)
                failures.append((chunk, error))
            else:
                store.write(chunk, rows)
                stored += 1
                if on_chunk_done is not None:
                    on_chunk_done(chunk, rows)
            bar.update(len(chunk.cells))
    if failures:
        raise ChunkFailures(failures)
    return stored
