"""Where chunks run: in this process, in local worker processes, or as Ray tasks.

:func:`run_chunks` executes chunks with ``executor="local"`` (a :class:`LocalPool` of
``workers - 1`` spawned processes plus a worker thread in this process) or
``executor="ray"`` (Ray tasks on the cluster at ``ray_address``), and stores each as
soon as it finishes.

Interruptions: the first Ctrl-C (or SIGTERM, which the CLI turns into the same
``KeyboardInterrupt``) stops the run at once: the worker processes are terminated, not
waited for, and the worker thread is a daemon that cannot hold up the exit. The workers
ignore SIGINT from their start (they are spawned with it ignored) so that the main
process alone reports it, once; they end themselves if the main process dies
(:func:`.workers.init_worker`).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import queue
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import closing, contextmanager
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from ballcatch_env import BallCatchConfig, BallCatchVectorEnv, kernels

from ..interrupts import restore_handlers_after, signals_deferred
from . import workers as _workers
from .chunks import Chunk, Rows
from .ray_start import import_ray, init_ray
from .store import OutputBusy, ResultStore
from .workers import init_worker, run_chunk_task, warm_up_task

__all__ = ["EXECUTORS", "JOB_INPUT_ERRORS", "PROGRESS", "ChunkFailures", "ExecutorUnavailable", "LocalPool",
           "check_executor",
           "compile_env_loops", "run_chunks", "take_piece"]

logger = logging.getLogger(__name__)
#: Lines for the user beside the progress bar (the CLI shows them on stderr unless --no-progress).
PROGRESS = logging.getLogger("benchmarks.success_map.progress")

#: Seconds an interrupted run waits for its in-process chunk to stop (it checks after each step).
INLINE_STOP_S = 2.0
#: Seconds an interrupted run waits for Ray to settle its cancelled tasks on a cluster it leaves running.
RAY_CANCEL_WAIT_S = 10.0
#: Name of the thread that runs chunks in the main process.
CHUNK_THREAD = "ballcatch-chunk"

EXECUTORS = ("local", "ray")
Outcome = tuple[Chunk, "Rows | None", "str | None"]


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


class ExecutorUnavailable(RuntimeError):
    """The executor cannot start (e.g. no Ray cluster at ``--ray-address``)."""


#: What a grid job raises, before any work, on input it cannot run (exit status 2 of its
#: command line, :func:`benchmarks.interrupts.job_status`).
JOB_INPUT_ERRORS: tuple[type[BaseException], ...] = (ValueError, TypeError, OutputBusy, ExecutorUnavailable)


def check_executor(executor: str, workers: int | None) -> int:
    """Validate ``executor`` and ``workers``; returns the worker count.

    The default is all cores; more workers than cores are capped at the core count with
    a warning (they would only compete for the cores, and each costs an interpreter).
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    cores = os.cpu_count() or 1
    if workers is None:
        return cores
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if executor == "local" and workers > cores:
        logger.warning("--workers %d is more than the %d core(s) here; using %d", workers, cores, cores)
        return cores
    return workers


#: The smallest piece :func:`take_piece` cuts from a chunk, in episodes.
MIN_PIECE_EPISODES = 8


