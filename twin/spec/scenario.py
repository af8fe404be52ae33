"""Scenario specs: an arm, a task for the inverse solver, loads and twin settings.

The TOML layout is a public contract (other tools read it)::

    name = "fig2b"                     # optional
    description = "..."                # optional
    arm = "../arms/fig2b.toml"         # relative to this file; or an inline [arm] table
    [objective]                        # one term: type + its keys, or terms = [{...}, ...]
    type = "endpoint"                  # endpoint | configuration | direction
    target = [3.33, 3.33, 3.33]        # endpoint: r_G (paper Eq. 7)
    # configuration (Eq. 8): points = [[x, y, z], ...], at = [Z_1, ...], weights = [...]
    # direction: direction = [x, y, z] (target end-effector direction d3(L))
    # every term: weight = 1.0
    [constraints]
    gamma_min = -8.0                   # number, or one per sector (n_gamma)
    gamma_max = 0.0
    u_max = 2.2                        # |u_hat(Z)| <= u_max ...
    u_max_at = 11                      # ... at this many uniform Z in [0, L]
    zeta_min = 0.05                    # extension bounds zeta_min <= zeta_hat <= zeta_max
    zeta_max = 2.0
    direction = [1, 0, 0]              # angle(d3(L), direction) <= direction_tolerance
    direction_tolerance = 0.1          # radians
    [[obstacles]]                      # cylinder | sphere | box | capsule | halfspace (keys:
    type = "cylinder"                  # twin.spec.obstacles)
    center = [2.0, 2.5, 0.0]
    axis = [0.0, 0.0, 1.0]
    radius = 0.5                       # the solver adds the arm's outer radius R0
    length = 4.0                       # optional; infinite when omitted
    [solver]
    starts = 32
    seed = 0
    method = "gradient"                # or "nelder-mead"
    [path]
    steps = 8
    [loads]                            # twin.spec.loads: statics, load-aware planning, twin
    gravity = [-9.81, 0.0, 0.0]
    density = 1100.0                   # default: the arm's density
    [twin]
    segments = 40
    host = "scene.xml"                 # optional: build the arm into this MJCF (relative) ...
    mount = "arm_mount"                # ... at this site of it
    [[objects]]                        # free bodies (twin.spec.obstacles.FreeObject): the keys
    type = "box"                       # of a sphere, capped cylinder, box or capsule; mass or
    center = [0.0, 0.5, 9.7]           # density; optional target + target_tolerance
    half_sizes = [1.0, 0.1, 0.2]
    mass = 0.1

Unknown keys anywhere are errors that name the key. Checks happen at load time, so a scenario
that loads is one the solver can run. The settings tables (``[solver]``, ``[path]``,
``[twin]``) are read field by field from their dataclasses: each field's default and range
live once, in the field's ``metadata``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Union

from twin.errors import SpecError
from twin.spec.arm import Arm, arm_from_dict, load_arm, read_toml
from twin.spec.defaults import GAMMA_MAX, GAMMA_MIN, METHODS
from twin.spec.fields import MAX_MAGNITUDE, Table
from twin.spec.loads import FIELDS as LOAD_FIELDS
from twin.spec.loads import Loads, density_of
from twin.spec.obstacles import (
    FreeObject,
    Obstacle,
    check_base_clear,
    free_object_from_table,
    obstacle_from_table,
)

# ---------------------------------------------------------------------------------------------
# objective terms (paper Sec. III, Eqs. 7-8)


@dataclass(frozen=True)
class EndpointTerm:
    """``weight * |r_G - r(L)|^2`` (paper Eq. 7)."""

    target: tuple[float, float, float]
    weight: float = 1.0


@dataclass(frozen=True)
class ConfigurationTerm:
    """``weight * sum_i w_i |r_G(S_i) - r(Z_i)|^2`` (paper Eq. 8)."""

    points: tuple[tuple[float, float, float], ...]  # r_G(S_i)
    at: tuple[float, ...]  # Z_i, reference coordinates in [0, L]
    weights: tuple[float, ...]  # w_i
    weight: float = 1.0


@dataclass(frozen=True)
class DirectionTerm:
    """``weight * |d_G - d3(L)|^2 = 2 weight (1 - cos angle)``: end-effector direction."""

    direction: tuple[float, float, float]  # unit d_G
    weight: float = 1.0


Term = Union[EndpointTerm, ConfigurationTerm, DirectionTerm]  # noqa: UP007


@dataclass(frozen=True)
class Objective:
    """A weighted sum of terms; a single-term objective is the paper's Eq. 7 or Eq. 8."""

    terms: tuple[Term, ...]


