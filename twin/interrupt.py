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
(twin.record.writer wraps every writer call in it). The ``twin`` program's handlers call
:func:`defer`; for a library caller whose SIGINT or SIGTERM still has Python's default
(``KeyboardInterrupt``, or the default action: termination), :func:`hold_default_signals`
puts in its place, while a recorder is open, a handler that holds the signal inside such a
section and acts as the default did everywhere else (installing a handler per message would
cost ~30 us a message: it is done once per recording).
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


#: The handlers :func:`hold_default_signals` replaced (signal -> the default it stands for),
#: and how many holders are open.
_replaced: dict[int, object] = {}
_holders = 0


def _as_default(signum: int, frame) -> None:
    """The stand-in for a default handler: hold the signal inside :class:`deferred_signals`,
    else act as the replaced default would have (raise ``KeyboardInterrupt``, or restore the
    default action and take it: termination by the signal)."""
    if defer(signum):
        return
    old = _replaced.get(signum, signal.SIG_DFL)
    if old is signal.default_int_handler:
        raise KeyboardInterrupt
    signal.signal(signum, signal.SIG_DFL)
    signal.raise_signal(signum)


def hold_default_signals() -> None:
    """From now until the matching :func:`release_default_signals`: SIGINT and SIGTERM, where
    their handler is Python's default, go through a stand-in that holds them inside
    :class:`deferred_signals` (module docstring). Handlers set by the program (the ``twin``
    CLI's, a caller's own) are left alone. Only in the main thread; nested holders count."""
    global _holders
    if threading.current_thread() is not threading.main_thread():
        return
    if _holders == 0:
        for sig in (signal.SIGINT, signal.SIGTERM):
            cur = signal.getsignal(sig)
            if cur is signal.default_int_handler or cur == signal.SIG_DFL:
                _replaced[sig] = cur
                signal.signal(sig, _as_default)
    _holders += 1


def release_default_signals() -> None:
    """End one :func:`hold_default_signals`; the last one puts the defaults back (where the
    stand-in is still installed: a handler set meanwhile is kept)."""
    global _holders
    if threading.current_thread() is not threading.main_thread() or _holders == 0:
        return
    _holders -= 1
    if _holders == 0:
        for sig, old in _replaced.items():
            if signal.getsignal(sig) is _as_default:
                signal.signal(sig, old)
        _replaced.clear()
