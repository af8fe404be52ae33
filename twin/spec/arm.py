"""Arm specs: the rings, fibers and actuator sectors of a fiber-reinforced soft arm.

The TOML layout (``[arm]`` with ``[[arm.rings]]`` and ``[arm.rings.sectors]``) is a public
contract; see README "Spec format". Units are whatever the file uses consistently (the paper's
nondimensional case is ``L = 10``, ``E = 1``; an SI arm uses metres and pascals).
Checks follow docs/physics.md Sec. 1.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import SpecError
from twin.spec.fields import Table, read_text


@dataclass(frozen=True)
class Sectors:
    """Piecewise-uniform actuator layout of one ring (docs/physics.md Sec. 2).

    ``count`` (N) sectors of angular width ``width`` (sigma) centred at
    ``theta_j = offset + 2 pi j / N``.
    """

    count: int = 3
    width: float = math.pi / 4
    offset: float = 0.0

    @property
    def centers(self) -> tuple[float, ...]:
        return tuple(self.offset + 2 * math.pi * j / self.count for j in range(self.count))


@dataclass(frozen=True)
class RadiusProfile:
    """Tabulated radii of one ring along the arm (``[arm.rings.profile]``), interpolated by
    monotone piecewise cubics (PCHIP: no overshoot between nodes, continuous slope).

    ``Z`` (strictly increasing, from 0 to L), ``inner`` (R1) and ``outer`` (R2) at those nodes.
    """

    Z: tuple[float, ...]
    inner: tuple[float, ...]
    outer: tuple[float, ...]


@dataclass(frozen=True)
class Ring:
    """A tubular ring ``R1 <= R <= R2`` with a helical fiber field of angle ``alpha2`` at ``R2``.

    Tapered rings (docs/physics.md Sec. 5): ``inner_radius_tip``/``outer_radius_tip`` are the
    radii at ``Z = L`` of a linear taper (``inner_radius``/``outer_radius`` those at ``Z = 0``;
    ``None``: no taper), or ``profile`` tabulates both radii along ``Z``.
    ``fiber_angle_out_of_plane`` is ``beta~`` (radians). See docs/taper.md.
    """

    inner_radius: float  # R1 at Z = 0
    outer_radius: float  # R2 at Z = 0
    helix_angle: float = 0.0  # alpha2, radians; > 0 right-handed
    young: float = 1.0  # E
    poisson: float = 0.5  # nu
    sectors: Sectors = field(default_factory=Sectors)
    name: str = ""
    inner_radius_tip: float | None = None  # R1 at Z = L (linear taper)
    outer_radius_tip: float | None = None  # R2 at Z = L (linear taper)
    profile: RadiusProfile | None = None  # tabulated R1(Z), R2(Z)
    fiber_angle_out_of_plane: float = 0.0  # beta~, radians
    # per-sector actuator calibration: the model sees ``gain * gamma + offset`` (a number for
    # every sector of the ring, or one per sector); see twin/model/activation.py
    gain: float | tuple[float, ...] = 1.0
    offset: float | tuple[float, ...] = 0.0

    def per_sector(self, name: str) -> tuple[float, ...]:
        """``gain`` or ``offset`` as one value per sector (``sectors.count``)."""
        v = getattr(self, name)
        return tuple(v) if isinstance(v, tuple) else (float(v),) * self.sectors.count

    @property
    def tapered(self) -> bool:
        """Whether the radii vary along Z."""
        if self.profile is not None:
            return True
        return ((self.inner_radius_tip is not None and self.inner_radius_tip != self.inner_radius)
                or (self.outer_radius_tip is not None
                    and self.outer_radius_tip != self.outer_radius))

    def radii(self, Z, length: float, derivative: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``(R1(Z), R2(Z))`` (or their ``derivative``-th Z derivatives, 0..2) at ``Z (nZ,)`` of
        an arm of length ``length``."""
        Z = np.asarray(Z, dtype=float)
        if self.profile is not None:
            p = self.profile
            return (_pchip(p.Z, p.inner)(Z, nu=derivative), _pchip(p.Z, p.outer)(Z, nu=derivative))
        out = []
        for base, tip in ((self.inner_radius, self.inner_radius_tip),
                          (self.outer_radius, self.outer_radius_tip)):
            tip = base if tip is None else tip
            if derivative == 0:
                out.append(base + (tip - base) * (Z / length))
            elif derivative == 1:
                out.append(np.full(Z.shape, (tip - base) / length))
            else:
                out.append(np.zeros(Z.shape))
        return out[0], out[1]

    @property
    def helix_rate(self) -> float:
        """``k = tan(alpha2) / R2``: the fiber helix's angular rate along Z (docs/physics.md
        Sec. 3)."""
        return math.tan(self.helix_angle) / self.outer_radius