# ---------------------------------------------------------------------------------------------
# constraints and settings


def _toml(kind: str, **opts) -> dict:
    """Field metadata: how the scenario parser reads the field (a ``Table`` method and its
    range), so that defaults and ranges are written once, on the dataclass."""
    return {"toml": (kind, opts)}


@dataclass(frozen=True)
class Constraints:
    """The constraint set ``C`` of docs/physics.md Sec. 6 (obstacles are kept on the scenario)."""

    gamma_min: tuple[float, ...]  # (n_gamma,)
    gamma_max: tuple[float, ...]  # (n_gamma,)
    u_max: float | None = None  # |u_hat(Z)| <= u_max ...
    u_max_at: int = 11  # ... at this many uniformly spaced Z in [0, L]
    zeta_min: float | None = None  # None: only zeta_hat >= ZETA_FLOOR (physical)
    zeta_max: float | None = None
    direction: tuple[float, float, float] | None = None  # unit
    direction_tolerance: float = 0.0  # radians

    #: The paper's activation box (RA-L 2023, Figs. 2-3).
    DEFAULT_GAMMA_MIN = GAMMA_MIN
    DEFAULT_GAMMA_MAX = GAMMA_MAX


#: ``zeta_hat <= 0`` is not physical (docs/physics.md Sec. 3); without ``zeta_min`` the solver
#: keeps ``zeta_hat >= ZETA_FLOOR`` so that every answer is a real arm.
ZETA_FLOOR = 0.05



@dataclass(frozen=True)
class SolverSettings:
    """``[solver]``: the multistart inverse solver (twin.control.solver)."""

    starts: int = field(default=32, metadata=_toml("integer", ge=1))  # multistart points
    seed: int = field(default=0, metadata=_toml("integer", ge=0))
    #: "gradient" (SLSQP, analytic Jacobians) or "nelder-mead" (the paper's baseline)
    method: str = field(default="gradient", metadata=_toml("string", choices=METHODS))
    #: "reached": position deviation <= tolerance * L
    tolerance: float = field(default=1e-3, metadata=_toml("number", gt=0.0))
    #: "reached": direction terms within this angle (radians)
    angle_tolerance: float = field(default=1e-3, metadata=_toml("number", gt=0.0))
    #: uniform Z samples of the obstacle constraint
    clearance_samples: int = field(default=101, metadata=_toml("integer", ge=2))
    #: per local gradient solve
    max_iterations: int = field(default=200, metadata=_toml("integer", ge=1))
    #: per local Nelder-Mead solve; 0: 1000 * n_gamma
    max_evaluations: int = field(default=0, metadata=_toml("integer", ge=0))
    #: batched Gauss-Newton steps before SLSQP (0: none)
    presolve_iterations: int = field(default=60, metadata=_toml("integer", ge=0))
    #: SLSQP-polish every group of starts, even after an exact hit
    polish_all: bool = field(default=False, metadata=_toml("boolean"))


@dataclass(frozen=True)
class PathSettings:
    """``[path]``: the obstacle-aware chain of sub-problems (twin.control.path)."""

    #: sub-problems of the chain (waypoints - 1)
    steps: int = field(default=8, metadata=_toml("integer", ge=1))
    #: poses checked per segment before adaptive refinement
    samples: int = field(default=16, metadata=_toml("integer", ge=2))
    #: times a colliding segment may be split by a new sub-problem
    max_refinements: int = field(default=4, metadata=_toml("integer", ge=0))


