"""The result store of a success map: self-checking chunk files, the ``--out`` lock, the outputs.

:class:`ResultStore` keeps one small CSV per finished chunk under ``<out>/cells/``, written
atomically (a uniquely named temporary file, fsync, ``os.replace``) as soon as the chunk
finishes, so an interrupted run loses no finished chunk. Each file ends in a trailer line
``# ballcatch-chunk v2 rows=<n> sha256=<digest of everything before it>``; a file whose
trailer is missing or does not match (cut short, edited, unreadable) is logged with its
path, moved aside to ``cells/damaged/`` and its cells are recomputed. Each row carries
its cell's key, a hash of everything the cell's result depends on; a rerun reuses
exactly the cells whose key it finds complete, whatever chunk they were stored with.

:class:`OutputLock` holds an exclusive lock on ``<out>/.lock`` for the whole run: a second
run into the same ``--out`` refuses at once with :class:`OutputBusy` (it does not wait).
The lock dies with its process, so a killed run never leaves a stale lock.

:func:`write_outputs` writes the tables; while a run is under way ``<out>/STALE`` says
that ``episodes.csv``, ``summary.*`` and the maps there (if any) are not this run's: they
are written as a set and the marker goes only after the last of them.
"""

from __future__ import annotations

import csv
import hashlib
import io
import logging
import os
import re
import tempfile
import time
from pathlib import Path
from typing import Any

from ..files import atomic_write, csv_text, output_dir
from .chunks import COLUMNS, GridChunk, Rows

__all__ = ["STALE_MARKER", "OutputBusy", "OutputLock", "ResultStore", "check_out", "clear_stale",
           "mark_stale", "parse_row"]

logger = logging.getLogger(__name__)

STALE_MARKER = "STALE"
_TRAILER_RE = re.compile(r"^# ballcatch-chunk v2 rows=(\d+) sha256=([0-9a-f]{64})$")


class OutputBusy(RuntimeError):
    """Another run holds the lock on this output directory."""


def parse_row(raw: dict[str, str], columns: dict[str, type] = COLUMNS) -> dict[str, Any]:
    """Typed row from a CSV row of strings (``columns``' order and types, default the map's)."""
    row: dict[str, Any] = {}
    for name, typ in columns.items():
        value = raw.get(name)
        if value is None:
            raise ValueError(f"row lacks column {name!r}")
        row[name] = float(value) if typ is float else (int(value) if typ is int else value)
    return row


def check_out(out: str | os.PathLike) -> Path:
    """The output directory, created; raises ValueError if it cannot be (before any work)."""
    out = output_dir(out)
    try:
        (out / "cells").mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out / "cells", prefix=".probe.", suffix=".tmp")
        probe.close()
    except OSError as exc:
        raise ValueError(f"--out {str(out)!r} is not a writable directory: {exc.strerror or exc}") from None
    return out