@dataclass(frozen=True)
class Arm:
    """A clamped active filament of reference length ``L`` built from concentric rings."""

    length: float  # L
    rings: tuple[Ring, ...]
    filled: bool = True
    name: str = "arm"
    inextensible: bool = False
    density: float | None = None  # mass per unit reference volume, for loads and the twin
    core_young: float | None = None  # passive core modulus (default: innermost ring's)
    core_poisson: float | None = None
    units: str = "nondimensional"
    # Kelvin-Voigt retardation time tau = eta / E of the material (the arm's time unit): the
    # twin's physical damping (docs/physics.md Sec. 11 (11.1)); None: not given
    retardation_time: float | None = None

    def __post_init__(self):
        _validate_arm(self)

    @cached_property
    def tapered(self) -> bool:
        """Whether the arm needs the tapered model of docs/physics.md Sec. 5: some ring's radii
        vary along Z or some ring has ``fiber_angle_out_of_plane != 0``. The strains
        (:func:`twin.model.strains.strain_field`) decide on it once per arm; every other stage
        treats all arms alike."""
        return any(r.tapered or r.fiber_angle_out_of_plane != 0 for r in self.rings)

    def radii(self, Z, derivative: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Ring radii ``(R1, R2)``, each ``(M, nZ)``, at ``Z (nZ,)`` (or their Z derivatives)."""
        Z = np.atleast_1d(np.asarray(Z, dtype=float))
        pairs = [r.radii(Z, self.length, derivative) for r in self.rings]
        return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])

    @property
    def knots(self) -> tuple[float, ...]:
        """Interior profile nodes, where the radii's second derivative may jump (the shape
        integrator steps across them, never over them)."""
        zs = {z for r in self.rings if r.profile is not None for z in r.profile.Z[1:-1]}
        return tuple(sorted(zs))

    @property
    def outer_radius(self) -> float:
        """``R0``, the largest ``R2``."""
        return max(r.outer_radius for r in self.rings)

    @property
    def n_gamma(self) -> int:
        """Length of the control vector ``Gamma`` (one entry per sector of every ring)."""
        return sum(r.sectors.count for r in self.rings)

    @property
    def ring_slices(self) -> tuple[slice, ...]:
        """Where each ring's sector activations sit inside ``Gamma``."""
        out, start = [], 0
        for r in self.rings:
            out.append(slice(start, start + r.sectors.count))
            start += r.sectors.count
        return tuple(out)

    @property
    def single_helix_rate(self) -> bool:
        """True when every ring shares one helix rate ``k``: the intrinsic shape is then a helix
        in closed form (docs/physics.md Sec. 4)."""
        if self.tapered:
            return False
        ks = [r.helix_rate for r in self.rings]
        return max(ks) - min(ks) <= 1e-14 * max(1.0, max(abs(k) for k in ks))


@lru_cache(maxsize=256)
def _pchip(Z: tuple[float, ...], values: tuple[float, ...]):
    from scipy.interpolate import PchipInterpolator

    return PchipInterpolator(np.asarray(Z), np.asarray(values), extrapolate=True)


