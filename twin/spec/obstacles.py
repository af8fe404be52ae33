"""Obstacles (docs/physics.md Sec. 6): the shapes, their exact signed distances, one parser.

Each obstacle is a frozen dataclass with ``signed_distance(x) -> (phi, grad)`` for points
``x (..., 3)``: ``phi (...)`` is the exact Euclidean signed distance (negative inside) and
``grad (..., 3)`` its gradient (a unit vector wherever ``phi`` is differentiable; a valid
one-sided choice on the medial set); ``signed_distance(x, gradient=False)`` returns
``(phi, None)``, the same ``phi`` bit for bit, without the gradient's work (the clearance
certificates need only ``phi``). Exact signed distances are 1-Lipschitz,
``|phi(x) - phi(y)| <= |x - y|``, which is what makes the clearance certificate of
:mod:`twin.control.clearance` rigorous. The planner, the MuJoCo twin (its static geoms) and the
recordings (their scene) all read these same objects.

:func:`obstacle_from_table` is the one reader of an ``[[obstacles]]`` entry, for scenario files
and for the plain dicts stored in recordings (:func:`obstacle_from_dict`,
:func:`obstacle_to_dict`). The keys (world frame, the arm's length units):

* ``sphere``: ``center``, ``radius``;
* ``cylinder``: ``center``, ``axis`` (default ``[0, 0, 1]``), ``radius``, optional ``length``
  (infinite when omitted);
* ``box``: ``center``, ``half_sizes``, optional orientation as ``rotation`` (3x3 rows, world
  from box) or ``quat`` (``w, x, y, z``, MuJoCo's order), not both;
* ``capsule``: ``center``, ``axis`` (default ``[0, 0, 1]``), ``radius``, ``length`` (of the
  segment between the centres of its two hemispherical caps): a table edge, another arm;
* ``halfspace``: ``point``, ``normal`` (out of the solid);

and ``name`` (optional) on every kind. Radii are the obstacle's own: the solver grows them by
the arm's outer radius ``R0``.

**One place per shape.** A shape is defined here once: its class (``kind``, the TOML ``type``;
its size and pose; ``signed_distance``; ``bounded``; ``label``) and its reader in
:data:`_READERS`. Every later stage translates shapes in one table keyed by ``kind``
(:func:`by_kind`): the MuJoCo geoms (``twin.sim.build``), the recordings' scene entities
(``twin.record.run_log``), the figures (``twin.viz.paths``, ``twin.viz.recording``). A kind a
table does not hold is an error naming the stage, never an ``else`` that assumes one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Union

import numpy as np

from twin.errors import SpecError
from twin.lie import frame_with_z, quat_to_matrix
from twin.spec.fields import Table


def _unit(v, what: str) -> tuple[float, float, float]:
    """``v`` scaled to unit length; a vector already of unit length (to rounding) is kept as
    it is, so that an obstacle written to a recording and read back is bitwise the same."""
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    if v.shape != (3,) or not (n > 0 and math.isfinite(n)):
        raise SpecError(what, f"got {v.tolist()}, expected a non-zero 3-vector")
    if abs(n - 1.0) > 4e-16:
        v = v / n
    return tuple(float(c) for c in v)


def _positive(value: float, what: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise SpecError(what, f"got {value!r}, expected a finite number > 0")


def _norm(v: np.ndarray) -> np.ndarray:
    """``|v|`` along the last axis (every distance's one norm: the same bits with and without
    the gradient)."""
    return np.linalg.norm(v, axis=-1)


def _safe_unit(v: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = _norm(v)
    ok = n > 1e-300
    u = np.where(ok[..., None], v / np.where(ok, n, 1.0)[..., None], fallback)
    return u, n


def _round_about_an_axis(shape) -> None:
    """The checks of a shape round about its ``axis`` (a cylinder, a capsule): a unit axis, a
    positive radius, and the gradient's fallback on the axis, once (not a field: no part of eq,
    repr, fields)."""
    what = type(shape).__name__
    object.__setattr__(shape, "axis", _unit(shape.axis, f"{what}.axis"))
    _positive(shape.radius, f"{what}.radius")
    perpendicular = frame_with_z(np.asarray(shape.axis))[:, 0].copy()
    perpendicular.setflags(write=False)
    object.__setattr__(shape, "_perpendicular", perpendicular)


@dataclass(frozen=True)
class Sphere:
    """Ball ``|x - center| < radius``."""

    center: tuple[float, float, float]
    radius: float
    name: str = ""
    kind: ClassVar[str] = "sphere"
    bounded: ClassVar[bool] = True
    label: ClassVar[str] = "sphere"

    @property
    def volume(self) -> float:
        return 4.0 / 3.0 * math.pi * self.radius**3

    def __post_init__(self):
        _positive(self.radius, "Sphere.radius")

    def signed_distance(self, x: np.ndarray, gradient: bool = True):
        q = np.asarray(x, dtype=float) - np.asarray(self.center)
        if not gradient:
            return _norm(q) - self.radius, None
        n, d = _safe_unit(q, np.array([0.0, 0.0, 1.0]))
        return d - self.radius, n


@dataclass(frozen=True)
class Cylinder:
    """Solid circular cylinder of ``radius`` about the line through ``center`` along ``axis``.

    ``length=None`` is infinite; otherwise the cylinder is capped at ``+-length/2`` from
    ``center`` along ``axis``.
    """

    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    length: float | None = None
    name: str = ""
    kind: ClassVar[str] = "cylinder"

    @property
    def bounded(self) -> bool:
        return self.length is not None

    @property
    def label(self) -> str:
        return "cylinder" if self.bounded else "infinite cylinder"

    @property
    def volume(self) -> float:
        return math.pi * self.radius**2 * float(self.length) if self.bounded else math.inf

    def __post_init__(self):
        _round_about_an_axis(self)
        if self.length is not None:
            _positive(self.length, "Cylinder.length")

    def signed_distance(self, x: np.ndarray, gradient: bool = True):
        a = np.asarray(self.axis)
        q = np.asarray(x, dtype=float) - np.asarray(self.center)
        t = q @ a
        radial = q - t[..., None] * a
        # on the axis any perpendicular direction is a valid (one-sided) gradient
        n_r, rho = (_safe_unit(radial, self._perpendicular) if gradient
                    else (None, _norm(radial)))
        dr = rho - self.radius
        if self.length is None:
            return dr, n_r
        da = np.abs(t) - self.length / 2
        outside = np.hypot(np.maximum(dr, 0), np.maximum(da, 0))
        phi = np.minimum(np.maximum(dr, da), 0.0) + outside
        if not gradient:
            return phi, None
        n_a = np.where(t[..., None] >= 0, a, -a)
        w = np.where(outside > 0, 1.0 / np.where(outside > 0, outside, 1.0), 0.0)
        g_out = (np.maximum(dr, 0) * w)[..., None] * n_r + (np.maximum(da, 0) * w)[..., None] * n_a
        g_in = np.where((dr >= da)[..., None], n_r, n_a)
        return phi, np.where((outside > 0)[..., None], g_out, g_in)


@dataclass(frozen=True)
class Box:
    """Solid box with ``half_sizes`` along the columns of ``rotation`` (world from box)."""

    center: tuple[float, float, float]
    half_sizes: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...] = ((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0))
    name: str = ""
    kind: ClassVar[str] = "box"
    bounded: ClassVar[bool] = True
    label: ClassVar[str] = "box"

    @property
    def volume(self) -> float:
        return 8.0 * float(np.prod(self.half_sizes))

    def __post_init__(self):
        h = np.asarray(self.half_sizes, dtype=float)
        if h.shape != (3,) or not np.all(h > 0):
            raise SpecError("Box.half_sizes",
                            f"got {self.half_sizes!r}, expected three numbers > 0")
        R = np.asarray(self.rotation, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or not (
                np.linalg.det(R) > 0):
            raise SpecError("Box.rotation",
                            f"got {R.tolist()}, expected a proper rotation matrix")
        object.__setattr__(self, "rotation", tuple(tuple(float(c) for c in row) for row in R))

    def signed_distance(self, x: np.ndarray, gradient: bool = True):
        R = np.asarray(self.rotation)
        p = (np.asarray(x, dtype=float) - np.asarray(self.center)) @ R  # box-frame coordinates
        q = np.abs(p) - np.asarray(self.half_sizes)
        qp = np.maximum(q, 0.0)
        outside = _norm(qp)
        inside = np.max(q, axis=-1)
        phi = outside + np.minimum(inside, 0.0)
        if not gradient:
            return phi, None
        s = np.where(p >= 0, 1.0, -1.0)
        w = np.where(outside > 0, 1.0 / np.where(outside > 0, outside, 1.0), 0.0)
        g_out = qp * w[..., None] * s
        g_in = (np.arange(3) == np.argmax(q, axis=-1)[..., None]) * s
        g = np.where((outside > 0)[..., None], g_out, g_in)
        return phi, g @ R.T


@dataclass(frozen=True)
class HalfSpace:
    """The half-space behind the plane through ``point`` with unit ``normal``.

    ``normal`` points into free space: the obstacle is ``(x - point) . normal < 0``.
    """

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    name: str = ""
    kind: ClassVar[str] = "halfspace"
    bounded: ClassVar[bool] = False
    label: ClassVar[str] = "half-space"
    volume: ClassVar[float] = math.inf

    def __post_init__(self):
        object.__setattr__(self, "normal", _unit(self.normal, "HalfSpace.normal"))

    def signed_distance(self, x: np.ndarray, gradient: bool = True):
        n = np.asarray(self.normal)
        q = np.asarray(x, dtype=float) - np.asarray(self.point)
        return q @ n, np.broadcast_to(n, q.shape) if gradient else None


@dataclass(frozen=True)
class Capsule:
    """Solid capsule: the points within ``radius`` of the segment of ``length`` through
    ``center`` along ``axis`` (MuJoCo's capsule: a cylinder of that length capped by two
    hemispheres). Its signed distance is the distance to the segment less ``radius``, exact
    inside and out."""

    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    length: float
    name: str = ""
    kind: ClassVar[str] = "capsule"
    bounded: ClassVar[bool] = True
    label: ClassVar[str] = "capsule"

    @property
    def volume(self) -> float:
        return math.pi * self.radius**2 * (self.length + 4.0 / 3.0 * self.radius)

    def __post_init__(self):
        _round_about_an_axis(self)
        _positive(self.length, "Capsule.length")

    def ends(self) -> np.ndarray:
        """``(2, 3)`` the centres of the two caps (the segment's ends)."""
        a, c = np.asarray(self.axis), np.asarray(self.center, dtype=float)
        return np.stack([c - 0.5 * self.length * a, c + 0.5 * self.length * a])

    def signed_distance(self, x: np.ndarray, gradient: bool = True):
        a = np.asarray(self.axis)
        q = np.asarray(x, dtype=float) - np.asarray(self.center)
        t = np.clip(q @ a, -0.5 * self.length, 0.5 * self.length)
        v = q - t[..., None] * a  # from the nearest point of the segment
        if not gradient:
            return _norm(v) - self.radius, None
        # on the segment any perpendicular direction is a valid (one-sided) gradient
        n, d = _safe_unit(v, self._perpendicular)
        return d - self.radius, n


Obstacle = Union[Sphere, Cylinder, Box, HalfSpace, Capsule]  # noqa: UP007 (a runtime alias)
#: The ``type`` key of each obstacle class.
KINDS = {cls.kind: cls for cls in (Sphere, Cylinder, Box, HalfSpace, Capsule)}
#: The kinds a free object may have (a body needs a finite volume).
FREE_KINDS = ("sphere", "cylinder", "box", "capsule")


def by_kind(table: Mapping[str, Any], shape, stage: str):
    """``table[shape.kind]``: a stage's translation of a shape (module docstring); a kind the
    stage has no entry for is a ``TypeError`` naming the stage (a bug: every stage holds every
    kind, tests/spec/test_shapes.py)."""
    try:
        return table[shape.kind]
    except (KeyError, AttributeError):
        raise TypeError(f"{stage}: no translation for the shape {shape!r}") from None


def _point(t: Table, key: str, default: Any = ...) -> tuple[float, float, float]:
    return t.vector(key, default, size=3)


def _unit_key(t: Table, key: str, default: Any = ...) -> tuple[float, float, float]:
    """A non-zero 3-vector (the obstacle normalises it)."""
    return t.vector(key, default, size=3, nonzero=True)


def _rotation(t: Table) -> tuple[tuple[float, ...], ...]:
    if t.has("rotation") and t.has("quat"):
        raise t.error("quat", "give rotation (3x3) or quat (w, x, y, z), not both")
    if t.has("quat"):
        q = np.asarray(t.vector("quat", size=4))
        if not np.linalg.norm(q) > 0:
            raise t.error("quat", f"got {q.tolist()}, expected a non-zero quaternion")
        t.raw("rotation", None)
        return tuple(tuple(row) for row in quat_to_matrix(q / np.linalg.norm(q)))
    t.raw("quat", None)
    rows = t.raw("rotation", None)
    if rows is None:
        return Box.__dataclass_fields__["rotation"].default
    if not (isinstance(rows, list | tuple) and len(rows) == 3 and all(
            isinstance(r, list | tuple) and len(r) == 3 and all(
                isinstance(c, int | float) and not isinstance(c, bool) for c in r)
            for r in rows)):
        raise t.error("rotation", f"got {rows!r}, expected a 3x3 matrix (rows)")
    return tuple(tuple(float(c) for c in r) for r in rows)


def _read_sphere(t: Table, name: str) -> Sphere:
    return Sphere(center=_point(t, "center"), radius=t.number("radius", gt=0.0), name=name)


def _read_cylinder(t: Table, name: str) -> Cylinder:
    return Cylinder(center=_point(t, "center"), axis=_unit_key(t, "axis", (0.0, 0.0, 1.0)),
                    radius=t.number("radius", gt=0.0), length=t.number("length", None, gt=0.0),
                    name=name)


def _read_box(t: Table, name: str) -> Box:
    half = t.vector("half_sizes", size=3)
    if not all(h > 0 for h in half):
        raise t.error("half_sizes", f"got {list(half)}, expected three numbers > 0")
    return Box(center=_point(t, "center"), half_sizes=half, rotation=_rotation(t), name=name)


def _read_halfspace(t: Table, name: str) -> HalfSpace:
    return HalfSpace(point=_point(t, "point"), normal=_unit_key(t, "normal"), name=name)


def _read_capsule(t: Table, name: str) -> Capsule:
    return Capsule(center=_point(t, "center"), axis=_unit_key(t, "axis", (0.0, 0.0, 1.0)),
                   radius=t.number("radius", gt=0.0), length=t.number("length", gt=0.0),
                   name=name)


#: The reader of each kind's TOML keys (module docstring).
_READERS = {"sphere": _read_sphere, "cylinder": _read_cylinder, "box": _read_box,
            "halfspace": _read_halfspace, "capsule": _read_capsule}


def obstacle_from_table(t: Table) -> Obstacle:
    """The obstacle of one ``[[obstacles]]`` table (keys in the module docstring); every
    mistake is a :class:`~twin.errors.SpecError` naming the key."""
    kind = t.string("type", choices=tuple(KINDS))
    name = t.string("name", "")
    try:
        ob = _READERS[kind](t, name)
    except SpecError as e:
        if e.field.startswith(t.path):
            raise
        # a check of the dataclass itself (e.g. a rotation that is not orthonormal)
        raise t.error(e.field.split(".")[-1], e.detail) from None
    t.reject_unknown()
    return ob


def obstacle_from_dict(data: Mapping[str, Any] | Obstacle, where: str = "obstacle") -> Obstacle:
    """An obstacle from a dict with the TOML keys (as stored in recordings), or an obstacle
    object unchanged."""
    if isinstance(data, tuple(KINDS.values())):
        return data
    return obstacle_from_table(Table(data, where))


def check_base_clear(obstacles, R0: float, *, source: str | None = None) -> None:
    """The clamp (a ball of radius ``R0`` about the base point, the origin) must be clear of
    every obstacle: otherwise no activation is feasible and no twin can be built, so the spec is
    refused here with the obstacle named, for every command alike."""
    for i, ob in enumerate(obstacles):
        d = float(ob.signed_distance(np.zeros(3), gradient=False)[0])
        if d < R0:
            raise SpecError(f"obstacles[{i}]", f"{ob.name or type(ob).__name__} intersects the "
                            f"clamped base (the clamp point is {d:.6g} from its surface, less "
                            f"than the arm radius R0 = {R0:.6g}); move it away from the base",
                            source=source)


def obstacle_to_dict(ob: Obstacle) -> dict[str, Any]:
    """The TOML keys of ``ob``: :func:`obstacle_from_dict` rebuilds an equal obstacle."""
    fields = {k: v for k, v in dataclasses.asdict(ob).items() if v is not None}
    if not fields.get("name"):
        fields.pop("name", None)
    return {"type": ob.kind, **fields}


# ------------------------------------------------------------------------------------------
# Free objects: movable rigid bodies the arm can push, wrap and lift ([[objects]] of a scenario)
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FreeObject:
    """A movable rigid body: a ``Sphere``, a capped ``Cylinder`` (a log), a ``Box`` or a
    ``Capsule`` at its initial pose, with its ``mass`` (uniform density; the centre of mass at
    the centre).

    TOML (``[[objects]]``): the obstacle keys of its shape (``type`` sphere, cylinder with
    ``length``, box or capsule; ``center``, ...; ``name``) and one of ``mass`` or ``density``
    (mass per volume, the arm's units), optional ``target`` (where it should end, world) and
    ``target_tolerance`` (length units) for the verdict of a run that moves it.
    """

    shape: Sphere | Cylinder | Box | Capsule  # a kind of FREE_KINDS
    mass: float
    target: tuple[float, float, float] | None = None
    target_tolerance: float | None = None

    def __post_init__(self):
        if getattr(self.shape, "kind", None) not in FREE_KINDS:
            raise SpecError("FreeObject.shape", f"got {type(self.shape).__name__}, expected a "
                            "sphere, a cylinder with a length, a box or a capsule")
        if isinstance(self.shape, Cylinder) and self.shape.length is None:
            raise SpecError("FreeObject.shape", "a free cylinder needs a length")
        _positive(self.mass, "FreeObject.mass")
        if (self.target is None) != (self.target_tolerance is None):
            raise SpecError("FreeObject.target", "give target and target_tolerance together")
        if self.target_tolerance is not None:
            _positive(self.target_tolerance, "FreeObject.target_tolerance")

    @property
    def name(self) -> str:
        return self.shape.name

    @property
    def center(self) -> np.ndarray:
        return np.asarray(self.shape.center, dtype=float)

    @property
    def volume(self) -> float:
        return shape_volume(self.shape)


def shape_volume(shape) -> float:
    """Volume of a bounded shape (``math.inf`` for an unbounded one)."""
    return shape.volume


def free_object_from_table(t: Table) -> FreeObject:
    """The free object of one ``[[objects]]`` table (:class:`FreeObject`); mistakes are
    :class:`~twin.errors.SpecError` naming the key."""
    if t.has("mass") == t.has("density"):
        raise t.error("mass", "give exactly one of mass or density")
    mass = t.number("mass", None, gt=0.0)
    density = t.number("density", None, gt=0.0)
    target = t.vector("target", None, size=3)
    tol = t.number("target_tolerance", None, gt=0.0)
    if (target is None) != (tol is None):
        raise t.error("target", "give target and target_tolerance together")
    kind = t.string("type", choices=FREE_KINDS)
    if kind == "cylinder" and not t.has("length"):
        raise t.error("length", "a free cylinder needs a length")
    shape = obstacle_from_table(t)
    m = mass if mass is not None else density * shape_volume(shape)
    return FreeObject(shape=shape, mass=float(m), target=target, target_tolerance=tol)


def free_object_from_dict(data: Mapping[str, Any] | FreeObject,
                          where: str = "object") -> FreeObject:
    """A free object from a dict with the TOML keys, or a :class:`FreeObject` unchanged."""
    if isinstance(data, FreeObject):
        return data
    return free_object_from_table(Table(data, where))


def free_object_to_dict(ob: FreeObject) -> dict[str, Any]:
    """The TOML keys of ``ob`` (with ``mass``): :func:`free_object_from_dict` rebuilds it."""
    out = {**obstacle_to_dict(ob.shape), "mass": ob.mass}
    if ob.target is not None:
        out.update(target=list(ob.target), target_tolerance=ob.target_tolerance)
    return out


__all__ = ["FREE_KINDS", "KINDS", "Box", "Capsule", "Cylinder", "FreeObject", "HalfSpace",
           "Obstacle", "Sphere", "by_kind",
           "free_object_from_dict", "free_object_from_table", "free_object_to_dict",
           "obstacle_from_dict", "obstacle_from_table", "obstacle_to_dict", "shape_volume"]
