"""Chunks: what any grid job's unit of work is, and the success map's chunk and how it runs.

:class:`GridChunk` is what the executors and the store need of a chunk, whatever its job
kind (map or ceiling); :class:`CellChunk` holds the part both kinds share. A map
:class:`Chunk` is some cells, one controller, one plant. All episodes of a chunk go through
one :class:`ballcatch_env.BallCatchVectorEnv` batch (:func:`benchmarks.episodes.run_episodes`),
each sub-env pinned to its cell's initial condition and seeded with its episode's seed; the
episodes equal those of single envs reset with the same seed and options.
"""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np

from ballcatch_env import BallCatchConfig, BallCatchVectorEnv

from ..episodes import run_episodes
from .specs import ControllerSpec

__all__ = ["COLUMNS", "CSV_COLUMNS", "TIMING_COLUMNS", "CellChunk", "Chunk", "ChunkCancelled", "GridChunk",
           "run_chunk", "split_cells"]

class GridChunk(Protocol):
    """A unit of grid work: some cells of one job (a controller or a rule set) on one plant.

    :class:`.chunks.Chunk` (episodes of a controller) and :class:`.ceiling_job.CeilingChunk`
    (the ceiling under a rule set) are the two kinds. Each cell has its own seeds and key,
    so cutting a chunk (:meth:`split`) changes no result.
    """

    cells: tuple[tuple[Any, ...], ...]
    seeds: tuple[Any, ...]
    keys: tuple[str, ...]

    @property
    def dynamics(self) -> str:
        """The plant (its env config's ``dynamics``)."""

    @property
    def label(self) -> str:
        """The job's name (a controller label, ``ceiling-<rules>``); names the chunk's store file."""

    @property
    def n_episodes(self) -> int:
        """Rows the chunk gives."""

    def split(self, k: int) -> tuple[GridChunk, GridChunk]:
        """The first ``k`` cells and the rest."""

    def run(self, stop: threading.Event | None = None) -> list[dict[str, Any]]:
        """The chunk's rows, each with its cell's key in ``cell_key``."""


C = TypeVar("C", bound="CellChunk")


def split_cells(chunk: C, k: int) -> tuple[C, C]:
    """A chunk's first ``k`` cells and the rest, each cell with its own seeds and key."""
    head = dataclasses.replace(chunk, cells=chunk.cells[:k], seeds=chunk.seeds[:k], keys=chunk.keys[:k])
    rest = dataclasses.replace(chunk, cells=chunk.cells[k:], seeds=chunk.seeds[k:], keys=chunk.keys[k:])
    return head, rest


@dataclass(frozen=True)
class CellChunk:
    """Some cells of one grid job on one plant, each with its seeds and store key.

    The fields both job kinds share; :class:`.chunks.Chunk` adds its ``controller`` and
    :class:`.ceiling_job.CeilingChunk` its ``rules`` (keyword fields), each its ``run``.

    Attributes
    ----------
    config : BallCatchConfig
        The plant's env config (its ``dynamics`` names the plant).
    cells : tuple
        Per cell, a tuple whose first item is the cell's index in the grid.
    seeds : tuple
        Per cell, its seeds.
    keys : tuple
        Per cell, its key in the resume store.
    """

    config: BallCatchConfig
    cells: tuple[tuple[Any, ...], ...]
    seeds: tuple[Any, ...]
    keys: tuple[str, ...]

    @property
    def dynamics(self) -> str:
        """The plant, ``"linear"`` or ``"nonlinear"`` (the config's)."""
        return self.config.dynamics

    def split(self: C, k: int) -> tuple[C, C]:
        """The first ``k`` cells and the rest (:func:`split_cells`)."""
        return split_cells(self, k)


# Column name -> type, in CSV order. ``cell_key`` identifies the cell's configuration in
# the resume store (it is dropped from episodes.csv).
COLUMNS: dict[str, type] = {
    "controller": str, "dynamics": str, "cell": int, "episode": int,
    "p_z0": float, "p_x0": float, "v_bz": float, "p_y0": float, "seed": int,
    "success": int, "outcome": str, "steps": int, "catch_time": float, "catch_speed": float,
    "catch_distance": float, "min_distance": float, "constraint_violations": int,
    "compute_ms_mean": float, "compute_ms_max": float, "fallbacks": int, "max_cost": float,
    "cell_key": str,
}
CSV_COLUMNS = [c for c in COLUMNS if c != "cell_key"]
TIMING_COLUMNS = ("compute_ms_mean", "compute_ms_max")
Rows = list[dict[str, Any]]