def _validate_arm(arm: Arm) -> None:
    """Checks of docs/physics.md Sec. 1, for arms built in Python as well as from files."""
    if not (arm.length > 0 and math.isfinite(arm.length)):
        raise SpecError("arm.length", f"got {arm.length!r}, expected 0 < length")
    if not arm.rings:
        raise SpecError("arm.rings", "expected at least one ring")
    prev_outer = None
    for i, ring in enumerate(arm.rings):
        p = f"arm.rings[{i}]"
        if not (ring.inner_radius >= 0):
            raise SpecError(f"{p}.inner_radius", f"got {ring.inner_radius!r}, expected >= 0")
        if not (ring.outer_radius > ring.inner_radius):
            raise SpecError(
                f"{p}.outer_radius",
                f"got {ring.outer_radius!r}, expected inner_radius ({ring.inner_radius!r})"
                " < outer_radius",
            )
        if prev_outer is not None and ring.inner_radius < prev_outer - 1e-15:
            raise SpecError(
                f"{p}.inner_radius",
                f"got {ring.inner_radius!r}: ring overlaps ring {i - 1} (its outer_radius is"
                f" {prev_outer!r}); rings go innermost first and must not overlap",
            )
        prev_outer = ring.outer_radius
        _validate_taper(arm, ring, p)
        if not (abs(ring.helix_angle) < math.pi / 2):
            raise SpecError(
                f"{p}.helix_angle", f"got {ring.helix_angle!r}, expected -pi/2 < helix_angle < pi/2"
            )
        if not (ring.young > 0 and math.isfinite(ring.young)):
            raise SpecError(f"{p}.young", f"got {ring.young!r}, expected 0 < young")
        if not (-1 < ring.poisson <= 0.5):
            raise SpecError(f"{p}.poisson", f"got {ring.poisson!r}, expected -1 < poisson <= 0.5")
        s = ring.sectors
        if not (isinstance(s.count, int) and s.count >= 1):
            raise SpecError(f"{p}.sectors.count", f"got {s.count!r}, expected an integer >= 1")
        if not (0 < s.width <= 2 * math.pi / s.count + 1e-12):
            raise SpecError(
                f"{p}.sectors.width",
                f"got {s.width!r}, expected 0 < width <= 2 pi / count = {2 * math.pi / s.count!r}",
            )
        _validate_activation_map(ring, p)
    if arm.tapered:
        _validate_radii_along(arm)
    if arm.density is not None and not (arm.density > 0):
        raise SpecError("arm.density", f"got {arm.density!r}, expected 0 < density")
    if arm.retardation_time is not None and not (math.isfinite(arm.retardation_time)
                                                 and arm.retardation_time >= 0):
        raise SpecError("arm.retardation_time",
                        f"got {arm.retardation_time!r}, expected 0 <= retardation_time")
    if arm.core_young is not None and not (arm.core_young > 0):
        raise SpecError("arm.core_young", f"got {arm.core_young!r}, expected 0 < core_young")
    if arm.core_poisson is not None and not (-1 < arm.core_poisson <= 0.5):
        raise SpecError(
            "arm.core_poisson", f"got {arm.core_poisson!r}, expected -1 < core_poisson <= 0.5"
        )


def _validate_activation_map(ring: Ring, p: str) -> None:
    """Per-sector ``gain > 0`` and finite ``offset``: a number or one per sector."""
    for name, positive in (("gain", True), ("offset", False)):
        v = getattr(ring, name)
        values = v if isinstance(v, tuple) else (v,)
        if isinstance(v, tuple) and len(v) != ring.sectors.count:
            raise SpecError(f"{p}.{name}", f"got {len(v)} values, expected a number or one per "
                            f"sector ({ring.sectors.count})")
        for x in values:
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x) \
                    or (positive and not x > 0):
                rng = "0 < gain (a dead or reversed sector is not modelled)" if positive \
                    else "a finite offset"
                raise SpecError(f"{p}.{name}", f"got {v!r}, expected {rng}")


