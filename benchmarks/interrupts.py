"""How the command lines stop: Ctrl-C, SIGTERM and a closed stdout, the same in each.

- :func:`interrupts_raise`: within it, SIGINT raises ``KeyboardInterrupt`` and SIGTERM
  raises :class:`Terminated` (a ``KeyboardInterrupt``) in the main thread, so a run stops
  through the same ``finally`` blocks (workers stopped, partial files removed) either way.
- :func:`interrupt_status`: the exit status for one: 130 for SIGINT, 143 for SIGTERM
  (128 + the signal, what a shell reports for a process the signal ended).
- :func:`stopped`: the one line and status of a resumable run that an interrupt or a write
  error stopped.
- :func:`closed_stdout`: the status when stdout is a pipe whose reader left (``| head``):
  141 (128 + SIGPIPE), and stdout pointed at ``os.devnull`` so that the interpreter's
  final flush raises no second BrokenPipeError; :func:`printed` prints a report that way.
- :func:`job_status`: a resumable job's body and its exit status, the same for each grid
  job's command line (the success map, the ceiling).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

__all__ = ["SIGPIPE_STATUS", "Terminated", "closed_stdout", "interrupt_status", "interrupts_raise",
           "job_status", "printed", "restore_handlers_after", "stopped"]

T = TypeVar("T")

#: Exit status of a command whose stdout reader went away.
SIGPIPE_STATUS = 128 + 13


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C's KeyboardInterrupt."""


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated


@contextmanager
def interrupts_raise() -> Iterator[None]:
    """SIGINT raises KeyboardInterrupt and SIGTERM :class:`Terminated` in the main thread.

    Ctrl-C does so even where the parent process left SIGINT ignored (a process inherits
    an ignored SIGINT, and Python then keeps it ignored): a run started from such a parent
    would not stop. Outside the main thread this does nothing (signals go to the main
    thread only).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def restore_handlers_after(fn: Any, *args: Any, **kwargs: Any) -> Any:
    """Call ``fn`` and put back the SIGINT and SIGTERM handlers it replaced (``ray.init``
    installs its own, which turn SIGTERM into a stack dump and status 1)."""
    if threading.current_thread() is not threading.main_thread():
        return fn(*args, **kwargs)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return fn(*args, **kwargs)
    finally:
        for s, handler in saved.items():
            if handler is not None:
                signal.signal(s, handler)


def interrupt_status(exc: KeyboardInterrupt) -> int:
    """130 for Ctrl-C (SIGINT), 143 for SIGTERM (:class:`Terminated`)."""
    return 128 + (signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)


def stopped(prog: str, exc: BaseException, kept: object) -> int:
    """Say on stderr, in one line, why a resumable run stopped and that a rerun resumes it;
    returns the exit status: 130 / 143 for an interrupt, 1 for a write error (``OSError``).
    ``kept`` names where the finished chunks are."""
    if isinstance(exc, KeyboardInterrupt):
        print(f"{prog}: interrupted; finished chunks are kept in {kept}, rerun the same command to resume",
              file=sys.stderr)
        return interrupt_status(exc)
    print(f"{prog}: error: cannot write the results: {exc}; finished chunks are kept in {kept}, "
          "rerun to resume", file=sys.stderr)
    return 1


def closed_stdout() -> int:
    """Point stdout at ``os.devnull`` (its reader left) and return :data:`SIGPIPE_STATUS`."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass
    return SIGPIPE_STATUS


def printed(report: Callable[[], None]) -> int:
    """Run ``report`` (it prints) and flush stdout: 0, or :func:`closed_stdout`'s status."""
    try:
        report()
        sys.stdout.flush()
    except BrokenPipeError:
        return closed_stdout()
    return 0


def job_status(prog: str, job: Callable[[], T], kept: Callable[[], object],
               bad_input: tuple[type[BaseException], ...],
               failed: tuple[type[BaseException], ...]) -> tuple[int, T | None]:
    """``(0, job())``, or the exit status of a resumable job that stopped, with one line on stderr.

    2 for ``bad_input`` (nothing ran), 1 for ``failed`` (some chunks failed; the others are
    kept), 130 / 143 for an interrupt and 1 for a write error (:func:`stopped`, where
    ``kept()`` names the finished chunks' place); the job runs within :func:`interrupts_raise`.
    """
    try:
        with interrupts_raise():
            return 0, job()
    except bad_input as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2, None
    except failed as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1, None
    except (OSError, KeyboardInterrupt) as exc:
        return stopped(prog, exc, kept()), None