@dataclass(frozen=True)
class TwinSettings:
    """``[twin]``: discretisation and settling of the MuJoCo twin (None: the twin's choice)."""

    segments: int = field(default=40, metadata=_toml("integer", ge=1))  # N rigid segments
    #: None: chosen by the twin from stiffness and mass
    timestep: float | None = field(default=None, metadata=_toml("number", gt=0.0))
    #: None: chosen by the twin (heavy, for statics)
    damping: float | None = field(default=None, metadata=_toml("number", ge=0.0))
    #: goal met under load: every position term within tolerance * L of its target
    tolerance: float = field(default=0.02, metadata=_toml("number", gt=0.0))
    #: settled when every node moves slower than settle_speed * L per time scale
    settle_speed: float = field(default=1e-6, metadata=_toml("number", gt=0.0))
    #: give up settling after this many steps
    settle_max_steps: int = field(default=20000, metadata=_toml("integer", ge=1))
    #: a host MJCF file (relative to the scenario file) the arm is built into ("": none)
    host: str = field(default="", metadata=_toml("string"))
    #: the host's site the arm's clamp is mounted at (required with host)
    mount: str = field(default="", metadata=_toml("string"))
    #: twin simulate: correct the rest from the exact statics (twin.sim.defect; standalone only)
    defect_correction: bool = field(default=False, metadata=_toml("boolean"))


@dataclass(frozen=True)
class MonteCarloSettings:
    """``[monte_carlo]``: the perturbations of ``twin validate --monte-carlo K``
    (twin.analysis.monte_carlo, docs/sweeps.md). Each sample draws, independently:"""

    #: tip mass uniform in [lo, hi] (replaces [loads] tip_mass); None: the scenario's
    payload: tuple[float, ...] | None = field(default=None, metadata=_toml("vector", size=2))
    #: each ring's Young's modulus times exp(N(0, modulus_spread^2)) (relative spread)
    modulus_spread: float = field(default=0.0, metadata=_toml("number", ge=0.0))
    #: each commanded activation times 1 + N(0, gain_spread^2)
    gain_spread: float = field(default=0.0, metadata=_toml("number", ge=0.0))
    #: gravity tilted by two normal components of this standard deviation (degrees)
    gravity_direction_spread: float = field(default=0.0, metadata=_toml("number", ge=0.0,
                                                                          le=90.0))
    #: seed of the draws (--seed overrides)
    seed: int = field(default=0, metadata=_toml("integer", ge=0))
    #: the plan is robust when the lower confidence bound of P(goal met) reaches this
    required_probability: float = field(default=0.9, metadata=_toml("number", ge=0.0, le=1.0))
    #: two-sided confidence of the binomial interval (Clopper-Pearson)
    confidence: float = field(default=0.95, metadata=_toml("number", gt=0.0, lt=1.0))


@dataclass(frozen=True, eq=False)
class Scenario:
    arm: Arm
    objective: Objective
    constraints: Constraints
    obstacles: tuple[Obstacle, ...] = ()
    solver: SolverSettings = field(default_factory=SolverSettings)
    path_settings: PathSettings = field(default_factory=PathSettings)
    loads: Loads = field(default_factory=Loads)
    twin: TwinSettings = field(default_factory=TwinSettings)
    name: str = "scenario"
    description: str = ""
    path: Path | None = None  # the file it was read from
    raw: dict[str, Any] = field(default_factory=dict)  # the parsed TOML, for recordings
    monte_carlo: MonteCarloSettings = field(default_factory=MonteCarloSettings)
    #: ``[[objects]]``: free rigid bodies the arm may push or lift (twin.spec.obstacles)
    objects: tuple[FreeObject, ...] = ()


