"""A stop request shared by the ``twin`` program's signal handlers and the loops that wait.

SIGINT and SIGTERM raise in the main thread, but the exception is lost where Python runs code
with exceptions ignored (a fork's at-fork handlers as a local pool starts its workers, a
``__del__``): the handler also sets this request, and a loop that waits for others
(:func:`twin.batch.run.run_chunks`) looks at it. It lives in the kit, not the batch stage, so
that the CLI installs its handlers without importing the batch machinery (multiprocessing,
concurrent pools) for commands that never start one.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

_stop = threading.Event()

#: Called with the signal number when SIGINT or SIGTERM arrives while a ``local:N`` cluster
#: is starting; the CLI sets it to print its one line and end the process at once
#: (:func:`twin.batch.run._start_local`). None (a library caller): the interrupt is raised.
on_startup_signal: Callable[[int], None] | None = None


def request_stop(stop: bool = True) -> None:
    """Ask the running batch wait to stop at its next look (``stop=False`` clears the
    request)."""
    if stop:
        _stop.set()
    else:
        _stop.clear()


def stop_requested() -> bool:
    """Whether a stop was asked for (:func:`request_stop`) and not cleared."""
    return _stop.is_set()
