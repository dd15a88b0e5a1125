"""What lives in each worker process: its controllers, its warm-up, the X_f hand-over, its exit.

:class:`ControllerCache` is the one owner of the per-process state: the controllers built
here (once per spec, plant and config) and the maximal admissible sets (the MPC's X_f)
another process computed. A spawned worker's warm-up (:func:`warm_up_task`) builds the
first controllers ahead of the chunks and returns the sets it computed;
:meth:`ControllerCache.hand_over` (the future's callback, in the main process) keeps them
for the next controller built there, so X_f is computed once per run, not per process.

:func:`init_worker` runs first in every spawned worker: it ignores SIGINT (the main
process alone reports an interrupt, once) and starts a watchdog thread that ends the
worker when its parent dies (SIGKILL, SIGTERM or ``os._exit`` of the main process).
"""

from __future__ import annotations

import gc
import logging
import os
import signal
import sys
import threading
import time
from concurrent.futures import Future
from typing import Any

from ballcatch_env import BallCatchConfig, BallCatchVectorEnv

from .specs import ControllerSpec, single_thread_torch

__all__ = ["CACHE", "ControllerCache", "controller_for", "init_worker", "run_chunk_task", "warm_up_task"]

logger = logging.getLogger(__name__)

#: Seconds between the watchdog's checks of the parent process.
PARENT_POLL_S = 0.2


def set_cache() -> Any:
    """The module holding the process's cache of maximal admissible sets."""
    from controllers.sets import set_cache

    return set_cache


class ControllerCache:
    """The controllers of this process and the terminal sets handed to it."""

    def __init__(self) -> None:
        self._built: dict[tuple[ControllerSpec, str, BallCatchConfig], Any] = {}
        self._sets: dict[str, Any] = {}
        self._lock = threading.Lock()

    def hand_over(self, future: Future) -> None:
        """Done-callback of a warm-up future: keep the sets it returned for the next build here."""
        if future.cancelled() or future.exception() is not None:
            return
        sets = future.result()
        if sets:
            with self._lock:
                self._sets.update(sets)

    @property
    def pending_sets(self) -> int:
        """Sets handed over and not yet given to ``controllers``' cache."""
        with self._lock:
            return len(self._sets)

    def _adopt_sets(self) -> None:
        with self._lock:
            sets, self._sets = self._sets, {}
        if sets:
            set_cache().add_admissible_sets(sets)

    def get(self, spec: ControllerSpec, dynamics: str, config: BallCatchConfig, model: Any) -> Any:
        """The controller of (spec, plant, config), built on first use."""
        key = (spec, dynamics, config)
        if key not in self._built:
            self._adopt_sets()
            self._built[key] = spec.build(model, config)
        return self._built[key]

    def warm(self, jobs: list[tuple[ControllerSpec, str, BallCatchConfig]]) -> dict[str, Any]:
        """Build the controllers of ``jobs`` ahead; returns the terminal sets computed here.

        Errors are left for the chunks to report.
        """
        for spec, dynamics, config in jobs:
            try:
                model = BallCatchVectorEnv(num_envs=1, **config.to_dict()).model
                self.get(spec, dynamics, config, model)
            except Exception as exc:  # noqa: BLE001 - the chunk that needs it raises again
                logger.debug("warm-up of %s (%s) failed: %s", spec.text, dynamics, exc)
        module = sys.modules.get("controllers.sets.set_cache")
        return module.cached_admissible_sets() if module is not None else {}


CACHE = ControllerCache()


def controller_for(spec: ControllerSpec, dynamics: str, config: BallCatchConfig, model: Any) -> Any:
    """The chunk's controller from this process's cache, reset for new episodes."""
    policy = CACHE.get(spec, dynamics, config, model)
    single_thread_torch()  # per thread: chunks may run in a fresh thread with a cached policy
    reset = getattr(policy, "reset", None)
    from controllers import Controller

    if isinstance(policy, Controller) and callable(reset):
        policy.reset()
    return policy


def warm_up_task(jobs: list[tuple[ControllerSpec, str, BallCatchConfig]], plots: bool) -> dict[str, Any]:
    """A spawned worker's first task: imports, the first controllers, matplotlib if plotting."""
    if plots:
        from .plots import warm_up as warm_up_plots

        warm_up_plots()
    sets = CACHE.warm(jobs)
    # What the imports and controllers made lives as long as the process: keep it out of
    # the collector's passes, during the chunks and at the process's exit (which the
    # main process waits for; with matplotlib and scipy loaded it took ~0.3 s).
    gc.freeze()
    return sets


def run_chunk_task(chunk: Any, sys_path: list[str] | None = None) -> list[dict[str, Any]]:
    """Worker entry point: the rows of ``chunk.run()`` (any job kind's chunk, see
    :class:`.job.GridChunk`); ``sys_path`` entries are added so plug-in modules import on Ray."""
    for p in sys_path or []:
        if p not in sys.path:
            sys.path.append(p)
    return chunk.run()


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:
            os._exit(3)  # the parent is gone: nobody will read a result


def init_worker(parent: int) -> None:
    """Initializer of every spawned worker (see the module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch_parent, args=(parent,), name="ballcatch-parent-watch",
                     daemon=True).start()