def _validate_taper(arm: Arm, ring: Ring, p: str) -> None:
    """The taper data of one ring on its own (docs/physics.md Sec. 5)."""
    if not (abs(ring.fiber_angle_out_of_plane) < math.pi / 2):
        raise SpecError(f"{p}.fiber_angle_out_of_plane",
                        f"got {ring.fiber_angle_out_of_plane!r}, expected -pi/2 < "
                        "fiber_angle_out_of_plane < pi/2")
    for name in ("inner_radius_tip", "outer_radius_tip"):
        v = getattr(ring, name)
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise SpecError(f"{p}.{name}", f"got {v!r}, expected a finite {name} >= 0")
    prof = ring.profile
    if prof is None:
        return
    if ring.inner_radius_tip is not None or ring.outer_radius_tip is not None:
        raise SpecError(f"{p}.profile", "give either a profile or inner/outer_radius_tip, not both")
    Z = np.asarray(prof.Z, dtype=float)
    if Z.ndim != 1 or len(Z) < 2 or not np.all(np.isfinite(Z)):
        raise SpecError(f"{p}.profile.Z", f"got {prof.Z!r}, expected at least 2 finite numbers")
    for name in ("inner", "outer"):
        v = getattr(prof, name)
        if len(v) != len(Z):
            raise SpecError(f"{p}.profile.{name}",
                            f"got {len(v)} values, expected one per Z node ({len(Z)})")
        if not np.all(np.isfinite(v)):
            raise SpecError(f"{p}.profile.{name}", f"got {v!r}, expected finite numbers")
    if np.any(np.diff(Z) <= 0):
        raise SpecError(f"{p}.profile.Z", f"got {prof.Z!r}, expected strictly increasing values")
    tol = 1e-12 * arm.length
    if abs(Z[0]) > tol or abs(Z[-1] - arm.length) > tol:
        raise SpecError(f"{p}.profile.Z", f"got {prof.Z!r}, expected to run from Z = 0 to "
                        f"Z = L = {arm.length!r}")
    if prof.inner[0] != ring.inner_radius or prof.outer[0] != ring.outer_radius:
        raise SpecError(f"{p}.profile", f"the profile at Z = 0 ({prof.inner[0]!r}, "
                        f"{prof.outer[0]!r}) differs from inner_radius, outer_radius "
                        f"({ring.inner_radius!r}, {ring.outer_radius!r})")


#: Points checked between consecutive profile nodes (PCHIP curves of two rings could cross
#: between nodes even when they do not at them).
_CHECKS_PER_INTERVAL = 8


def _validate_radii_along(arm: Arm) -> None:
    """``0 <= R1 < R2`` and no overlap of neighbouring rings at every profile node and at both
    ends (which suffices for linear tapers), then at a few points between nodes (two rings'
    PCHIP curves could cross there)."""
    nodes = np.array(sorted({0.0, arm.length, *arm.knots}))
    t = np.linspace(0.0, 1.0, _CHECKS_PER_INTERVAL + 1)[1:-1]
    between = (nodes[:-1, None] + (nodes[1:] - nodes[:-1])[:, None] * t).reshape(-1)
    for Z in (nodes, between):
        _check_radii_at(arm, Z)


def _check_radii_at(arm: Arm, Z: np.ndarray) -> None:
    R1, R2 = arm.radii(Z)

    def where(i: int, which: str, j: int) -> str:
        ring = arm.rings[i]
        if ring.profile is not None:
            return f"arm.rings[{i}].profile.{which}"
        if Z[j] == 0.0:
            return f"arm.rings[{i}].{which}_radius"
        return f"arm.rings[{i}].{which}_radius_tip"

    def first(mask):
        bad = np.flatnonzero(mask)
        return int(bad[0]) if bad.size else None

    for i in range(len(arm.rings)):
        if (j := first(~(R1[i] >= 0))) is not None:
            raise SpecError(where(i, "inner", j),
                            f"R1 = {float(R1[i, j])!r} < 0 at Z = {float(Z[j])!r}")
        if (j := first(~(R2[i] > R1[i]))) is not None:
            r1, r2 = float(R1[i, j]), float(R2[i, j])
            raise SpecError(where(i, "outer", j), f"R2 = {r2!r} <= R1 = {r1!r} at Z = "
                            f"{float(Z[j])!r}, expected R1 < R2 along the whole arm")
        if i > 0 and (j := first(R1[i] < R2[i - 1] - 1e-15)) is not None:
            raise SpecError(where(i, "inner", j),
                            f"R1 = {float(R1[i, j])!r} at Z = {float(Z[j])!r}: ring overlaps "
                            f"ring {i - 1} (its R2 there is {float(R2[i - 1, j])!r}); rings must "
                            "not overlap anywhere along the arm")


