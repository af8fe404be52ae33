"""Design files for ``twin sweep``: a base arm, the parameters to vary and the tasks to score.

The TOML layout (docs/sweeps.md)::

    name = "outer_helix"              # optional (default: the file's stem)
    arm = "../arms/fig3c.toml"        # the base arm, relative to this file
    [sample]
    method = "grid"                   # grid: every combination | sobol: scrambled Sobol points
    count = 16                        # sobol: number of designs
    seed = 0                          # sobol scrambling
    [[parameters]]
    name = "helix_angle[1]"           # a field of ring 1 (rings innermost first)
    range = [0.0, 1.2]                # lo, hi (grid: `points` evenly spaced values)
    points = 7
    # or: values = [0.0, 0.4, 0.8]   (grid only)
    [reach]                           # optional: workspace metrics of each design
    samples = 4096                    # activations sampled (scrambled Sobol, twin reach)
    gamma_min = -8.0
    gamma_max = 0.0
    seed = 0
    voxel = 0.2                       # default L/50
    loads = "../scenarios/si_two_ring_air.toml"   # optional: loaded cloud under its [loads]
    [[goals]]                         # optional: goals each design must reach
    scenario = "../scenarios/fig3c_obstacle.toml" # objective, constraints, obstacles, [loads]
    under_loads = false               # true: load-aware feasibility (the loaded statics)
    starts = 8                        # optional: the solver's multistarts (default: scenario)

Parameter names are ``FIELD[i]`` for ring ``i`` (:data:`RING_FIELDS`), ``sectors.FIELD[i]``
(:data:`SECTOR_FIELDS`), an arm field (:data:`ARM_FIELDS`) or a load parameter
(:data:`LOAD_FIELDS`: ``gravity_number``, the loads of the reach cloud and of every goal
scaled to that gravity number of the design's arm). An unknown name, a ring index out
of range or a value outside the field's range is an error naming it, at load time.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path

from twin.errors import SpecError
from twin.spec.arm import Arm, load_arm, read_toml
from twin.spec.fields import Table

_HALF_PI = math.pi / 2
#: Ring fields a design may vary: ``(lower, lower open, upper, upper open)``.
RING_FIELDS = {"inner_radius": (0.0, False, math.inf, True),
               "outer_radius": (0.0, True, math.inf, True),
               "inner_radius_tip": (0.0, False, math.inf, True),
               "outer_radius_tip": (0.0, True, math.inf, True),
               "helix_angle": (-_HALF_PI, True, _HALF_PI, True),
               "fiber_angle_out_of_plane": (-_HALF_PI, True, _HALF_PI, True),
               "young": (0.0, True, math.inf, True), "poisson": (-1.0, True, 0.5, False)}
#: Sector fields (``sectors.count[i]`` takes integers).
SECTOR_FIELDS = {"count": (1.0, False, math.inf, True), "width": (0.0, True, 2 * math.pi, False),
                 "offset": (-math.inf, True, math.inf, True)}
#: Arm fields.
ARM_FIELDS = {"length": (0.0, True, math.inf, True), "core_young": (0.0, True, math.inf, True)}
#: Load parameters: not fields of the arm but of the loads each design is scored under
#: (``gravity_number``: the loads scaled to that ``G = rho |g| A L^3 / (E I)`` of the design's
#: arm, :func:`twin.analysis.sweep.gravity_loads`).
LOAD_FIELDS = {"gravity_number": (0.0, False, math.inf, True)}
SAMPLE_METHODS = ("grid", "sobol")
#: The most designs one file may define: each is at least a reach cloud or a planned goal
#: (about a second), so more is a day of work, and the grid's points are built before any
#: estimate can be made (``points = 100000000`` hung while building them; issue 25).
MAX_DESIGNS = 100_000
_NAME = re.compile(r"^(sectors\.)?([a-z_]+)(?:\[(\d+)\])?$")


@dataclass(frozen=True)
class Parameter:
    """One varied field: ``name`` as written, where it lives, and its values or range."""

    name: str
    field: str  # the dataclass field
    ring: int | None  # None: an arm field
    sectors: bool
    integer: bool
    lo: float
    hi: float
    values: tuple[float, ...] | None = None  # grid: the values (from `values` or `points`)


@dataclass(frozen=True)
class ReachTask:
    samples: int
    gamma_min: float
    gamma_max: float
    seed: int
    voxel: float | None
    loads_scenario: Path | None  # its [loads] act on the cloud


@dataclass(frozen=True)
class GoalTask:
    scenario: Path
    under_loads: bool
    starts: int | None


@dataclass(frozen=True, eq=False)
class Design:
    name: str
    arm: Arm
    parameters: tuple[Parameter, ...]
    method: str
    count: int
    seed: int
    reach: ReachTask | None
    goals: tuple[GoalTask, ...]
    path: Path | None = None


def _range_check(t: Table, key: str, p: str, value: float, bounds) -> None:
    lo, lo_open, hi, hi_open = bounds
    if (value < lo or (lo_open and value == lo) or value > hi or (hi_open and value == hi)
            or not math.isfinite(value)):
        a, b = "(" if lo_open else "[", ")" if hi_open else "]"
        raise t.error(key, f"{p} = {value!r} is outside its range {a}{lo:g}, {hi:g}{b}")


def _parameter(t: Table, arm: Arm, grid: bool) -> Parameter:
    name = t.string("name")
    m = _NAME.match(name)
    fields = SECTOR_FIELDS if m and m[1] else (RING_FIELDS if m and m[3] is not None
                                                 else ARM_FIELDS | LOAD_FIELDS)
    if m is None or m[2] not in fields or (m[1] and m[3] is None):
        known = ([f"{f}[i]" for f in RING_FIELDS] + [f"sectors.{f}[i]" for f in SECTOR_FIELDS]
                 + list(ARM_FIELDS) + list(LOAD_FIELDS))
        raise t.error("name", f"unknown parameter {name!r}; expected one of "
                      + ", ".join(known))
    ring = None if m[3] is None else int(m[3])
    if ring is not None and ring >= len(arm.rings):
        raise t.error("name", f"{name!r}: ring {ring} out of range, arm {arm.name!r} has "
                      f"{len(arm.rings)} ring(s) (0..{len(arm.rings) - 1})")
    integer = bool(m[1]) and m[2] == "count"
    bounds = fields[m[2]]
    values = None
    if t.has("values"):
        if not grid:
            raise t.error("values", "sobol sampling takes a range, not values")
        values = t.vector("values")
        lo, hi = min(values), max(values)
    else:
        lo, hi = t.vector("range", size=2)
        if not lo < hi:
            raise t.error("range", f"got [{lo}, {hi}], expected lo < hi")
        if grid:
            k = t.integer("points", ge=2, le=MAX_DESIGNS)
            values = tuple(lo + (hi - lo) * i / (k - 1) for i in range(k))
    for v in (values or (lo, hi)):
        _range_check(t, "values" if t.has("values") else "range", name, v, bounds)
        if integer and v != round(v):
            raise t.error("values" if t.has("values") else "range",
                          f"{name} takes integers, got {v!r}")
    t.reject_unknown()
    return Parameter(name=name, field=m[2], ring=ring, sectors=bool(m[1]), integer=integer,
                     lo=float(lo), hi=float(hi), values=values)


def _file(t: Table, key: str, base: Path) -> Path:
    p = Path(t.string(key))
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise t.error(key, f"no such file: {p} (paths are relative to the design file)")
    return p


def _reach(t: Table | None, base: Path) -> ReachTask | None:
    if t is None:
        return None
    task = ReachTask(samples=t.integer("samples", 4096, ge=1),
                     gamma_min=t.number("gamma_min", -8.0), gamma_max=t.number("gamma_max", 0.0),
                     seed=t.integer("seed", 0, ge=0), voxel=t.number("voxel", None, gt=0.0),
                     loads_scenario=_file(t, "loads", base) if t.has("loads") else None)
    if not task.gamma_min < task.gamma_max:
        raise t.error("gamma_max", f"got {task.gamma_max}, expected gamma_min = "
                      f"{task.gamma_min} < gamma_max")
    t.reject_unknown()
    return task


def _goal(t: Table, base: Path) -> GoalTask:
    g = GoalTask(scenario=_file(t, "scenario", base),
                 under_loads=t.boolean("under_loads", False),
                 starts=t.integer("starts", ge=1) if t.has("starts") else None)
    t.reject_unknown()
    return g


def load_design(path: str | Path) -> Design:
    """Read and check a design file (module docstring)."""
    path = Path(path)
    src = str(path)
    t = Table(read_toml(path), "", src)
    arm = load_arm(_file(t, "arm", path.parent))
    st = t.table("sample", {})
    method = st.string("method", "grid", choices=SAMPLE_METHODS)
    count = st.integer("count", 16, ge=1, le=MAX_DESIGNS) if method == "sobol" else 0
    seed = st.integer("seed", 0, ge=0)
    st.reject_unknown()
    params = tuple(_parameter(pt, arm, method == "grid") for pt in t.tables("parameters"))
    if not params:
        raise t.error("parameters", "expected at least one [[parameters]] table")
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise t.error("parameters", f"a parameter is listed twice: {names}")
    if method == "grid" and math.prod(len(p.values) for p in params) > MAX_DESIGNS:
        raise t.error("parameters", f"the grid has {math.prod(len(p.values) for p in params):,} "
                      f"designs, more than {MAX_DESIGNS:,}: use fewer points, or Sobol "
                      "sampling ([sample] method = \"sobol\", count = N)")
    reach = _reach(t.table("reach", None), path.parent)
    goals = tuple(_goal(gt, path.parent) for gt in t.tables("goals", []))
    if reach is None and not goals:
        raise t.error("reach", "nothing to score: give a [reach] table or [[goals]]")
    design = Design(name=t.string("name", path.stem), arm=arm, parameters=params,
                    method=method, count=count, seed=seed, reach=reach, goals=goals,
                    path=path)
    t.reject_unknown()
    return design


def apply_parameters(arm: Arm, parameters: tuple[Parameter, ...], values) -> Arm:
    """The arm with each parameter set to its value (``sectors.count`` rounded to an integer);
    raises :class:`SpecError` if the result is not a valid arm (e.g. inner radius above the
    outer one)."""
    rings = list(arm.rings)
    top: dict = {}
    for p, v in zip(parameters, values, strict=True):
        v = int(round(float(v))) if p.integer else float(v)
        if p.ring is None and p.field in LOAD_FIELDS:
            continue  # not the arm's (load_values)
        if p.ring is None:
            top[p.field] = v
        elif p.sectors:
            r = rings[p.ring]
            rings[p.ring] = dataclasses.replace(
                r, sectors=dataclasses.replace(r.sectors, **{p.field: v}))
        else:
            rings[p.ring] = dataclasses.replace(rings[p.ring], **{p.field: v})
    try:
        return dataclasses.replace(arm, rings=tuple(rings), **top)
    except (SpecError, ValueError) as e:
        raise SpecError("parameters", f"{', '.join(p.name for p in parameters)} = "
                        f"{[float(v) for v in values]}: not a valid arm ({e})") from None


def load_values(parameters: tuple[Parameter, ...], values) -> dict[str, float]:
    """The load parameters of one design (:data:`LOAD_FIELDS` name -> value)."""
    return {p.field: float(v) for p, v in zip(parameters, values, strict=True)
            if p.ring is None and p.field in LOAD_FIELDS}


__all__ = ["ARM_FIELDS", "Design", "GoalTask", "LOAD_FIELDS", "MAX_DESIGNS", "Parameter",
           "RING_FIELDS", "ReachTask", "SAMPLE_METHODS", "SECTOR_FIELDS", "apply_parameters",
           "load_design", "load_values"]
