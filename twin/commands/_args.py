"""Argument types for the ``twin`` parsers: every user mistake is caught while parsing.

Each function here is an ``argparse`` ``type=``: it returns the converted value or raises
``argparse.ArgumentTypeError``, which argparse prints as the usage line and ``twin COMMAND:
error: argument --OPTION: MESSAGE`` with exit code 2, before any work starts and before anything
is written. Paths are checked for what the command will do with them (read a file, write a file,
write into a directory), so a directory where a file is expected, a missing parent or an
unwritable place never ends in a traceback halfway through a run.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path


def _fail(message: str):
    raise argparse.ArgumentTypeError(message)


#: The largest magnitude a number given on the command line may have: beyond it products of a
#: few such numbers (a length cubed times a density) overflow, and no quantity of twin is
#: near it in any unit system (a steel modulus is 2e11 Pa).
MAX_MAGNITUDE = 1e12


def _as_integer(text: str) -> int | None:
    """``"12"``, or an integral number written as a float (``"1e8"``, ``"2.0"``); else None."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return None
    if math.isfinite(value) and value == int(value):
        return int(value)
    return None


def integer(minimum: int | None = None, maximum: int | None = None):
    """An integer in ``[minimum, maximum]`` (either end open when None); ``1e8`` counts as
    the integer it is (README: ``--points 1e8`` is refused with its estimate)."""

    def parse(text: str) -> int:
        value = _as_integer(text)
        if value is None:
            _fail(f"expected an integer, got {text!r}")
        if minimum is not None and value < minimum:
            _fail(f"expected an integer >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            _fail(f"expected an integer <= {maximum}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def number(*, gt: float | None = None, ge: float | None = None, le: float | None = None,
           limit: float = MAX_MAGNITUDE):
    """A finite float of magnitude at most ``limit`` with optional bounds ``> gt``,
    ``>= ge``, ``<= le``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            _fail(f"expected a number, got {text!r}")
        if not math.isfinite(value):
            _fail(f"expected a finite number, got {text!r}")
        if abs(value) > limit:
            _fail(f"expected a number of magnitude at most {limit:g}, got {text}")
        if gt is not None and not value > gt:
            _fail(f"expected a number > {gt:g}, got {value:g}")
        if ge is not None and not value >= ge:
            _fail(f"expected a number >= {ge:g}, got {value:g}")
        if le is not None and not value <= le:
            _fail(f"expected a number <= {le:g}, got {value:g}")
        return value

    parse.__name__ = "number"
    return parse


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask, else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def cap_workers(n: int, what: str = "--workers") -> int:
    """``n`` worker processes, at most :func:`usable_cores` (more only share the same cores:
    slower, never faster, and ``--workers 1e9`` would be a fork bomb); a capped count is said
    on stderr. Results never depend on the count (:mod:`twin.batch.run`)."""
    import sys

    cores = usable_cores()
    if n > cores:
        print(f"twin: {what} {n} is more than the {cores} core(s) here: using {cores}",
              file=sys.stderr)
        return cores
    return n


def workers(text: str) -> int:
    """``--workers N``: an integer >= 1, capped at the usable cores (:func:`cap_workers`)."""
    return cap_workers(integer(1)(text))


workers.__name__ = "workers"


def input_file(text: str) -> str:
    """An existing, readable regular file."""
    p = Path(text)
    if not p.exists():
        _fail(f"no such file: {text}")
    if p.is_dir():
        _fail(f"{text} is a directory, expected a file")
    if not p.is_file():  # a FIFO would block the read, a device (/dev/zero) never end it
        _fail(f"{text} is not a regular file (a FIFO, device or socket), expected a file")
    if not os.access(p, os.R_OK):
        _fail(f"{text} is not readable")
    return text


def _can_create_in(directory: Path, text: str) -> None:
    """Create and remove a scratch file in ``directory``: ``os.access`` says yes to root for
    ``/proc`` and ``/sys`` and for read-only mounts, where every write then fails."""
    import tempfile

    try:
        fd, probe = tempfile.mkstemp(prefix=".twin-probe-", dir=directory)
    except OSError as e:
        _fail(f"{text}: cannot write into {directory} ({e.strerror or e})")
    os.close(fd)
    os.unlink(probe)


def input_file_or_bag(text: str) -> str:
    """An existing, readable regular file, or a ROS 2 bag directory (``metadata.yaml`` beside
    its ``.mcap``: :func:`twin.record.measured.bag_file` picks the file)."""
    p = Path(text)
    if p.is_dir():
        if not (p / "metadata.yaml").is_file():
            _fail(f"{text} is a directory without metadata.yaml, expected a file or a ROS 2 "
                  "bag directory")
        return text
    return input_file(text)


def _writable_ancestor(p: Path, text: str) -> None:
    """The nearest existing ancestor of ``p`` must be a directory a file can be created in
    (parents that do not exist yet are created by the command)."""
    for parent in p.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                _fail(f"{text}: {parent} is a file, not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                _fail(f"{text}: cannot write into {parent}")
            _can_create_in(parent, text)
            return


def output_file(suffix: str | None = None):
    """A file the command will write: not a directory, inside a writable directory (created if
    missing), and with ``suffix`` when given (``--plot`` writes PNG)."""

    def parse(text: str) -> str:
        p = Path(text)
        if text.endswith(os.sep) or p.is_dir():
            _fail(f"{text} is a directory, expected a file name")
        if suffix is not None and p.suffix.lower() != suffix:
            _fail(f"{text}: expected a {suffix} file name")
        if p.exists() and not os.access(p, os.W_OK):
            _fail(f"{text} is not writable")
        if p.exists() and not p.is_file():  # /dev/null, a FIFO: nothing would be kept
            _fail(f"{text} is not a regular file, expected a file name")
        _writable_ancestor(p, text)
        return text

    parse.__name__ = "output file"
    return parse


def output_dir(text: str) -> str:
    """A directory the command will write into: an existing writable directory, or a new one
    inside a writable directory."""
    p = Path(text)
    if p.exists():
        if not p.is_dir():
            _fail(f"{text} is a file, expected a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            _fail(f"cannot write into {text}")
        _can_create_in(p, text)
        return text
    _writable_ancestor(p, text)
    return text


__all__ = ["MAX_MAGNITUDE", "cap_workers", "input_file", "input_file_or_bag", "integer",
           "number", "output_dir", "output_file", "usable_cores", "workers"]