@dataclass(frozen=True)
class Chunk(CellChunk):
    """A unit of work: some cells, all their episodes, one controller, one plant.

    ``Chunk(config, cells, seeds, keys, controller=spec)``: the fields of
    :class:`CellChunk` (``cells`` as ``(cell_index, p_z0, p_x0, v_bz)``, ``seeds`` per
    cell the tuple of its episodes' seeds) and the controller.

    Attributes
    ----------
    controller : ControllerSpec
    """

    controller: ControllerSpec = field(kw_only=True)

    @property
    def label(self) -> str:
        """The controller's label (names the chunk's file in the store)."""
        return self.controller.label

    def run(self, stop: threading.Event | None = None) -> Rows:
        """:func:`run_chunk` of this chunk."""
        return run_chunk(self, stop)

    @property
    def n_episodes(self) -> int:
        return sum(len(s) for s in self.seeds)


def _contiguous_runs(seeds: list[int]) -> list[tuple[int, int]]:
    """(begin, end) index ranges over which the seeds increase by one."""
    runs, begin = [], 0
    for i in range(1, len(seeds) + 1):
        if i == len(seeds) or seeds[i] != seeds[i - 1] + 1:
            runs.append((begin, i))
            begin = i
    return runs


class ChunkCancelled(Exception):
    """The chunk's ``stop`` event was set: its run gave up between two env steps."""


def run_chunk(chunk: Chunk, stop: threading.Event | None = None) -> Rows:
    """Run every episode of ``chunk``; one row per episode (keys of :data:`COLUMNS`),
    in cell then episode order. Raises :class:`ChunkCancelled` after the env step during
    which ``stop`` was set."""
    episodes = [(c, k, e, s) for c, k, seeds in zip(chunk.cells, chunk.keys, chunk.seeds)
                for e, s in enumerate(seeds)]
    rows: Rows = []
    seeds = [ep[3] for ep in episodes]
    for begin, end in _contiguous_runs(seeds):
        rows.extend(_run_batch(chunk, episodes[begin:end], stop))
    return rows


def _check_stop(stop: threading.Event | None) -> None:
    if stop is not None and stop.is_set():
        raise ChunkCancelled("the run was interrupted")


def _run_batch(chunk: Chunk, episodes: list, stop: threading.Event | None = None) -> Rows:
    from .workers import CACHE, controller_for

    policy = controller_for(chunk.controller, chunk.config)
    env = BallCatchVectorEnv(num_envs=len(episodes), **CACHE.env_kwargs(chunk.config, policy))
    cells = np.array([ep[0][1:] for ep in episodes])  # (n, 3): p_z0, p_x0, v_bz
    res = run_episodes(env, policy, seed=episodes[0][3],
                       options={"p_z0": cells[:, 0], "p_x0": cells[:, 1], "v_bz": cells[:, 2]},
                       on_step=lambda: _check_stop(stop))
    env.close()
    rows = []
    for i, ((cell, z, x, v), key, e, seed) in enumerate(episodes):
        rows.append({
            "controller": chunk.controller.label, "dynamics": chunk.dynamics, "cell": int(cell),
            "episode": int(e), "p_z0": float(z), "p_x0": float(x), "v_bz": float(v),
            "p_y0": float(res.p_y0[i]), "seed": int(seed), "success": int(res.success[i]),
            "outcome": str(res.outcome[i]), "steps": int(res.steps[i]),
            "catch_time": float(res.catch_time[i]), "catch_speed": float(res.catch_speed[i]),
            "catch_distance": float(res.catch_distance[i]),
            "min_distance": float(res.min_distance[i]),
            "constraint_violations": int(res.constraint_violations[i]),
            "compute_ms_mean": float(res.compute_ms_mean[i]), "compute_ms_max": float(res.compute_ms_max[i]),
            "fallbacks": int(res.fallbacks[i]), "max_cost": float(res.max_cost[i]), "cell_key": key,
        })
    return rows
