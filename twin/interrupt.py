"""A stop request shared by the ``twin`` program's signal handlers and the loops that wait,
and sections that a signal must not cut in two.

SIGINT and SIGTERM raise in the main thread, but the exception is lost where Python runs code
with exceptions ignored (a fork's at-fork handlers as a local pool starts its workers, a
``__del__``): the handler also sets this request, and a loop that waits for others
(:func:`twin.batch.run.run_chunks`) looks at it. It lives in the kit, not the batch stage, so
that the CLI installs its handlers without importing the batch machinery (multiprocessing,
concurrent pools) for commands that never start one.

:class:`deferred_signals` holds a signal that arrives inside it until its end: an MCAP writer
interrupted between taking a chunk's messages and writing them (while it compresses them)
has counted messages the file never gets, and the recording no longer reads
(twin.record.writer wraps every writer call in it).
"""

from __future__ import annotations

import signal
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


#: Depth of :class:`deferred_signals` in the main thread, and the signals it holds.
_depth = 0
_pending: list[int] = []


def defer(signum: int) -> bool:
    """For a signal handler: hold ``signum`` when the main thread is inside
    :class:`deferred_signals` (it is raised again at the section's end; True), else False (the
    handler acts now)."""
    if _depth > 0:
        _pending.append(signum)
        return True
    return False


class deferred_signals:  # noqa: N801  (used as a context manager, like contextlib's)
    """Inside it, a handler that calls :func:`defer` holds its signal; at the end of the
    outermost section the first held signal is raised again, so the handler runs then. Only
    in the main thread (where Python runs signal handlers); elsewhere it does nothing. A
    class, not a generator: it wraps every message a recorder writes (~0.3 us)."""

    __slots__ = ("_main",)

    def __enter__(self) -> None:
        global _depth
        self._main = threading.current_thread() is threading.main_thread()
        if self._main:
            _depth += 1

    def __exit__(self, *exc) -> None:
        global _depth
        if not self._main:
            return
        _depth -= 1
        if _depth == 0 and _pending:
            signum = _pending[0]
            _pending.clear()
            signal.raise_signal(signum)
