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


def integer(minimum: int | None = None, maximum: int | None = None):
    """An integer in ``[minimum, maximum]`` (either end open when None)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            _fail(f"expected an integer, got {text!r}")
        if minimum is not None and value < minimum:
            _fail(f"expected an integer >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            _fail(f"expected an integer <= {maximum}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def number(*, gt: float | None = None, ge: float | None = None, le: float | None = None):
    """A finite float with optional bounds ``> gt``, ``>= ge``, ``<= le``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            _fail(f"expected a number, got {text!r}")
        if not math.isfinite(value):
            _fail(f"expected a finite number, got {text!r}")
        if gt is not None and not value > gt:
            _fail(f"expected a number > {gt:g}, got {value:g}")
        if ge is not None and not value >= ge:
            _fail(f"expected a number >= {ge:g}, got {value:g}")
        if le is not None and not value <= le:
            _fail(f"expected a number <= {le:g}, got {value:g}")
        return value

    parse.__name__ = "number"
    return parse


def input_file(text: str) -> str:
    """An existing, readable regular file."""
    p = Path(text)
    if not p.exists():
        _fail(f"no such file: {text}")
    if p.is_dir():
        _fail(f"{text} is a directory, expected a file")
    if not os.access(p, os.R_OK):
        _fail(f"{text} is not readable")
    return text


def _writable_ancestor(p: Path, text: str) -> None:
    """The nearest existing ancestor of ``p`` must be a writable directory (parents that do
    not exist yet are created by the command)."""
    for parent in p.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                _fail(f"{text}: {parent} is a file, not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                _fail(f"{text}: cannot write into {parent}")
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
        return text
    _writable_ancestor(p, text)
    return text


__all__ = ["input_file", "integer", "number", "output_dir", "output_file"]
