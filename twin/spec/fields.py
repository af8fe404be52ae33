"""Typed reads of TOML tables that fail with the field's dotted path and the allowed range.

Every spec loader goes through these helpers so that error messages look the same everywhere:
``arm.rings[1].poisson: got 0.7, expected -1 < poisson <= 0.5``.
"""

from __future__ import annotations

import difflib
import math
import os
import stat
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from twin.errors import SpecError

#: The largest magnitude of a number in a spec: beyond it products of a few spec numbers (a
#: length cubed times a density, a target's squared distance) overflow to inf or NaN, and no
#: quantity of twin is near it in any unit system (a steel modulus is 2e11 Pa).
MAX_MAGNITUDE = 1e12

#: The largest text input read (bytes): a spec is kilobytes, a measured CSV megabytes; more
#: is not an input of twin (``/dev/zero``-like streams are refused before reading anyway).
MAX_TEXT_BYTES = 256 << 20


def read_text(path: str | Path, *, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path`` (a leading byte-order mark dropped), or a
    one-line :class:`SpecError` naming the cause: missing, a directory, not a regular file (a
    FIFO or a device would block or never end: the file is opened without blocking and
    checked on its descriptor), larger than ``limit``, binary, or not UTF-8 (the first bad
    byte and its offset)."""
    path = Path(path)
    src = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise SpecError("file", f"no such file: {path}") from None
    except IsADirectoryError:
        raise SpecError("file", "is a directory, expected a file", source=src) from None
    except OSError as e:
        raise SpecError("file", f"cannot read it ({e.strerror})", source=src) from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise SpecError("file", "is a directory, expected a file", source=src)
        if not stat.S_ISREG(st.st_mode):
            raise SpecError("file", "is not a regular file (a FIFO, device or socket), "
                            "expected a file", source=src)
        if st.st_size > limit:
            raise SpecError("file", f"is {st.st_size / 2**20:.0f} MiB, more than the "
                            f"{limit / 2**20:.0f} MiB a text input may have", source=src)
        data = f.read(limit + 1)
    if len(data) > limit:
        raise SpecError("file", f"is more than the {limit / 2**20:.0f} MiB a text input may "
                        "have", source=src)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SpecError("file", f"is not UTF-8 text (byte 0x{data[e.start]:02x} at offset "
                        f"{e.start}); save it as UTF-8", source=src) from None
    if "\x00" in text:
        raise SpecError("file", f"is a binary file (a NUL byte at offset "
                        f"{text.index(chr(0))}), expected text", source=src)
    return text.removeprefix("\ufeff")  # a byte-order mark some editors write: not content


class Table:
    """A view of one TOML table that remembers its dotted path and which keys were read."""

    def __init__(self, data: Mapping[str, Any], path: str, source: str | None = None):
        if not isinstance(data, Mapping):
            raise SpecError(path, f"expected a table, got {type(data).__name__}", source=source)
        self.data = data
        self.path = path
        self.source = source
        self._read: set[str] = set()

    def field(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, message: str) -> SpecError:
        return SpecError(self.field(key), message, source=self.source)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        self._read.add(key)
        if key not in self.data:
            if default is ...:
                # a misspelt required key is an unknown key first: name it, not its absence
                # (one or two edits away: a legitimate key read later is further)
                typo = [k for k in sorted(set(self.data) - self._read)
                        if _edits(k, key) <= min(2, len(key) // 3)]
                if typo:
                    raise self.error(typo[0], f"unknown key (did you mean {key!r}?)")
                raise self.error(key, "is required but missing")
            return default
        return self.data[key]

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
    ) -> float:
        value = self.raw(key, default)
        if value is None:
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"got {value!r}, expected a number")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"got {value!r}, expected a finite number")
        _check_magnitude(self, key, value)
        _check_range(self, key, value, gt=gt, ge=ge, lt=lt, le=le)
        return value

    def integer(self, key: str, default: Any = ..., *, ge: int | None = None,
                le: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"got {value!r}, expected an integer")
        _check_magnitude(self, key, value)
        _check_range(self, key, value, ge=ge, le=le)
        return value

    def boolean(self, key: str, default: Any = ...) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"got {value!r}, expected true or false")
        return value

    def string(self, key: str, default: Any = ..., *, choices: Sequence[str] | None = None) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"got {value!r}, expected a string")
        if choices is not None and value not in choices:
            raise self.error(key, f"got {value!r}, expected one of {', '.join(choices)}")
        return value

    def vector(self, key: str, default: Any = ..., *, size: int | None = None,
               nonzero: bool = False) -> tuple[float, ...]:
        value = self.raw(key, default)
        if value is None and default is None:  # optional and absent
            return None
        if isinstance(value, str) or not isinstance(value, Sequence):
            raise self.error(key, f"got {value!r}, expected a list of numbers")
        if size is not None and len(value) != size:
            raise self.error(key, f"got {len(value)} numbers, expected {size}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise self.error(key, f"got {value!r}, expected a list of finite numbers")
            _check_magnitude(self, key, v)
            out.append(float(v))
        if nonzero and not any(out):
            raise self.error(key, f"got {value!r}, expected a non-zero vector")
        return tuple(out)

    def table(self, key: str, default: Any = ...) -> Table | None:
        value = self.raw(key, default)
        if value is None:
            return None
        return Table(value, self.field(key), self.source)

    def tables(self, key: str, default: Any = ...) -> list[Table]:
        value = self.raw(key, default)
        if isinstance(value, Mapping) or not isinstance(value, Sequence):
            raise self.error(key, "expected an array of tables ([[...]])")
        return [Table(v, f"{self.field(key)}[{i}]", self.source) for i, v in enumerate(value)]

    def reject_unknown(self) -> None:
        """Unknown keys are almost always typos; say which, and what is allowed."""
        unknown = sorted(set(self.data) - self._read)
        if unknown:
            allowed = ", ".join(sorted(self._read))
            close = difflib.get_close_matches(unknown[0], sorted(self._read), 1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise self.error(unknown[0], f"unknown key ({hint}allowed here: {allowed})")


def _edits(a: str, b: str) -> int:
    """Levenshtein distance (insertions, deletions, substitutions)."""
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        cur = [i]
        for j, cb in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb)))
        prev = cur
    return prev[-1]


def _check_magnitude(t: Table, key: str, value: float) -> None:
    if abs(value) > MAX_MAGNITUDE:
        raise t.error(key, f"got {value!r}, expected a magnitude of at most {MAX_MAGNITUDE:g} "
                      "(larger numbers overflow the model's products)")


def _check_range(t: Table, key: str, value: float, *, gt=None, ge=None, lt=None, le=None) -> None:
    lo = f"{gt} < " if gt is not None else f"{ge} <= " if ge is not None else ""
    hi = f" < {lt}" if lt is not None else f" <= {le}" if le is not None else ""
    ok = (
        (gt is None or value > gt)
        and (ge is None or value >= ge)
        and (lt is None or value < lt)
        and (le is None or value <= le)
    )
    if not ok:
        name = key
        raise t.error(key, f"got {value!r}, expected {lo}{name}{hi}")