# ---------------------------------------------------------------------------------------------
# loading


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (layout in the module docstring)."""
    path = Path(path)
    doc = read_toml(path)
    return scenario_from_dict(doc, base=path.parent, source=str(path), path=path)


def scenario_from_dict(
    doc: dict[str, Any], *, base: Path | None = None, source: str | None = None,
    path: Path | None = None,
) -> Scenario:
    """Build a :class:`Scenario` from a parsed document; ``base`` resolves a relative arm path."""
    t = Table(doc, "", source)
    arm = _arm(t, base, source)
    n = arm.n_gamma
    L = arm.length
    name = t.string("name", arm.name)
    description = t.string("description", "")
    objective = _objective(t.table("objective"), L)
    constraints = _constraints(t.table("constraints", {}), n)
    obstacles = tuple(obstacle_from_table(ot) for ot in t.tables("obstacles", []))
    check_base_clear(obstacles, arm.outer_radius, source=source)
    solver = read_settings(t.table("solver", {}), SolverSettings)
    path_settings = read_settings(t.table("path", {}), PathSettings)
    loads = _loads(t.table("loads", {}), arm)
    twin = _twin_host(read_settings(t.table("twin", {}), TwinSettings), base, source)
    monte_carlo = _monte_carlo(t.table("monte_carlo", {}))
    objects = tuple(free_object_from_table(ot) for ot in t.tables("objects", []))
    t.reject_unknown()
    return Scenario(
        arm=arm, objective=objective, constraints=constraints, obstacles=obstacles, solver=solver,
        path_settings=path_settings, loads=loads, twin=twin, name=name, description=description,
        path=path, raw=dict(doc), monte_carlo=monte_carlo, objects=objects,
    )


def read_settings(t: Table, cls):
    """A settings dataclass from its table: every field through the ``Table`` reader its
    metadata names, with the field's default (unknown keys are errors)."""
    kw = {}
    for f in fields(cls):
        kind, opts = f.metadata["toml"]
        kw[f.name] = getattr(t, kind)(f.name, f.default, **opts)
    t.reject_unknown()
    return cls(**kw)


def _arm(t: Table, base: Path | None, source: str | None) -> Arm:
    value = t.raw("arm")
    if isinstance(value, str):
        arm_path = Path(value)
        if not arm_path.is_absolute() and base is not None:
            arm_path = base / arm_path
        if arm_path.is_dir():
            raise t.error("arm", f"{arm_path} is a directory, expected an arm TOML file")
        if not arm_path.exists():
            raise t.error("arm", f"no such arm file: {arm_path} (paths are relative to the "
                          "scenario file)")
        return load_arm(arm_path)  # read_text refuses a FIFO or a device, names the encoding
    if isinstance(value, dict):
        return arm_from_dict(value, source=source)
    raise t.error("arm", f"got {value!r}, expected a path to an arm TOML file or an [arm] table")


def _term(t: Table, L: float) -> Term:
    kind = t.string("type", choices=("endpoint", "configuration", "direction"))
    weight = t.number("weight", 1.0, gt=0.0)
    if kind == "endpoint":
        term = EndpointTerm(target=t.vector("target", size=3), weight=weight)
    elif kind == "direction":
        term = DirectionTerm(direction=_unit(t, "direction"), weight=weight)
    else:
        term = _configuration(t, L, weight)
    t.reject_unknown()
    return term


def _configuration(t: Table, L: float, weight: float) -> ConfigurationTerm:
    pts = t.raw("points")
    if not isinstance(pts, list) or not pts:
        raise t.error("points", f"got {pts!r}, expected a non-empty list of [x, y, z]")
    points = []
    for i, p in enumerate(pts):
        if (not isinstance(p, list) or len(p) != 3 or not all(
                isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c)
                and abs(c) <= MAX_MAGNITUDE for c in p)):
            raise t.error(f"points[{i}]", f"got {p!r}, expected [x, y, z]")
        points.append(tuple(float(c) for c in p))
    k = len(points)
    at = t.vector("at", None, size=k)
    if at is None:  # uniformly spaced along the arm
        at = tuple(L * i / max(k - 1, 1) for i in range(k))
    for z in at:
        if not 0 <= z <= L:
            raise t.error("at", f"got {z!r}, expected reference coordinates in [0, L = {L}]")
    weights = t.vector("weights", None, size=k)
    if weights is None:
        weights = (1.0,) * k
    elif any(w < 0 for w in weights) or not any(w > 0 for w in weights):
        raise t.error("weights", f"got {list(weights)}, expected >= 0, not all zero")
    return ConfigurationTerm(points=tuple(points), at=at, weights=weights, weight=weight)


def _objective(t: Table, L: float) -> Objective:
    if t.has("terms"):
        if t.has("type"):
            raise t.error("type", "give either type (one term) or terms (a weighted sum), not both")
        terms = tuple(_term(tt, L) for tt in t.tables("terms"))
        if not terms:
            raise t.error("terms", "expected at least one term")
        t.reject_unknown()
        return Objective(terms=terms)
    return Objective(terms=(_term(t, L),))


