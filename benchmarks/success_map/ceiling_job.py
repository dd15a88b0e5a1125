"""The ceiling as a job kind of the success-map pipeline: a rule set in place of a controller.

A :class:`CeilingChunk` is some cells of one (plant, rule set); each cell's row says whether
its start (the p_y0 of the cell's first seeded episode) can be caught at all
(:func:`controllers.catch.start.catchable`). The chunks run on the map's executors
(:func:`.executors.run_chunks`, local processes or Ray), are stored by the map's
self-checking :class:`.store.ResultStore` in ``OUT/ceiling_cells/`` under keys from
:func:`.plan.cell_keys` (the code fingerprint, the env config, the rule set, the cell and
its seed), and ``OUT/ceiling.csv`` is written by :func:`benchmarks.files.csv_text`. A rerun
of the same command reuses every stored cell; a torn or edited chunk file is moved aside
and its cells recomputed; ``OUT/.ceiling.lock`` refuses a second run into the same OUT.
"""

from __future__ import annotations

import csv
import logging
import math
import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ballcatch_env import DYNAMICS, BallCatchConfig, BallCatchEnv
from controllers.catch import RULE_SETS
from controllers.catch.start import catchable, nonlinear_bound

from ..files import atomic_write, csv_text, output_dir
from .chunks import CellChunk, ChunkCancelled
from .executors import check_executor, run_chunks
from .fingerprint import code_hash
from .grid import Grid, as_grid, cell_keys, check_int, check_names, plant_configs, seed_of
from .store import OutputLock, ResultStore

__all__ = ["COLUMNS", "CSV_COLUMNS", "LOCK_NAME", "STORE_NAME", "CeilingChunk", "ceiling_of", "cell_p_y0",
           "compute_ceiling", "read_ceiling"]

logger = logging.getLogger(__name__)

#: Column name -> type of a stored ceiling row, in CSV order (``cell_key`` stays in the store;
#: a start that cannot be caught has no ``earliest_catch_time``: NaN there, None in the rows).
COLUMNS: dict[str, type] = {
    "dynamics": str, "rules": str, "cell": int, "p_z0": float, "p_x0": float, "v_bz": float, "p_y0": float,
    "seed": int, "catchable": int, "bound": str, "earliest_catch_time": float, "cell_key": str,
}
CSV_COLUMNS = tuple(c for c in COLUMNS if c != "cell_key")
#: The lock file of a ceiling run in ``OUT`` (beside the success map's ``.lock``, which a
#: ``ballcatch-benchmark --ceiling`` run holds while it computes the ceiling into the same OUT).
LOCK_NAME = ".ceiling.lock"
#: The ceiling's store folder in ``OUT``.
STORE_NAME = "ceiling_cells"
Rows = list[dict[str, Any]]


@dataclass(frozen=True)
class CeilingChunk(CellChunk):
    """Some cells of the ceiling of one (plant, rule set); a :class:`.chunks.GridChunk`.

    ``CeilingChunk(config, cells, seeds, keys, rules=rule)``: the fields of
    :class:`.chunks.CellChunk` (``cells`` as ``(cell_index, p_z0, p_x0, v_bz, p_y0)``, ``seeds``
    per cell the seed of its first episode, which drew its p_y0) and the rule set.

    Attributes
    ----------
    rules : str
        A rule set of :data:`controllers.catch.RULE_SETS`.
    """

    rules: str = field(kw_only=True)

    @property
    def label(self) -> str:
        return f"ceiling-{self.rules}"

    @property
    def n_episodes(self) -> int:
        return len(self.cells)

    def run(self, stop: threading.Event | None = None) -> Rows:
        """One row per cell (keys of :data:`COLUMNS`); raises :class:`.chunks.ChunkCancelled`
        before the next cell once ``stop`` is set."""
        rows = []
        for (c, z, x, v, p_y0), seed, key in zip(self.cells, self.seeds, self.keys):
            if stop is not None and stop.is_set():
                raise ChunkCancelled("the run was interrupted")
            r = catchable(self.config, z, x, v, p_y0, self.rules)
            t = r.earliest_catch_time
            rows.append({"dynamics": self.dynamics, "rules": self.rules, "cell": c, "p_z0": z, "p_x0": x,
                         "v_bz": v, "p_y0": p_y0, "seed": seed, "catchable": int(r.catchable),
                         "bound": r.bound, "earliest_catch_time": math.nan if t is None else float(t),
                         "cell_key": key})
        return rows


def cell_p_y0(config: BallCatchConfig, cells: Sequence[tuple[float, float, float]], seed: int,
              episodes_per_cell: int = 1) -> list[tuple[int, float]]:
    """(episode seed, p_y0) of each cell's first episode, drawn by the env from that seed."""
    env = BallCatchEnv(**config.to_dict())
    out = []
    for c, (z, x, v) in enumerate(cells):
        s = seed_of(seed, c, 0, episodes_per_cell)
        _, info = env.reset(seed=s, options={"p_z0": z, "p_x0": x, "v_bz": v})
        out.append((s, float(info["p_y0"])))
    return out


