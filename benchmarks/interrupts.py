"""How the command lines stop: Ctrl-C, SIGTERM and a closed stdout, the same in each.

- :func:`interrupts_raise`: within it, SIGINT raises ``KeyboardInterrupt`` and SIGTERM
  raises :class:`Terminated` (a ``KeyboardInterrupt``) in the main thread, so a run stops
  through the same ``finally`` blocks (workers stopped, partial files removed) either way.
- :func:`interrupt_status`: the exit status for one: 130 for SIGINT, 143 for SIGTERM
  (128 + the signal, what a shell reports for a process the signal ended). The signal that
  arrived first decides, also where a library turned the exception into a plain
  ``KeyboardInterrupt`` (Ray's ``ray.wait`` does).
- :func:`signals_deferred`: within it, SIGINT and SIGTERM are recorded, not raised, so that a
  shutdown in progress (Ray's) is not cut in half.
- :func:`stopped`: the one line and status of a resumable run that an interrupt or a write
  error stopped.
- :func:`closed_stdout`: the status when stdout is a pipe whose reader left (``| head``):
  141 (128 + SIGPIPE), and stdout pointed at ``os.devnull`` so that the interpreter's
  final flush raises no second BrokenPipeError; :func:`printed` prints a report that way.
- :func:`job_status`: a resumable job's body and its exit status, the same for each grid
  job's command line (the success map, the ceiling).
- :func:`std_streams_open`: a standard stream the parent closed (``cmd >&-``) is opened on
  ``os.devnull``, so that the output goes nowhere instead of raising (Python leaves
  ``sys.stdout`` None then), and no file the run opens takes the free descriptor 1 or 2
  (where anything written to stdout or stderr would land in it).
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
           "job_status", "printed", "restore_handlers_after", "signals_deferred", "std_streams_open",
           "stopped"]

T = TypeVar("T")

#: Exit status of a command whose stdout reader went away.
SIGPIPE_STATUS = 128 + 13


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C's KeyboardInterrupt."""


#: The signals received within :func:`interrupts_raise`, in order.
_received: list[int] = []


def _raise_interrupt(signum: int, frame: Any) -> None:
    _received.append(signum)
    raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt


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
    _received.clear()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    previous_int = signal.signal(signal.SIGINT, _raise_interrupt)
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


@contextmanager
def signals_deferred() -> Iterator[None]:
    """The first SIGINT or SIGTERM within the block is recorded, not raised (main thread only).

    On leaving, the handlers are put back and a recorded signal is then raised as the handler
    in place before raises it (:func:`interrupts_raise`'s: KeyboardInterrupt / Terminated),
    unless the block is left by an exception already (the run is stopping anyway). A second
    signal within the block goes to that handler at once: pressing Ctrl-C again insists.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    late: list[int] = []
    saved: dict[int, Any] = {}

    def record(signum: int, frame: Any) -> None:
        if not late:
            late.append(signum)
        else:
            _deliver(saved[signum], signum)

    saved.update({s: signal.signal(s, record) for s in (signal.SIGINT, signal.SIGTERM)})
    raising = True
    try:
        yield
        raising = False
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)
        if late and not raising:
            _deliver(saved[late[0]], late[0])


def _deliver(handler: Any, signum: int) -> None:
    """Run ``handler`` (a signal's saved handler) for ``signum``, or send the signal again
    when it is the default action or ignored."""
    if callable(handler):
        handler(signum, None)
    else:
        os.kill(os.getpid(), signum)


def interrupt_status(exc: KeyboardInterrupt) -> int:
    """130 for Ctrl-C (SIGINT), 143 for SIGTERM: the first signal :func:`interrupts_raise`
    received, else by the exception's type (:class:`Terminated` is SIGTERM's)."""
    if _received:
        return 128 + _received[0]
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


def std_streams_open() -> None:
    """Open each of stdin, stdout and stderr that the parent left closed on ``os.devnull``
    (its descriptor and its ``sys`` stream; module docstring)."""
    for fd, name in ((0, "stdin"), (1, "stdout"), (2, "stderr")):
        try:
            os.fstat(fd)
        except OSError:
            devnull = os.open(os.devnull, os.O_RDONLY if fd == 0 else os.O_WRONLY)
            if devnull != fd:
                os.dup2(devnull, fd)
                os.close(devnull)
        if getattr(sys, name) is None:
            setattr(sys, name, open(fd, "r" if fd == 0 else "w", encoding="utf-8", closefd=False))