def _unit(t: Table, key: str, default: Any = ...) -> tuple[float, float, float] | None:
    v = t.vector(key, default, size=3, nonzero=True)
    if v is None:
        return None
    n = math.sqrt(sum(c * c for c in v))
    return tuple(c / n for c in v)


def _bounds(t: Table, key: str, default: float, n: int) -> tuple[float, ...]:
    value = t.raw(key, default)
    if isinstance(value, list):
        return t.vector(key, size=n)
    return (t.number(key, default),) * n


def _constraints(t: Table, n: int) -> Constraints:
    C = Constraints
    lo = _bounds(t, "gamma_min", C.DEFAULT_GAMMA_MIN, n)
    hi = _bounds(t, "gamma_max", C.DEFAULT_GAMMA_MAX, n)
    for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
        if not a <= b:
            raise t.error("gamma_max", f"entry {i}: gamma_max = {b} < gamma_min = {a}")
    u_max = t.number("u_max", C.u_max, gt=0.0)
    u_max_at = t.integer("u_max_at", C.u_max_at, ge=1)
    zeta_min = t.number("zeta_min", C.zeta_min, gt=0.0)
    zeta_max = t.number("zeta_max", C.zeta_max, gt=0.0)
    if zeta_min is not None and zeta_max is not None and not zeta_min < zeta_max:
        raise t.error("zeta_max", f"got {zeta_max}, expected zeta_min = {zeta_min} < zeta_max")
    direction = _unit(t, "direction", None)
    # with a direction constraint its tolerance is required: there is no sensible default
    tol = t.number("direction_tolerance", C.direction_tolerance if direction is None else ...,
                   ge=0.0, le=math.pi)
    t.reject_unknown()
    return Constraints(gamma_min=lo, gamma_max=hi, u_max=u_max, u_max_at=u_max_at,
                       zeta_min=zeta_min, zeta_max=zeta_max, direction=direction,
                       direction_tolerance=tol)


def _loads(t: Table, arm: Arm) -> Loads:
    def read(name: str, kw: dict):
        how = t.vector if "size" in kw else t.number  # twin.spec.loads.FIELDS
        return how(name, getattr(Loads, name), **kw)

    loads = Loads(**{name: read(name, kw) for name, kw in LOAD_FIELDS.items()})
    t.reject_unknown()
    try:  # resolved once here, so that every stage weighs the arm alike
        return dataclasses.replace(loads, density=density_of(arm, loads))
    except SpecError as e:
        raise t.error("density", e.detail) from None


def _monte_carlo(t: Table) -> MonteCarloSettings:
    mc = read_settings(t, MonteCarloSettings)
    if mc.payload is not None and not 0.0 <= mc.payload[0] <= mc.payload[1]:
        raise t.error("payload", f"got {list(mc.payload)}, expected [lo, hi] with "
                      "0 <= lo <= hi")
    return mc


__all__ = [
    "METHODS", "ConfigurationTerm", "Constraints", "DirectionTerm", "EndpointTerm", "Loads",
    "Objective",
    "PathSettings", "Scenario", "SolverSettings", "Term", "TwinSettings", "ZETA_FLOOR",
    "MonteCarloSettings",
    "load_scenario", "read_settings", "scenario_from_dict",
]


def _twin_host(tw: TwinSettings, base: Path | None, source: str | None) -> TwinSettings:
    """``[twin] host`` resolved against the scenario's directory (it must exist) and checked
    together with ``mount``; the site itself is checked when the twin is built."""
    if tw.defect_correction and tw.host:
        raise SpecError("twin.defect_correction", "not with a host model ([twin] host): the "
                        "correction is for the standalone twin", source=source)
    if not tw.host:
        if tw.mount:
            raise SpecError("twin.mount", "a mount site needs a host model ([twin] host)",
                            source=source)
        return tw
    if not tw.mount:
        raise SpecError("twin.host", "give the host's site the arm is mounted at ([twin] mount)",
                        source=source)
    path = Path(tw.host) if base is None else base / tw.host
    if not path.is_file():
        raise SpecError("twin.host", f"no such file: {path}", source=source)
    return dataclasses.replace(tw, host=str(path.resolve()))

