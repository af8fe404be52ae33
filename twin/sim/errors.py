"""Errors of the digital twin: subclasses of :class:`twin.errors.SimError` that format their own
message."""

from __future__ import annotations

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
    """

    def __init__(self, *, step: int, time: float, reason: str, hint: str):
        self.step = step
        self.time = time
        self.reason = reason
        self.hint = hint
        super().__init__(f"twin unstable at step {step} (t = {time:.6g}): {reason}. Hint: {hint}")


__all__ = ["SimError", "TwinBuildError", "TwinUnstable"]
