"""Errors and diagnostics of the digital twin: subclasses of :class:`twin.errors.SimError` that
format their own message, and the route of MuJoCo's warnings into twin's own diagnostics.

MuJoCo warnings
---------------
MuJoCo reports a warning (a bad ``qacc``, a full contact buffer, a near-singular inertia, ...)
through its log handler; the default one prints it to the console and appends it to
``MUJOCO_LOG.TXT`` in the current directory. While the twin steps, :func:`capture_mujoco_warnings`
installs twin's handler instead (``mujoco.set_mju_user_warning``, the legacy hook that MuJoCo's
default handler calls in place of writing anything; docs/twin.md Sec. 4), so the text goes to
the run that caused it: the settle result's ``warnings`` and diagnosis, or the
:class:`TwinUnstable` that stops the run. Nothing is written to the current directory.
Warnings are routed per thread (``settle_batch`` runs twins on several threads); one raised on a
thread that is not running a twin goes to the handler installed before (if a Python one) or
becomes a Python :class:`MujocoWarning`. The hook is installed by the first twin run and the
previous one restored when the last ends.
"""

from __future__ import annotations

import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import mujoco

from twin.errors import SimError


class TwinBuildError(SimError, ValueError):
    """The twin cannot be built from these parameters; the message names the parameter."""


class TwinUnstable(SimError, RuntimeError):
    """The simulation went unstable and was stopped.

    Attributes:
        step: number of steps taken when it was detected (since the last reset).
        time: simulated time (the arm's time unit).
        reason: what went wrong (non-finite state, MuJoCo warning, exploding energy, ...).
        hint: what to change.
        warnings: MuJoCo's warnings of the run (their text), empty if it raised none.
    """

    cause = "unstable"

    def __init__(self, *, step: int, time: float, reason: str, hint: str,
                 warnings: tuple[str, ...] = ()):
        self.step = step
        self.time = time
        self.reason = reason
        self.hint = hint
        self.warnings = tuple(warnings)
        super().__init__(f"twin unstable at step {step} (t = {time:.6g}): {reason}. Hint: {hint}")

    @property
    def diagnosis(self) -> str:
        """Cause and remedy in one line, like ``SettleResult.diagnosis`` of a run that did not
        settle."""
        return f"unstable at step {self.step}: {self.reason}; {self.hint}"


class MujocoWarning(UserWarning):
    """A MuJoCo warning raised on a thread that is not running a twin while twin's handler is
    installed (see the module docstring)."""


_LOCAL = threading.local()
_LOCK = threading.Lock()
_STATE: dict = {"users": 0, "previous": None}


def _on_mujoco_warning(message: str) -> None:
    sink = getattr(_LOCAL, "sink", None)
    if sink is not None:
        sink.append(str(message).strip())
        return
    previous = _STATE["previous"]
    if callable(previous):
        previous(message)
    else:
        warnings.warn(f"MuJoCo: {message}", MujocoWarning, stacklevel=2)


@contextmanager
def capture_mujoco_warnings(sink: list[str]) -> Iterator[list[str]]:
    """Collect the MuJoCo warnings raised on this thread into ``sink`` (their text) instead of
    MuJoCo printing them and writing ``MUJOCO_LOG.TXT``; re-entrant and thread-safe.

    It changes no simulation result: MuJoCo calls the handler after it has counted the warning
    in ``data.warning`` and before it goes on, whatever the handler does.
    """
    outer = getattr(_LOCAL, "sink", None)
    _LOCAL.sink = sink
    with _LOCK:
        if _STATE["users"] == 0:
            # get_mju_user_warning returns a handler set through the Python bindings (or None);
            # for one set from C (ctypes) the bindings cannot return it: it is not restored.
            try:
                _STATE["previous"] = mujoco.get_mju_user_warning()
            except Exception:  # noqa: BLE001 - any failure means: no Python handler to keep
                _STATE["previous"] = None
            mujoco.set_mju_user_warning(_on_mujoco_warning)
        _STATE["users"] += 1
    try:
        yield sink
    finally:
        with _LOCK:
            _STATE["users"] -= 1
            if _STATE["users"] == 0:
                mujoco.set_mju_user_warning(_STATE["previous"])
                _STATE["previous"] = None
        _LOCAL.sink = outer


__all__ = ["MujocoWarning", "SimError", "TwinBuildError", "TwinUnstable",
           "capture_mujoco_warnings"]
