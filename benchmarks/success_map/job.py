"""What the executors and the store need of a chunk, whatever its job kind (map or ceiling), and
the part of a chunk both kinds share (:class:`CellChunk`)."""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from ballcatch_env import BallCatchConfig

__all__ = ["CellChunk", "GridChunk", "split_cells"]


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