def take_piece(chunks: deque[Chunk], workers: int, back: bool = False) -> Chunk:
    """Take the next unit of work from one end of ``chunks``: a chunk, or its first cells.

    Guided self-scheduling: a chunk is cut down to about ``1 / (2 * workers)`` of the
    cells still queued (never below :data:`MIN_PIECE_EPISODES` episodes) and the rest
    is put back at the same end. Early on that is more than a chunk, so whole chunks go
    out; towards the end the pieces shrink, and the workers finish together. Each cell
    keeps its own seeds and key, so results and resuming do not depend on the cut.
    """
    chunk = chunks.pop() if back else chunks.popleft()
    n = len(chunk.cells)
    per_cell = max(1, chunk.n_episodes // max(n, 1))
    smallest = -(-MIN_PIECE_EPISODES // per_cell)
    queued = n + sum(len(c.cells) for c in chunks)
    k = max(smallest, -(-queued // (2 * workers)))
    if n < k + smallest:  # too small to leave a worthwhile rest
        return chunk
    piece, rest = chunk.split(k)
    (chunks.append if back else chunks.appendleft)(rest)
    return piece


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while processes are spawned: an ignored signal stays ignored in them
    from their first instruction on (Python then installs no KeyboardInterrupt handler)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class LocalPool:
    """The spawned half of the local executor, started early so that it warms up meanwhile.

    ``workers - 1`` processes (spawn context: clean workers without forked threads,
    with this process's ``sys.path``), each sent a warm-up task that imports the
    benchmark and builds the controllers of ``warm`` (:func:`.workers.warm_up_task`); the
    terminal sets they compute are handed to this process (:data:`.workers.CACHE`).

    Parameters
    ----------
    workers : int
        Total local workers including this process (>= 2).
    warm : list of (ControllerSpec, BallCatchConfig)
        Controllers to build ahead, each with its plant's config.
    plots : bool
        Also import matplotlib ahead: the heatmaps are drawn in these processes
        (:meth:`submit`) while this one writes the tables.
    """

    def __init__(self, workers: int, warm: list[tuple[Any, Any]], plots: bool = False) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 2:
            raise ValueError(f"a LocalPool needs workers >= 2, got {workers!r}")
        self.workers = workers
        self._stopper: threading.Thread | None = None
        self.executor = ProcessPoolExecutor(max_workers=workers - 1,
                                            mp_context=multiprocessing.get_context("spawn"),
                                            initializer=init_worker, initargs=(os.getpid(),))
        with _sigint_ignored():
            for _ in range(workers - 1):
                self.executor.submit(warm_up_task, warm, plots).add_done_callback(_workers.CACHE.hand_over)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run ``fn(*args)`` in one of the processes (``fn`` and ``args`` must pickle)."""
        return self.submit_chunk(fn, *args)

    def submit_chunk(self, fn: Callable[..., Any], *args: Any) -> Future:
        """:meth:`submit` for chunks (a process spawned on demand starts with SIGINT ignored)."""
        with _sigint_ignored():
            return self.executor.submit(fn, *args)

    def release(self) -> None:
        """Let the processes stop in the background once their current task is done."""
        if self._stopper is None:
            self._stopper = threading.Thread(target=self.executor.shutdown, name="ballcatch-pool-stop",
                                             kwargs={"wait": True, "cancel_futures": True}, daemon=True)
            self._stopper.start()

    def terminate(self) -> None:
        """Stop now: cancel queued work and terminate the processes, whatever they are doing."""
        processes = list((getattr(self.executor, "_processes", None) or {}).values())
        self.executor.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            if p.is_alive():
                p.terminate()
        for p in processes:
            p.join(timeout=1.0)
        self.release()

    def close(self) -> None:
        """Cancel queued work and stop the processes (after their current task); waits for them."""
        self.release()
        self._stopper.join()

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class _InlineWorker:
    """A daemon thread of this process that runs one task at a time.

    :meth:`shutdown` with ``cancel`` sets :attr:`stop` (the chunk it runs checks it after
    every env step and gives up) and waits for the thread to leave, up to
    ``INLINE_STOP_S``: a daemon thread still inside a solver's compiled code when the
    interpreter exits would abort the process (SIGABRT, "exception not rethrown").
    """

    def __init__(self) -> None:
        self.stop = threading.Event()
        self._tasks: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name=CHUNK_THREAD, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while (task := self._tasks.get()) is not None:
            future, fn, args = task
            if future.set_running_or_notify_cancel():
                try:
                    future.set_result(fn(*args))
                except BaseException as exc:  # noqa: BLE001 - handed to the waiting thread
                    future.set_exception(exc)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        future: Future = Future()
        self._tasks.put((future, fn, args))
        return future

    def shutdown(self, cancel: bool = False) -> None:
        if cancel:
            self.stop.set()
        self._tasks.put(None)
        if cancel:
            self._thread.join(INLINE_STOP_S)
            if self._thread.is_alive():
                logger.warning("the in-process chunk did not stop within %.0f s", INLINE_STOP_S)


def _local(chunks: list[Chunk], workers: int, pool: LocalPool | None = None) -> Iterator[Outcome]:
    """``workers - 1`` spawned processes plus a thread of this process, taking chunks in order.

    This process would otherwise sit idle while it waits for results; working in a
    thread saves one interpreter start and starts on a chunk while the spawned workers
    are still importing. The spawned processes take chunks from the front of the list,
    the thread from the back: chunks come grouped by controller, so each side builds
    few controllers. Each is handed one chunk at a time, cut finer near the end
    (:func:`take_piece`). A given ``pool`` is used (and left open unless interrupted);
    otherwise one is started here.
    """
    work = deque(chunks)
    own = pool is None and workers > 1
    if own:
        pool = LocalPool(workers, [])
    if pool is not None:
        workers = pool.workers
    thread = _InlineWorker()
    pending: dict[Future, tuple[Chunk, bool]] = {}  # future -> (chunk, runs in a spawned process)
    finished = False
    try:
        while work or pending:
            in_procs = sum(p for _, p in pending.values())
            while work and pool is not None and in_procs < workers - 1:
                chunk = take_piece(work, workers, back=False)
                pending[pool.submit_chunk(run_chunk_task, chunk)] = (chunk, True)
                in_procs += 1
            if work and in_procs == len(pending):
                chunk = take_piece(work, workers, back=True) if pool is not None else work.popleft()
                pending[thread.submit(chunk.run, thread.stop)] = (chunk, False)
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                chunk, _spawned = pending.pop(fut)
                exc = fut.exception()
                yield (chunk, None, f"{type(exc).__name__}: {exc}") if exc is not None else (
                    chunk, fut.result(), None)
        finished = True
    finally:
        thread.shutdown(cancel=not finished)
        if pool is not None and not finished:
            pool.terminate()  # interrupted: do not wait for the chunks in progress
        elif own:
            pool.close()


def _ray(chunks: list[Chunk], address: str | None) -> Iterator[Outcome]:
    ray = import_ray()
    started = False
    local = address in (None, "", "local")
    pending: dict[Any, Chunk] = {}
    if not ray.is_initialized():
        try:
            # "local": a new Ray for this run, never a cluster some other program started here
            restore_handlers_after(init_ray, ray, "local" if local else address)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            if local:
                raise ExecutorUnavailable(f"could not start a local Ray: {exc}") from None
            raise ExecutorUnavailable(
                f"no Ray cluster at --ray-address {address} ({str(exc).splitlines()[0]}); start one with "
                "'ray start --head' (then --ray-address auto), or leave --ray-address out to run on a "
                "local Ray started for this run") from None
        except KeyboardInterrupt:  # a signal while Ray started: init_ray raised it once Ray was up
            with signals_deferred():
                ray.shutdown()
            raise
        started = True
    try:
        task = ray.remote(num_cpus=1)(run_chunk_task)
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
        with signals_deferred():  # a second signal must not cut the cleanup in half
            if pending and not (started and local):
                # A cluster that outlives the run: cancel this run's tasks there, and let Ray settle
                # the cancellations before the driver disconnects.
                for ref in pending:
                    ray.cancel(ref, force=True)
                ray.wait(list(pending), num_returns=len(pending), timeout=RAY_CANCEL_WAIT_S)
            if started:
                ray.shutdown()  # a local Ray ends with its workers and their tasks: no cancel first


def compile_env_loops(configs: Sequence[BallCatchConfig]) -> float:
    """Compile (or load from numba's disk cache) the vector env's loops in this process.

    Called before the progress bar starts, so that its rate and time estimate count
    episodes only; the worker processes then load the loops from the cache. Where the
    cache does not hold them (a first run, or rule files changed), a line on
    :data:`PROGRESS` says so first. Returns the seconds it took.
    """
    if not kernels.AVAILABLE:
        return 0.0
    cached = kernels.is_cached()
    if cached is not True:
        PROGRESS.info("compiling the env loops (first run only, ~%d s on an idle core, longer on a busy "
                      "machine)", kernels.COMPILE_SECONDS)
    t0 = time.perf_counter()
    for dynamics in dict.fromkeys(c.dynamics for c in configs):
        env = BallCatchVectorEnv(num_envs=1, dynamics=dynamics)
        env.reset(seed=0)
        env.step(np.zeros((1, 3), np.float32))  # the controllers' actions are float32
        env.close()
    seconds = time.perf_counter() - t0
    if cached is not True:
        PROGRESS.info("env loops compiled in %.0f s", seconds)
    return seconds


def run_chunks(chunks: list[Chunk], store: ResultStore, executor: str = "local", workers: int = 1,
               ray_address: str | None = None, progress: bool = True,
               on_chunk_done: Callable[[Chunk, Rows], None] | None = None,
               pool: LocalPool | None = None, desc: str = "success map", unit: str = " episodes",
               stored: dict[str, Rows] | None = None) -> int:
    """Run chunks (of any job kind, :class:`.chunks.GridChunk`) and store each as soon as it
    finishes; returns the number stored.

    ``workers`` counts this process (a worker thread): ``workers - 1`` processes are
    spawned, or ``pool``'s are used. ``on_chunk_done(chunk, rows)`` is called after each
    chunk is stored. ``desc`` names the progress bar and ``unit`` what it counts.
    ``stored`` (cell key -> rows, what :meth:`.store.ResultStore.load` gave at the start)
    gets each stored row too, so the job's outputs come from memory, not from a second
    read of the store.

    Raises
    ------
    ChunkFailures
        After all other chunks finished, if some chunks raised.
    ExecutorUnavailable
        If Ray cannot start or reach its cluster.
    """
    if not chunks:
        return 0
    if executor == "ray":
        results = _ray(chunks, ray_address)
    else:
        results = _local(chunks, min(workers, len(chunks)), pool)
    failures: list[tuple[Chunk, str]] = []
    n_stored = 0
    # closing: an interrupt in this loop stops the workers at once, not when the traceback is freed
    with tqdm(total=sum(c.n_episodes for c in chunks), unit=unit, disable=not progress,
              desc=desc, leave=False) as bar, closing(results):
        for chunk, rows, error in results:
            if error is not None:
                logger.error("chunk of %d cell(s) (%s, %s) failed:\n%s", len(chunk.cells),
                             chunk.label, chunk.dynamics, error)
                failures.append((chunk, error))
            else:
                store.write(chunk, rows)
                n_stored += 1
                if stored is not None:
                    for row in rows:
                        stored.setdefault(row["cell_key"], []).append(row)
                if on_chunk_done is not None:
                    on_chunk_done(chunk, rows)
            bar.update(chunk.n_episodes)
    if failures:
        raise ChunkFailures(failures)
    return n_stored
