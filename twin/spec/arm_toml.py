"""Arm specs back to TOML: ``load_arm(write_arm(arm, path)) == arm`` for every field.

The inverse of :func:`twin.spec.arm.arm_from_dict` (README "Spec format"). Numbers are written
with ``repr`` (the shortest string that reads back to the same float), so a calibrated arm
(``twin calibrate --out``) is exactly the arm that was fitted. Fields at their dataclass default
are left out, as a hand-written spec would.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from twin.spec.arm import Arm, Sectors


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def _changed(obj, skip=()) -> list[tuple[str, object]]:
    """``(name, value)`` of the fields of ``obj`` that differ from their defaults."""
    out = []
    for f in dataclasses.fields(obj):
        if f.name in skip:
            continue
        v = getattr(obj, f.name)
        has_default = f.default is not dataclasses.MISSING
        if has_default and v == f.default and type(v) is type(f.default):
            continue
        out.append((f.name, v))
    return out


def arm_to_toml(arm: Arm) -> str:
    """The ``[arm]`` document of ``arm`` (every non-default field, rings innermost first)."""
    lines = ["[arm]"]
    lines += [f"{k} = {_value(v)}" for k, v in _changed(arm, skip=("rings",)) if v is not None]
    for ring in arm.rings:
        lines += ["", "[[arm.rings]]"]
        lines += [f"{k} = {_value(v)}" for k, v in _changed(ring, skip=("sectors", "profile"))
                  if v is not None]
        if ring.sectors != Sectors():
            lines += ["[arm.rings.sectors]"]
            lines += [f"{k} = {_value(getattr(ring.sectors, k))}"
                      for k in ("count", "width", "offset")]
        if ring.profile is not None:
            lines += ["[arm.rings.profile]"]
            lines += [f"{k} = {_value(getattr(ring.profile, k))}" for k in ("Z", "inner", "outer")]
    return "\n".join(lines) + "\n"


def write_arm(arm: Arm, path: str | Path) -> Path:
    """Write ``arm`` as a TOML spec at ``path`` (parents created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(arm_to_toml(arm))
    return path


__all__ = ["arm_to_toml", "write_arm"]
