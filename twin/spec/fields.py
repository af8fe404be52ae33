"""Typed reads of TOML tables that fail with the field's dotted path and the allowed range.

Every spec loader goes through these helpers so that error messages look the same everywhere:
``arm.rings[1].poisson: got 0.7, expected -1 < poisson <= 0.5``.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from typing import Any

from twin.errors import SpecError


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
        _check_range(self, key, value, gt=gt, ge=ge, lt=lt, le=le)
        return value

    def integer(self, key: str, default: Any = ..., *, ge: int | None = None,
                le: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"got {value!r}, expected an integer")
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
