"""Builders for Foxglove messages (SceneUpdate, FrameTransforms, Log) as plain dicts.

Field names follow the official schemas in ``schemas/foxglove.*.json``; every required field
is filled, so the output validates. Quaternions are taken in MuJoCo order (w, x, y, z) and
written in Foxglove order (x, y, z, w): the argument name ``quat_wxyz`` says which is meant.
Non-finite numbers raise `ValueError` here, because Foxglove cannot draw them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np

from twin.lie import quat_rotate

Vec = Sequence[float]
Msg = dict[str, Any]

IDENTITY_WXYZ = (1.0, 0.0, 0.0, 0.0)
_NS = 1_000_000_000


class LogLevel(IntEnum):
    """foxglove.LogLevel (values from the schema's ``oneOf`` consts)."""

    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


class LineType(IntEnum):
    """foxglove.LineType."""

    LINE_STRIP = 0
    LINE_LOOP = 1
    LINE_LIST = 2


def _f(value: Any, what: str) -> float:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{what} must be finite, got {x!r}")
    return x


def _vec(values: Vec, n: int, what: str) -> list[float]:
    if len(values) != n:
        raise ValueError(f"{what} needs {n} components, got {len(values)}")
    return [_f(v, what) for v in values]


def timestamp(time_ns: int) -> Msg:
    """Foxglove ``time`` {sec, nsec} from integer nanoseconds (>= 0)."""
    if isinstance(time_ns, float) or int(time_ns) != time_ns:
        raise ValueError(f"time must be integer nanoseconds, got {time_ns!r}")
    if time_ns < 0:
        raise ValueError(f"time must be >= 0 ns, got {time_ns}")
    sec, nsec = divmod(int(time_ns), _NS)
    return {"sec": sec, "nsec": nsec}


def duration(duration_ns: int) -> Msg:
    """Foxglove ``duration`` {sec, nsec}; nsec is always in [0, 1e9) as the schema requires."""
    sec, nsec = divmod(int(duration_ns), _NS)
    return {"sec": sec, "nsec": nsec}


def vector3(v: Vec, what: str = "vector") -> Msg:
    x, y, z = _vec(v, 3, what)
    return {"x": x, "y": y, "z": z}


def quaternion(quat_wxyz: Vec = IDENTITY_WXYZ) -> Msg:
    """foxglove.Quaternion from a (w, x, y, z) quaternion."""
    w, x, y, z = _vec(quat_wxyz, 4, "quaternion")
    return {"x": x, "y": y, "z": z, "w": w}


def pose(position: Vec = (0.0, 0.0, 0.0), quat_wxyz: Vec = IDENTITY_WXYZ) -> Msg:
    return {"position": vector3(position, "position"), "orientation": quaternion(quat_wxyz)}


def color(rgba: Vec) -> Msg:
    """foxglove.Color from (r, g, b) or (r, g, b, a), components in [0, 1]."""
    if len(rgba) not in (3, 4):
        raise ValueError(f"color needs 3 or 4 components, got {len(rgba)}")
    comps = [_f(c, "color") for c in rgba] + [1.0] * (4 - len(rgba))
    return dict(zip("rgba", comps, strict=True))


def sphere(position: Vec, diameter: float, rgba: Vec) -> Msg:
    d = _f(diameter, "diameter")
    return {"pose": pose(position), "size": vector3((d, d, d)), "color": color(rgba)}


def cube(position: Vec, size_xyz: Vec, rgba: Vec, quat_wxyz: Vec = IDENTITY_WXYZ) -> Msg:
    return {
        "pose": pose(position, quat_wxyz),
        "size": vector3(size_xyz, "size"),
        "color": color(rgba),
    }


def cylinder(
    position: Vec,
    quat_wxyz: Vec,
    diameter: float,
    length: float,
    rgba: Vec,
    *,
    bottom_scale: float = 1.0,
    top_scale: float = 1.0,
) -> Msg:
    """Cylinder centred at `position` with its axis along the local z axis."""
    d = _f(diameter, "diameter")
    return {
        "pose": pose(position, quat_wxyz),
        "size": vector3((d, d, length), "size"),
        "bottom_scale": _f(bottom_scale, "bottom_scale"),
        "top_scale": _f(top_scale, "top_scale"),
        "color": color(rgba),
    }


class Capsule(NamedTuple):
    """Foxglove has no capsule primitive: a cylinder plus two end spheres stand in for it."""

    cylinder: Msg
    spheres: tuple[Msg, Msg]


def capsule(position: Vec, quat_wxyz: Vec, radius: float, half_length: float, rgba: Vec) -> Capsule:
    """Capsule as MuJoCo defines it: centre, orientation, radius, half-length along local z."""
    p = _vec(position, 3, "position")
    q = _vec(quat_wxyz, 4, "quaternion")
    r, h = _f(radius, "radius"), _f(half_length, "half_length")
    norm = math.sqrt(sum(c * c for c in q))
    if norm == 0.0:
        raise ValueError("quaternion must be non-zero")
    axis = quat_rotate(np.asarray(q) / norm, np.array([0.0, 0.0, h])).tolist()
    ends = tuple(
        sphere([p[i] + sign * axis[i] for i in range(3)], 2.0 * r, rgba) for sign in (-1.0, 1.0)
    )
    return Capsule(cylinder(p, q, 2.0 * r, 2.0 * h, rgba), ends)  # type: ignore[arg-type]


def line_strip(
    points: Iterable[Vec],
    rgba: Vec,
    *,
    thickness: float = 0.002,
    scale_invariant: bool = False,
    line_type: LineType = LineType.LINE_STRIP,
) -> Msg:
    """foxglove.LinePrimitive; `thickness` in metres, or in pixels if `scale_invariant`."""
    return {
        "type": int(line_type),
        "pose": pose(),
        "thickness": _f(thickness, "thickness"),
        "scale_invariant": bool(scale_invariant),
        "points": [vector3(p, "point") for p in points],
        "color": color(rgba),
        "colors": [],
        "indices": [],
    }


def scene_entity(
    entity_id: str,
    frame_id: str,
    time_ns: int,
    *,
    spheres: Iterable[Msg] = (),
    cubes: Iterable[Msg] = (),
    cylinders: Iterable[Msg] = (),
    capsules: Iterable[Capsule] = (),
    lines: Iterable[Msg] = (),
    arrows: Iterable[Msg] = (),
    texts: Iterable[Msg] = (),
    lifetime_ns: int = 0,
    frame_locked: bool = False,
    metadata: Mapping[str, str] | None = None,
) -> Msg:
    """foxglove.SceneEntity; a lifetime of 0 keeps it until replaced by the same id."""
    capsules = list(capsules)
    return {
        "timestamp": timestamp(time_ns),
        "frame_id": str(frame_id),
        "id": str(entity_id),
        "lifetime": duration(lifetime_ns),
        "frame_locked": bool(frame_locked),
        "metadata": [{"key": str(k), "value": str(v)} for k, v in (metadata or {}).items()],
        "arrows": list(arrows),
        "cubes": list(cubes),
        "spheres": list(spheres) + [s for c in capsules for s in c.spheres],
        "cylinders": list(cylinders) + [c.cylinder for c in capsules],
        "lines": list(lines),
        "triangles": [],
        "texts": list(texts),
        "models": [],
    }


def scene_deletion(time_ns: int, entity_id: str | None = None) -> Msg:
    """Delete the entity `entity_id`, or all entities when it is None."""
    return {
        "timestamp": timestamp(time_ns),
        "type": 1 if entity_id is None else 0,  # ALL / MATCHING_ID
        "id": "" if entity_id is None else str(entity_id),
    }


def scene_update(entities: Iterable[Msg], deletions: Iterable[Msg] = ()) -> Msg:
    return {"deletions": list(deletions), "entities": list(entities)}


def frame_transform(
    time_ns: int, parent_frame_id: str, child_frame_id: str, translation: Vec, quat_wxyz: Vec
) -> Msg:
    """foxglove.FrameTransform: pose of the child frame in the parent frame."""
    return {
        "timestamp": timestamp(time_ns),
        "parent_frame_id": str(parent_frame_id),
        "child_frame_id": str(child_frame_id),
        "translation": vector3(translation, "translation"),
        "rotation": quaternion(quat_wxyz),
    }


def frame_transforms(transforms: Iterable[Msg]) -> Msg:
    return {"transforms": list(transforms)}


def log_level(level: LogLevel | int | str) -> LogLevel:
    """A LogLevel from an enum member, its value, or its name (any case; "warn" allowed)."""
    if isinstance(level, str):
        name = level.strip().upper()
        name = {"WARN": "WARNING", "CRITICAL": "FATAL"}.get(name, name)
        try:
            return LogLevel[name]
        except KeyError:
            raise ValueError(f"unknown log level {level!r}") from None
    return LogLevel(int(level))


def log_message(
    level: LogLevel | int | str,
    message: str,
    time_ns: int,
    *,
    name: str = "twin",
    file: str = "",
    line: int = 0,
) -> Msg:
    """foxglove.Log."""
    return {
        "timestamp": timestamp(time_ns),
        "level": int(log_level(level)),
        "message": str(message),
        "name": str(name),
        "file": str(file),
        "line": int(line),
    }