class OutputLock:
    """Exclusive lock on ``<out>/.lock`` (see the module docstring); a context manager."""

    def __init__(self, out: str | os.PathLike, name: str = ".lock") -> None:
        self.path = Path(out) / name
        self._fh: Any = None

    def acquire(self) -> OutputLock:
        try:
            import fcntl
        except ImportError:  # no flock (Windows): no protection, say so
            logger.warning("no file locking on this platform: do not run two benchmarks into %s",
                           self.path.parent)
            return self
        try:  # never through a link: a .lock symlink would have its target truncated
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
        except OSError as exc:
            if self.path.is_symlink():
                raise ValueError(f"{self.path} is a symbolic link; the lock file is opened without following "
                                 "links: remove it (or choose another --out)") from None
            raise ValueError(f"cannot open the lock file {self.path}: {exc.strerror}") from None
        fh = open(fd, "r+", encoding="utf-8")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "?"
            fh.close()
            raise OutputBusy(f"another run (pid {holder}) is writing to {self.path.parent}; wait for it "
                             "to finish or choose another --out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def release(self) -> None:
        if self._fh is not None:
            self._fh.close()  # closing drops the flock
            self._fh = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


class ResultStore:
    """Self-checking per-chunk CSV files of finished episodes under ``<out_dir>/cells``.

    Parameters
    ----------
    out_dir : str or Path
        The benchmark's output directory.
    name : str
        The store's folder in ``out_dir``: ``cells`` for the map, ``ceiling_cells`` for the ceiling.
    columns : dict
        Column name -> type of a stored row (the job kind's), ``cell_key`` among them.
    """

    def __init__(self, out_dir: str | os.PathLike, name: str = "cells",
                 columns: dict[str, type] = COLUMNS) -> None:
        if "cell_key" not in columns:
            raise ValueError("a stored row needs a 'cell_key' column")
        self.dir = Path(out_dir) / name
        self.columns = columns
        self.damaged: list[Path] = []

    def remove_temporaries(self) -> None:
        """Delete temporary files a killed run left (call with the lock held)."""
        if self.dir.is_dir():
            for tmp in self.dir.glob(".*.tmp"):
                tmp.unlink(missing_ok=True)

    def load(self) -> dict[str, Rows]:
        """Stored rows grouped by cell key; damaged files are moved aside (module docstring)."""
        cells: dict[str, Rows] = {}
        if not self.dir.is_dir():
            return cells
        for path in sorted(self.dir.glob("*.csv")):
            try:
                rows = self._read(path)
            except (OSError, ValueError, UnicodeDecodeError, csv.Error) as exc:
                self._move_aside(path, exc)
                continue
            for row in rows:
                cells.setdefault(row["cell_key"], []).append(row)
        return cells

    def _read(self, path: Path) -> Rows:
        data = path.read_bytes()
        body, _, last = data.rstrip(b"\n").rpartition(b"\n")
        m = _TRAILER_RE.match(last.decode("utf-8", "replace"))
        if m is None:
            raise ValueError("no valid trailer (cut short or not written by this version)")
        body += b"\n"
        if hashlib.sha256(body).hexdigest() != m.group(2):
            raise ValueError("checksum mismatch (edited or corrupted)")
        rows = [parse_row(r, self.columns) for r in csv.DictReader(io.StringIO(body.decode("utf-8")))]
        if len(rows) != int(m.group(1)):
            raise ValueError(f"{len(rows)} rows, the trailer says {m.group(1)}")
        return rows

    def _move_aside(self, path: Path, exc: BaseException) -> None:
        aside = self.dir / "damaged" / f"{path.name}.{time.strftime('%Y%m%dT%H%M%S')}"
        try:
            aside.parent.mkdir(exist_ok=True)
            os.replace(path, aside)
        except OSError as move_exc:
            logger.warning("damaged result file %s (%s) could not be moved aside: %s", path, exc, move_exc)
            return
        self.damaged.append(aside)
        logger.warning("damaged result file %s: %s; moved to %s, its cells are recomputed", path, exc, aside)

    def chunk_path(self, chunk: GridChunk) -> Path:
        """File of a chunk: its job's label, plant and a hash of its cell keys."""
        label = re.sub(r"[^\w.-]+", "_", chunk.label)[-40:]
        digest = hashlib.sha256("\n".join(chunk.keys).encode()).hexdigest()[:16]
        return self.dir / f"{label}-{chunk.dynamics}-{digest}.csv"

    def write(self, chunk: GridChunk, rows: Rows) -> Path:
        """Write a finished chunk's rows atomically, with its trailer; returns the file."""
        self.dir.mkdir(parents=True, exist_ok=True)
        body = csv_text(list(self.columns), rows)
        digest = hashlib.sha256(body.encode("utf-8")).hexdigest()
        trailer = f"# ballcatch-chunk v2 rows={len(rows)} sha256={digest}\n"
        return atomic_write(self.chunk_path(chunk), body + trailer)


def mark_stale(out: Path) -> None:
    """Say that the outputs in ``out`` are not (yet) this run's."""
    atomic_write(out / STALE_MARKER, "A success-map run into this directory started and has not finished:\n"
                 "episodes.csv, summary.json, summary.txt and the maps here (if any) are from an earlier "
                 "run or incomplete.\nRerun the same command to resume; this file goes when it finishes.\n")


def clear_stale(out: Path) -> None:
    (out / STALE_MARKER).unlink(missing_ok=True)
