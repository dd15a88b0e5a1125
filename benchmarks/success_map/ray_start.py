"""Starting Ray for ``--executor ray`` so that the run's own signal handling stays in charge.

- :func:`import_ray` imports Ray with its C++ crash handler off
  (``RAY_DISABLE_FAILURE_SIGNAL_HANDLER``, unless set already): that handler also takes
  SIGTERM, dumps a stack and aborts the process (status 134).
- :func:`init_ray` runs ``ray.init`` with SIGINT and SIGTERM deferred until it returns, and
  without the SIGTERM handler ``ray.init`` installs in the main thread (``sys.exit(15)``).
  That handler raises wherever the main thread is, also where Python ignores exceptions (the
  SIGTERM then goes unnoticed and the run ends with status 0), and an exception in the middle
  of ``ray.init`` leaves the processes it started running. A signal that arrives while Ray
  starts stops the run once Ray has started; a second one stops it at once.

``ray.init`` runs in the main thread on purpose: Ray ties its processes' lives to the thread
that started them (a parent-death signal), so a Ray started from a helper thread dies when
that thread ends.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from ..interrupts import signals_deferred

__all__ = ["import_ray", "init_ray"]


def import_ray() -> Any:
    """The ``ray`` module, imported with Ray's C++ crash handler off (module docstring)."""
    os.environ.setdefault("RAY_DISABLE_FAILURE_SIGNAL_HANDLER", "1")  # read when ray is imported
    try:
        import ray
    except ImportError as exc:
        raise ImportError("--executor ray needs the optional 'ray' extra: "
                          "pip install 'ballcatch[ray]'") from exc
    return ray


@contextmanager
def _no_sigterm_handler_from_ray(ray: Any) -> Iterator[None]:
    """Within the block, ``ray.init`` sets no SIGTERM handler of its own (it sets it through
    ``ray._private.utils.set_sigterm_handler``; where a Ray release has no such function, the
    handlers are put back by the caller after ``ray.init`` as before)."""
    utils = getattr(getattr(ray, "_private", None), "utils", None)
    original = getattr(utils, "set_sigterm_handler", None)
    if original is None:
        yield
        return
    utils.set_sigterm_handler = lambda handler: None
    try:
        yield
    finally:
        utils.set_sigterm_handler = original


def init_ray(ray: Any, address: str) -> None:
    """``ray.init(address)`` without a dashboard or worker logs on the driver, signals deferred.

    Raises
    ------
    KeyboardInterrupt
        (:class:`..interrupts.Terminated` for SIGTERM) after ``ray.init`` returned, if a signal
        arrived meanwhile; the caller shuts Ray down.
    """
    with signals_deferred(), _no_sigterm_handler_from_ray(ray):
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
