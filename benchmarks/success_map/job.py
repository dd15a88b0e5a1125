"""What the executors and the store need of a chunk, whatever its job kind (map or ceiling)."""

from __future__ import annotations

import dataclasses
import threading
from typing import Any, Protocol, TypeVar

__all__ = ["GridChunk", "split_cells"]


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


C = TypeVar("C")


def split_cells(chunk: C, k: int) -> tuple[C, C]:
    """A frozen dataclass chunk's first ``k`` cells and the rest, each cell with its own seeds
    and key (the ``split`` of every job kind)."""
    head = dataclasses.replace(chunk, cells=chunk.cells[:k], seeds=chunk.seeds[:k], keys=chunk.keys[:k])
    rest = dataclasses.replace(chunk, cells=chunk.cells[k:], seeds=chunk.seeds[k:], keys=chunk.keys[k:])
    return head, rest
