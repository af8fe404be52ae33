"""Long work on the command line: progress with a time estimate, and sizes refused up front.

Anything that may take more than :data:`QUIET_S` seconds reports progress on stderr (``--quiet``
silences it) with the elapsed time and an estimate of what is left, at most every
:data:`EVERY_S` seconds. A run whose up-front estimate exceeds :data:`REFUSE_S` is refused
before it starts, with the estimate and the option that overrides (``--allow-long``); one above
``QUIET_S`` is announced.
"""

from __future__ import annotations

import os
import sys
import time

from twin.errors import UsageError

#: Progress lines start after this much work (s): short runs stay silent.
QUIET_S = 2.0
#: At most one progress line per this many seconds.
EVERY_S = 1.0
#: Up-front estimates above this (s) are refused unless ``--allow-long`` is given.
REFUSE_S = 120.0


def duration(seconds: float) -> str:
    """``"45 s"``, ``"3.2 min"``, ``"2.1 h"``."""
    if seconds < 90:
        return f"{seconds:.0f} s" if seconds >= 10 else f"{seconds:.1f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def say(command: str, text: str, quiet: bool = False) -> None:
    if not quiet:
        print(f"twin {command}: {text}", file=sys.stderr, flush=True)


def check_size(command: str, estimate_s: float, what: str, fix: str, *, allow: bool,
               quiet: bool = False) -> None:
    """Refuse ``what`` (e.g. ``"--segments 1000"``) when it would take over :data:`REFUSE_S`
    unless ``allow``; announce it when over :data:`QUIET_S`. ``fix`` says what to change."""
    if estimate_s > REFUSE_S and not allow:
        raise UsageError(f"{what} would take about {duration(estimate_s)} here; {fix}, or add "
                         "--allow-long to run it anyway")
    if estimate_s > QUIET_S:
        say(command, f"{what}: about {duration(estimate_s)} (estimate)", quiet)


def memory_bytes() -> int | None:
    """This machine's physical memory (None where unknown)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(need: float, what: str, fix: str) -> None:
    """Refuse ``what`` when it needs more than half of this machine's memory: swapping or the
    OOM killer would end it, whatever ``--allow-long`` says."""
    have = memory_bytes()
    if have is not None and need > have / 2:
        raise UsageError(f"{what} needs about {need / 2**30:.3g} GiB of memory, more than half "
                         f"of this machine's {have / 2**30:.3g} GiB; {fix}")


#: What one multistart point of the planner costs (:func:`twin.control.solver.solve`),
#: measured with ``twin solve models/scenarios/default.toml --starts N`` on a 2-core machine:
#: 2,000 starts 2.9 s, 20,000 starts 55 s (the polish of more optima grows faster than the
#: starts, so the larger rate is used); and its memory: ``--starts 100000000`` asked for
#: 49.2 GiB with 3 activations (issue 25), about 180 bytes per start and activation.
SECONDS_PER_START = 2.75e-3
BYTES_PER_START_AND_GAMMA = 180


def check_starts(command: str, starts: int, n_gamma: int, *, allow: bool,
                 quiet: bool = False) -> None:
    """Refuse a multistart that would not fit in memory (whatever ``allow``), or take over
    :data:`REFUSE_S` unless ``allow``: before the planner allocates its starts."""
    what = f"{starts:,} multistart points"
    fix = "use fewer starts (--starts or the scenario's [solver] starts)"
    check_memory(starts * n_gamma * BYTES_PER_START_AND_GAMMA, what, fix)
    check_size(command, starts * SECONDS_PER_START, what, fix, allow=allow, quiet=quiet)


class Progress:
    """``progress(done, total)`` callback printing ``label: done/total unit (pct), elapsed,
    ~left`` once work has run :data:`QUIET_S` seconds, then every :data:`EVERY_S` seconds."""

    def __init__(self, command: str, label: str, unit: str = "", quiet: bool = False):
        self.command, self.label, self.unit, self.quiet = command, label, unit, quiet
        self.t0 = time.perf_counter()
        self.last = -float("inf")
        self.printed = False

    def __call__(self, done: float, total: float) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        elapsed = now - self.t0
        finished = done >= total
        if elapsed < QUIET_S or (now - self.last < EVERY_S and not (finished and self.printed)):
            return
        if finished and not self.printed:
            return
        self.last, self.printed = now, True
        frac = done / total if total else 1.0
        left = f", ~{duration(elapsed * (1 - frac) / frac)} left" if 0 < frac < 1 else ""
        unit = f" {self.unit}" if self.unit else ""
        say(self.command, f"{self.label}: {done:,.0f}/{total:,.0f}{unit} ({100 * frac:.0f}%), "
            f"{duration(elapsed)}{left}")


__all__ = ["Progress", "check_memory", "check_size", "check_starts", "duration", "memory_bytes",
           "say"]