def compute_ceiling(out: str | Path, grid: str | Grid = "paper", dynamics: Sequence[str] = ("linear",),
                    rules: Sequence[str] = RULE_SETS, seed: int = 0, env_kwargs: dict[str, Any] | None = None,
                    episodes_per_cell: int = 1, workers: int | None = None, chunk_cells: int = 24,
                    progress: bool = True, executor: str = "local",
                    ray_address: str | None = None) -> Rows:
    """Compute (or resume) the ceiling of every (plant, rule set, cell); writes ``OUT/ceiling.csv``.

    The cell's p_y0 is the one its first seeded episode draws (seed ``seed * 1_000_000 + cell *
    episodes_per_cell``, as in the benchmark), 0 with ``p_y0_range=(0, 0)``.

    Parameters
    ----------
    workers : int, optional
        Local workers including this process (default up to 2; capped at the cores).
    executor : {"local", "ray"}
        Where the chunks run (:func:`.executors.run_chunks`); results never depend on it.

    Returns
    -------
    list of dict
        One row per (plant, rule set, cell) with the keys of :data:`COLUMNS` (``catchable``
        0 or 1, ``earliest_catch_time`` None where not catchable), plants then rule sets then
        cells in grid order.

    Raises
    ------
    ValueError, TypeError
        On bad input, before any work.
    benchmarks.success_map.store.OutputBusy
        If another ceiling run holds ``out``.
    benchmarks.success_map.executors.ChunkFailures
        If chunks raised; the finished ones are stored and a rerun resumes.
    """
    dynamics = check_names("dynamics", dynamics, DYNAMICS)
    check_names("rules", rules, RULE_SETS)
    check_int("seed", seed, 0)
    check_int("episodes_per_cell", episodes_per_cell, 1)
    grid = as_grid(grid)
    return ceiling_of(out, grid, plant_configs(dynamics, env_kwargs), rules, seed, episodes_per_cell,
                      workers, chunk_cells, progress, executor, ray_address)


def ceiling_of(out: str | Path, grid: Grid, configs: Sequence[BallCatchConfig], rules: Sequence[str],
               seed: int, episodes_per_cell: int, workers: int | None = None, chunk_cells: int = 24,
               progress: bool = True, executor: str = "local", ray_address: str | None = None) -> Rows:
    """:func:`compute_ceiling` of a grid job's own configs (one per plant, used as they are;
    the success map passes its plan's)."""
    rules = check_names("rules", rules, RULE_SETS)
    workers = max(1, min(2, os.cpu_count() or 1)) if workers is None else workers
    check_int("workers", workers, 1)
    check_int("chunk_cells", chunk_cells, 1)
    if any(c.dynamics == "nonlinear" for c in configs):
        nonlinear_bound()  # fail now, not in a worker
    workers = check_executor(executor, workers)  # capped at the cores (local), with a warning
    out = output_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    with OutputLock(out, LOCK_NAME):
        store = ResultStore(out, STORE_NAME, COLUMNS)
        store.remove_temporaries()
        stored = store.load()
        wanted, chunks = _chunks(stored, grid, configs, rules, seed, episodes_per_cell, chunk_cells)
        run_chunks(chunks, store, executor, workers, ray_address, progress, desc="ceiling", unit=" cells",
                   stored=stored)
        rows = [_typed(stored[k][0]) for k in wanted]
        atomic_write(out / "ceiling.csv", csv_text(CSV_COLUMNS, [_blank(r) for r in rows]))
        return rows


def _chunks(done: dict[str, Rows], grid: Grid, configs: Sequence[BallCatchConfig], rules: Sequence[str],
            seed: int, episodes_per_cell: int, chunk_cells: int) -> tuple[list[str], list[CeilingChunk]]:
    """Every wanted key in output order, and the chunks of the cells the store lacks."""
    code = code_hash([Path(__file__)])
    wanted: list[str] = []
    chunks: list[CeilingChunk] = []
    for config in configs:
        draws = cell_p_y0(config, grid.cells, seed, episodes_per_cell)
        for rule in rules:
            keys = cell_keys({"ceiling": rule, "code": code}, config, grid.cells, [(s,) for s, _ in draws])
            wanted += keys
            todo = [c for c, k in enumerate(keys) if k not in done]
            for i in range(0, len(todo), chunk_cells):
                part = todo[i:i + chunk_cells]
                cells = tuple((c, *grid.cells[c], draws[c][1]) for c in part)
                chunks.append(CeilingChunk(config, cells, tuple(draws[c][0] for c in part),
                                           tuple(keys[c] for c in part), rules=rule))
    return wanted, chunks


def _typed(stored: dict[str, Any]) -> dict[str, Any]:
    t = stored["earliest_catch_time"]
    return {**stored, "earliest_catch_time": None if math.isnan(t) else t}


def _blank(row: dict[str, Any]) -> dict[str, Any]:
    t = row["earliest_catch_time"]
    return {**row, "earliest_catch_time": "" if t is None else t}


def read_ceiling(path: str | Path) -> Rows:
    """Rows of a ``ceiling.csv`` with typed values (catchable as bool, time None where empty)."""
    with Path(path).open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r["cell"], r["seed"], r["catchable"] = int(r["cell"]), int(r["seed"]), r["catchable"] == "1"
        for c in ("p_z0", "p_x0", "v_bz", "p_y0"):
            r[c] = float(r[c])
        r["earliest_catch_time"] = float(r["earliest_catch_time"]) if r["earliest_catch_time"] else None
    return rows
