"""What lives in each worker process: its controllers, its warm-up, the X_f hand-over, its exit.

:class:`ControllerCache` is the one owner of the per-process state: the controllers built
here (once per spec and plant config), each config's nominal model, and the maximal
admissible sets (the MPC's X_f) another process computed. A spawned worker's warm-up
(:func:`warm_up_task`) builds the first controllers ahead of the chunks and returns the sets it computed;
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

from ballcatch_env import BallCatchConfig, linear_model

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
    """The controllers of this process, their plants' nominal models and the terminal sets
    handed to it.

    Each plant's :class:`ballcatch_env.BallCatchConfig` arrives in the chunks and is used as
    itself: its nominal model (:meth:`model`) and the env kwargs of its batches
    (:meth:`env_kwargs`) are made once per process.
    """

    def __init__(self) -> None:
        self._built: dict[tuple[ControllerSpec, BallCatchConfig], Any] = {}
        self._models: dict[BallCatchConfig, Any] = {}
        self._env_kwargs: dict[tuple[BallCatchConfig, bool], dict[str, Any]] = {}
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

    def model(self, config: BallCatchConfig) -> Any:
        """The plant's nominal model (``env.unwrapped.model``): the prior, never the world's
        true parameters."""
        if config not in self._models:
            self._models[config] = linear_model(config.nominal())
        return self._models[config]

    def env_kwargs(self, config: BallCatchConfig, policy: Any) -> dict[str, Any]:
        """The env fields of a batch of ``policy`` on the plant: ``config``'s, with
        ``observe_time`` on for a clock agent (it sees the time left)."""
        clock = bool(getattr(policy, "observe_time", False))
        key = (config, clock)
        if key not in self._env_kwargs:
            self._env_kwargs[key] = (config if config.observe_time == clock
                                     else config.replace(observe_time=clock)).to_dict()
        return self._env_kwargs[key]

    def get(self, spec: ControllerSpec, config: BallCatchConfig) -> Any:
        """The controller of (spec, plant config), built on first use."""
        key = (spec, config)
        if key not in self._built:
            self._adopt_sets()
            self._built[key] = spec.build(self.model(config), config)
        return self._built[key]

    def warm(self, jobs: list[tuple[ControllerSpec, BallCatchConfig]]) -> dict[str, Any]:
        """Build the controllers of ``jobs`` ahead; returns the terminal sets computed here.

        Errors are left for the chunks to report.
        """
        for spec, config in jobs:
            try:
                self.get(spec, config)
            except Exception as exc:  # noqa: BLE001 - the chunk that needs it raises again
                logger.debug("warm-up of %s (%s) failed: %s", spec.text, config.dynamics, exc)
        module = sys.modules.get("controllers.sets.set_cache")
        return module.cached_admissible_sets() if module is not None else {}


CACHE = ControllerCache()


def controller_for(spec: ControllerSpec, config: BallCatchConfig) -> Any:
    """The chunk's controller from this process's cache, reset for new episodes."""
    policy = CACHE.get(spec, config)
    single_thread_torch()  # per thread: chunks may run in a fresh thread with a cached policy
    reset = getattr(policy, "reset", None)
    from controllers import Controller

    if isinstance(policy, Controller) and callable(reset):
        policy.reset()
    return policy


def warm_up_task(jobs: list[tuple[ControllerSpec, BallCatchConfig]], plots: bool) -> dict[str, Any]:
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
    :class:`.chunks.GridChunk`); ``sys_path`` entries are added so plug-in modules import on Ray."""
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