def _default(cls: type, name: str) -> Any:
    """The dataclass default of ``cls.name``: the parser states no default of its own."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return ... if f.default is dataclasses.MISSING else f.default


def _sectors_from(st: Table) -> Sectors:
    sectors = Sectors(
        count=st.integer("count", _default(Sectors, "count"), ge=1),
        width=st.number("width", _default(Sectors, "width"), gt=0.0),
        offset=st.number("offset", _default(Sectors, "offset")),
    )
    st.reject_unknown()
    return sectors


def _ring_from(rt: Table) -> Ring:
    pt = rt.table("profile", None)
    profile = None
    if pt is not None:
        profile = RadiusProfile(Z=pt.vector("Z"), inner=pt.vector("inner"),
                                outer=pt.vector("outer"))
        pt.reject_unknown()
    # with a profile the base radii default to its first node
    base_in = profile.inner[0] if profile and profile.inner else ...
    base_out = profile.outer[0] if profile and profile.outer else ...
    half_pi = math.pi / 2
    ring = Ring(
        inner_radius=rt.number("inner_radius", base_in, ge=0.0),
        outer_radius=rt.number("outer_radius", base_out, gt=0.0),
        inner_radius_tip=rt.number("inner_radius_tip", _default(Ring, "inner_radius_tip"),
                                   ge=0.0),
        outer_radius_tip=rt.number("outer_radius_tip", _default(Ring, "outer_radius_tip"),
                                   gt=0.0),
        profile=profile,
        fiber_angle_out_of_plane=rt.number(
            "fiber_angle_out_of_plane", _default(Ring, "fiber_angle_out_of_plane"),
            gt=-half_pi, lt=half_pi),
        helix_angle=rt.number("helix_angle", _default(Ring, "helix_angle"),
                              gt=-half_pi, lt=half_pi),
        young=rt.number("young", _default(Ring, "young"), gt=0.0),
        poisson=rt.number("poisson", _default(Ring, "poisson"), gt=-1.0, le=0.5),
        sectors=_sectors_from(rt.table("sectors", {})),
        name=rt.string("name", _default(Ring, "name")),
        gain=_per_sector(rt, "gain", gt=0.0),
        offset=_per_sector(rt, "offset"),
    )
    rt.reject_unknown()
    return ring


def _per_sector(rt: Table, key: str, **bounds) -> float | tuple[float, ...]:
    """A ring's per-sector value: one number for all sectors, or a list (checked against the
    sector count by :func:`_validate_activation_map`)."""
    raw = rt.raw(key, _default(Ring, key))
    if isinstance(raw, list):
        values = rt.vector(key)
        for v in values:
            if "gt" in bounds and not v > bounds["gt"]:
                raise rt.error(key, f"got {raw!r}, expected {bounds['gt']} < {key} for every "
                               "sector")
        return values
    return rt.number(key, _default(Ring, key), **bounds)


def arm_from_dict(data: dict[str, Any], *, source: str | None = None) -> Arm:
    """Build an :class:`Arm` from the parsed ``[arm]`` table (not the whole document); every
    omitted key takes the dataclass default."""
    t = Table(data, "arm", source)
    rings = tuple(_ring_from(rt) for rt in t.tables("rings"))
    try:
        arm = Arm(
            length=t.number("length", gt=0.0),
            rings=rings,
            filled=t.boolean("filled", _default(Arm, "filled")),
            name=t.string("name", _default(Arm, "name")),
            inextensible=t.boolean("inextensible", _default(Arm, "inextensible")),
            density=t.number("density", _default(Arm, "density"), gt=0.0),
            core_young=t.number("core_young", _default(Arm, "core_young"), gt=0.0),
            core_poisson=t.number("core_poisson", _default(Arm, "core_poisson"), gt=-1.0,
                                  le=0.5),
            units=t.string("units", _default(Arm, "units")),
            retardation_time=t.number("retardation_time", _default(Arm, "retardation_time"),
                                      ge=0.0),
        )
    except SpecError as e:
        if e.source is None and source is not None:
            raise SpecError(e.field, str(e).split(": ", 1)[1], source=source) from None
        raise
    t.reject_unknown()
    return arm


def load_arm(path: str | Path) -> Arm:
    """Read an arm spec from a TOML file with an ``[arm]`` table."""
    path = Path(path)
    doc = read_toml(path)
    if "arm" not in doc:
        raise SpecError("arm", "missing [arm] table", source=str(path))
    if isinstance(doc["arm"], str) and "objective" in doc:  # `arm = "..."` and a goal
        raise SpecError("arm", f"this is a scenario, not an arm spec (its arm is "
                        f"{doc['arm']!r}): give the arm file, or the scenario to solve, path, "
                        "simulate or validate", source=str(path))
    return arm_from_dict(doc["arm"], source=str(path))


def read_toml(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(read_text(path))
    except tomllib.TOMLDecodeError as e:
        raise SpecError("file", f"not valid TOML: {e}", source=str(path)) from None
