"""Measured experiments on a physical arm: commanded activations and measured marker positions.

The format users write to (docs/formats.md "Measured experiments"). A run is a list of samples;
each has the commanded activation of every sector (rings innermost first, as ``Gamma``
everywhere), optionally a payload (a tip mass) and a time stamp, and the observed positions of
markers fixed on the arm at reference arc lengths ``Z``. Everything is in the arm's units. The
CSV form has one row per marker observation::

    # units = "si"                  (optional TOML header lines, see HEADER_KEYS)
    # gravity = [0.0, 0.0, -9.81]
    sample,gamma_0,gamma_1,gamma_2,marker,Z,x,y,z,payload,t
    0,-0.5,0.0,0.0,m1,0.1,0.001,0.0,0.0999,0.0,0.0

Readers for MCAP (twin's own JSON channels, ROS 2 bags) are in :mod:`twin.record.measured`;
all of them build a :class:`Measurements`. This module is pure numpy: it is read by the
calibration (:mod:`twin.control.calibrate`) and the replay (:mod:`twin.loop.measured`).
"""

from __future__ import annotations

import csv
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.errors import SpecError
from twin.spec.arm import Arm
from twin.spec.fields import MAX_MAGNITUDE, read_text

#: Header keys (``# key = value`` lines in TOML syntax before the column names; other lines
#: starting with ``#`` are comments).
HEADER_KEYS = ("units", "gravity", "fluid_density", "density", "source")
#: Optional CSV columns: gravity in the base frame per sample (overrides the header's).
GRAVITY_COLUMNS = ("gravity_x", "gravity_y", "gravity_z")
#: Optional CSV columns: the measured tip orientation of the sample, a unit quaternion
#: ``(w, x, y, z)`` of the tip frame ``[d1 d2 d3](L)`` in the measurement frame; cells left empty
#: on a row say nothing (the orientation may sit on the tip marker's row only).
ORIENTATION_COLUMNS = ("qw", "qx", "qy", "qz")
#: How far from 1 a measured quaternion's norm may be (rounding in a file), before it is refused.
QUATERNION_NORM_TOLERANCE = 1e-2
_KEY_LINE = re.compile(r"#\s*[A-Za-z_][A-Za-z0-9_]*\s*=")


@dataclass(frozen=True, eq=False)
class Measurements:
    """A measured run: ``S`` samples of ``K`` markers (arrays are read-only).

    ``gamma (S, n)`` commanded activations; ``markers`` the marker names and ``Z (K,)`` their
    reference arc lengths, NaN for the points of a sampled centreline (no material label:
    matched to the nearest point of the model's centreline); ``positions (S, K, 3)`` in the
    measurement frame, NaN where a marker was not observed in a sample; ``payload (S,)`` tip
    masses or None (unloaded);
    ``t (S,)`` time stamps or None; ``tip_orientation (S, 4)`` measured tip quaternions
    ``(w, x, y, z)`` (NaN rows: not measured) or None; ``gravity`` the gravitational acceleration
    in the arm's base frame (the arm starts along +z), zero for data taken without load or
    with the arm hanging in a fluid of its own density; ``sample_gravity (S, 3)`` or None:
    gravity in the base frame sample by sample (the base, or the gravity, reoriented between
    samples), which overrides ``gravity``; ``samples`` the sample ids.
    """

    gamma: np.ndarray
    markers: tuple[str, ...]
    Z: np.ndarray
    positions: np.ndarray
    payload: np.ndarray | None = None
    t: np.ndarray | None = None
    tip_orientation: np.ndarray | None = None
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fluid_density: float = 0.0
    density: float | None = None
    units: str | None = None
    samples: tuple[int, ...] = ()
    source: str = ""
    sample_gravity: np.ndarray | None = None

    def __post_init__(self):
        for name in ("gamma", "Z", "positions", "payload", "t", "tip_orientation",
                     "sample_gravity"):
            v = getattr(self, name)
            if v is not None:
                a = np.array(v, dtype=float)
                a.setflags(write=False)
                object.__setattr__(self, name, a)
        if not self.samples:
            object.__setattr__(self, "samples", tuple(range(len(self.gamma))))
        S, K = len(self.gamma), len(self.markers)
        if self.positions.shape != (S, K, 3) or self.Z.shape != (K,):
            raise SpecError("measurements", f"positions {self.positions.shape} and Z "
                            f"{self.Z.shape} do not match {S} samples of {K} markers")

    @property
    def n_samples(self) -> int:
        return len(self.gamma)

    @property
    def observed(self) -> np.ndarray:
        """``(S, K)`` True where a marker was observed."""
        return np.all(np.isfinite(self.positions), axis=-1)

    @property
    def loaded(self) -> bool:
        """Whether any load acted: gravity on the arm or a payload."""
        g = self.sample_gravity if self.sample_gravity is not None else self.gravity
        return bool(np.any(g)) or (self.payload is not None and bool(np.any(self.payload)))

    def gravity_of(self, i: int) -> tuple[float, float, float]:
        """Gravity in the base frame at sample ``i`` (``sample_gravity``, else ``gravity``)."""
        if self.sample_gravity is None:
            return self.gravity
        return tuple(float(g) for g in self.sample_gravity[i])

    def same_as(self, other: Measurements) -> bool:
        """Equal content (NaN equal to NaN), the source aside."""
        def eq(a, b):
            if a is None or b is None:
                return a is None and b is None
            return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))
        return (self.markers == other.markers and self.samples == other.samples
                and all(eq(getattr(self, n), getattr(other, n)) for n in
                        ("gamma", "Z", "positions", "payload", "t", "tip_orientation",
                         "sample_gravity"))
                and self.gravity == other.gravity and self.units == other.units
                and self.fluid_density == other.fluid_density and self.density == other.density)


def check_against(data: Measurements, arm: Arm) -> None:
    """The run fits the arm: one activation per sector, markers on the arm (``0 <= Z <= L``),
    matching units, finite commands; else a :class:`SpecError` naming what is wrong."""
    src = data.source or None
    if data.gamma.shape[1] != arm.n_gamma:
        raise SpecError("gamma", f"the data have {data.gamma.shape[1]} activations per sample, "
                        f"arm {arm.name!r} has {arm.n_gamma} sectors", source=src)
    bad = np.flatnonzero((data.Z < 0) | (data.Z > arm.length * (1 + 1e-12)))
    if bad.size:
        k = int(bad[0])
        raise SpecError("Z", f"marker {data.markers[k]!r} at Z = {float(data.Z[k])!r} is "
                        f"beyond the arm (expected 0 <= Z <= L = {arm.length!r})", source=src)
    if data.units is not None and data.units != arm.units:
        raise SpecError("units", f"the data are in {data.units!r}, arm {arm.name!r} in "
                        f"{arm.units!r}: convert one of them", source=src)
    if not data.observed.any():
        raise SpecError("positions", "no marker was observed in any sample", source=src)
    _check_finite(data, src)
    spread = _spread(data)  # markers on one arm are at most ~L apart, whatever the frame
    if spread > SPREAD_LIMIT * arm.length:
        raise SpecError("units", f"the markers of a sample are typically {spread:.4g} apart, "
                        f"{spread / arm.length:.3g} times the length of arm {arm.name!r} "
                        f"(L = {arm.length!r}): the data are not in the arm's units", source=src)


#: Markers of one sample are at most ``zeta L`` apart; the median over samples of their largest
#: distance beyond ``SPREAD_LIMIT L`` means other units (mm for m: 1000 L), not an outlier.
SPREAD_LIMIT = 2.0


def _spread(data: Measurements) -> float:
    """The median over samples of the largest distance between two observed markers."""
    p = np.where(data.observed[..., None], data.positions, np.nan)
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    per = np.max(np.nan_to_num(d, nan=-1.0).reshape(len(d), -1), axis=1)  # -1: none seen
    return float(np.median(per[per >= 0])) if np.any(per >= 0) else 0.0


def _check_finite(data: Measurements, src: str | None) -> None:
    """NaN or infinity where a number is needed (a reader may let them through: JSON does),
    named with the sample: commands, payloads, gravity, a marker seen in some coordinates."""
    for name in ("gamma", "payload", "sample_gravity", "t"):
        v = getattr(data, name)
        bad = [] if v is None else np.argwhere(~np.isfinite(v.reshape(len(v), -1)))
        if len(bad):
            raise SpecError(name, f"sample {data.samples[bad[0][0]]}: got {v[bad[0][0]].tolist()}, "
                            "expected finite numbers", source=src)
    if not all(math.isfinite(g) for g in data.gravity):
        raise SpecError("gravity", f"got {data.gravity!r}, expected finite numbers", source=src)
    part = np.argwhere(np.isfinite(data.positions).any(-1) & ~data.observed)
    if len(part):
        i, k = part[0]
        raise SpecError("positions", f"sample {data.samples[i]}, marker {data.markers[k]!r}: "
                        f"{data.positions[i, k].tolist()} is neither a position nor "
                        "unobserved (all NaN)", source=src)


# ---------------------------------------------------------------------------------------------
# CSV


def _header(lines: list[str], path: str) -> dict:
    try:
        head = tomllib.loads("\n".join(s.lstrip("#").strip() for s in lines))
    except tomllib.TOMLDecodeError as e:
        raise SpecError("header", f"the '# key = value' lines are not TOML: {e}",
                        source=path) from None
    for k in head:
        if k not in HEADER_KEYS:
            raise SpecError(f"header.{k}", f"unknown key (allowed: {', '.join(HEADER_KEYS)})",
                            source=path)
    g = head.get("gravity", [0.0, 0.0, 0.0])
    if not (isinstance(g, list) and len(g) == 3 and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in g)):
        raise SpecError("header.gravity", f"got {g!r}, expected 3 finite numbers", source=path)
    head["gravity"] = tuple(float(x) for x in g)
    return head


def _number(row: dict, col: str, line: int, path: str) -> float:
    raw = row.get(col)
    try:
        v = float(raw)
    except (TypeError, ValueError):
        raise SpecError(f"row {line}, column {col}", f"got {raw!r}, expected a number",
                        source=path) from None
    if not math.isfinite(v):
        raise SpecError(f"row {line}, column {col}", f"got {raw!r}, expected a finite number",
                        source=path)
    if abs(v) > MAX_MAGNITUDE:
        raise SpecError(f"row {line}, column {col}", f"got {raw!r}, expected a magnitude of at "
                        f"most {MAX_MAGNITUDE:g}", source=path)
    return v


def read_measurements_csv(path: str | Path) -> Measurements:
    """Read a measured run from CSV (module docstring); every error names the row (line number
    in the file) and the column."""
    path = Path(path)
    src = str(path)
    text = read_text(path).splitlines()  # UTF-8 (BOM dropped), bounded, no FIFO
    head_lines = [s for s in text if s.startswith("#") and _KEY_LINE.match(s)]  # else comments
    first = next((i for i, s in enumerate(text) if not s.startswith("#")), len(text))
    head = _header(head_lines, src)
    reader = csv.DictReader(text[first:])
    cols = reader.fieldnames or []
    n = sum(1 for c in cols if c.startswith("gamma_"))
    need = ["sample", *(f"gamma_{j}" for j in range(n)), "marker", "Z", "x", "y", "z"]
    missing = [c for c in need if c not in cols]
    if n == 0 or missing:
        raise SpecError("columns", f"missing {', '.join(missing or ['gamma_0'])} (expected "
                        "sample, gamma_0..gamma_{n-1}, marker, Z, x, y, z[, payload][, t])",
                        source=src)
    extra = [c for c in cols if c not in need and c not in ("payload", "t", *GRAVITY_COLUMNS,
                                                             *ORIENTATION_COLUMNS)]
    if extra:
        raise SpecError("columns", f"unknown column {extra[0]!r}", source=src)
    has_g = [c in cols for c in GRAVITY_COLUMNS]
    if any(has_g) and not all(has_g):
        raise SpecError("columns", "give all of gravity_x, gravity_y, gravity_z or none",
                        source=src)
    has_q = [c in cols for c in ORIENTATION_COLUMNS]
    if any(has_q) and not all(has_q):
        raise SpecError("columns", "give all of qw, qx, qy, qz or none", source=src)
    records = list(reader)
    rows = _rows(records, first, n, "payload" in cols, "t" in cols, all(has_g), src)
    qs = _orientations(records, first, src) if all(has_q) else None
    return _assemble(rows, head, src, "payload" in cols, "t" in cols, all(has_g), qs)


def _orientations(rows: list[dict], first: int, src: str) -> dict[int, tuple]:
    """``sample -> (w, x, y, z)`` from the rows that give one (all four cells, a unit
    quaternion; the rows of a sample agree); rows with the four cells empty say nothing."""
    out: dict[int, tuple] = {}
    for i, row in enumerate(rows):
        line = first + 2 + i
        cells = [row[c].strip() for c in ORIENTATION_COLUMNS]
        if not any(cells):
            continue
        if not all(cells):
            raise SpecError(f"row {line}, columns qw..qz", "give all four or leave all four "
                            "empty", source=src)
        q = tuple(_number(row, c, line, src) for c in ORIENTATION_COLUMNS)
        norm = math.sqrt(sum(x * x for x in q))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise SpecError(f"row {line}, columns qw..qz", f"norm {norm:.6g}, expected a unit "
                            "quaternion (w, x, y, z)", source=src)
        s = int(float(row["sample"]))
        if out.setdefault(s, q) != q:
            raise SpecError(f"row {line}, columns qw..qz", f"sample {s}: tip orientation "
                            "differs from its earlier rows", source=src)
    return out


def _rows(reader, first: int, n: int, has_payload: bool, has_t: bool, has_g: bool,
          src: str) -> list:
    out = []
    for i, row in enumerate(reader):
        line = first + 2 + i  # 1-based, after the column names
        if None in row or any(v is None for v in row.values()):
            raise SpecError(f"row {line}", "wrong number of fields", source=src)
        sample = _number(row, "sample", line, src)
        if sample != int(sample):
            raise SpecError(f"row {line}, column sample", f"got {row['sample']!r}, expected an "
                            "integer", source=src)
        marker = row["marker"].strip()
        if not marker:
            raise SpecError(f"row {line}, column marker", "empty marker name", source=src)
        g = tuple(_number(row, f"gamma_{j}", line, src) for j in range(n))
        pos = tuple(_number(row, c, line, src) for c in ("x", "y", "z"))
        # an empty Z: a point of a sampled centreline (a camera's), no reference arc length
        Z = math.nan if not row["Z"].strip() else _number(row, "Z", line, src)
        p = _number(row, "payload", line, src) if has_payload else 0.0
        if p < 0:
            raise SpecError(f"row {line}, column payload", f"got {p!r}, expected >= 0", source=src)
        t = _number(row, "t", line, src) if has_t else None
        grav = tuple(_number(row, c, line, src) for c in GRAVITY_COLUMNS) if has_g else None
        out.append((line, int(sample), g, marker, Z, pos, p, (t, grav)))
    if not out:
        raise SpecError("rows", "no data rows", source=src)
    return out


def _assemble(rows, head: dict, src: str, has_payload: bool, has_t: bool,
              has_g: bool, qs: dict | None = None) -> Measurements:
    samples: dict[int, tuple] = {}
    markers: dict[str, float] = {}
    seen: set = set()
    for line, s, g, m, Z, _pos, p, t in rows:
        if s in samples and samples[s] != (g, p, t):
            raise SpecError(f"row {line}", f"sample {s}: activation, payload, t or gravity "
                            "differ from its earlier rows", source=src)
        samples.setdefault(s, (g, p, t))
        if m in markers and markers[m] != Z and not (math.isnan(Z) and math.isnan(markers[m])):
            raise SpecError(f"row {line}, column Z", f"marker {m!r} has Z = {Z!r} here and "
                            f"{markers[m]!r} before: a marker's Z is fixed", source=src)
        markers.setdefault(m, Z)
        if (s, m) in seen:
            raise SpecError(f"row {line}", f"marker {m!r} given twice in sample {s}", source=src)
        seen.add((s, m))
    ids, names = sorted(samples), list(markers)
    si, mi = {s: i for i, s in enumerate(ids)}, {m: k for k, m in enumerate(names)}
    pos = np.full((len(ids), len(names), 3), np.nan)
    for _line, s, _g, m, _Z, xyz, _p, _t in rows:
        pos[si[s], mi[m]] = xyz
    return Measurements(
        gamma=np.array([samples[s][0] for s in ids]), markers=tuple(names),
        Z=np.array([markers[m] for m in names]), positions=pos,
        payload=np.array([samples[s][1] for s in ids]) if has_payload else None,
        t=np.array([samples[s][2][0] for s in ids]) if has_t else None,
        sample_gravity=np.array([samples[s][2][1] for s in ids]) if has_g else None,
        tip_orientation=None if qs is None else np.array(
            [qs.get(s, (math.nan,) * 4) for s in ids], dtype=float),
        gravity=head["gravity"], fluid_density=float(head.get("fluid_density", 0.0)),
        density=None if "density" not in head else float(head["density"]),
        units=head.get("units"), samples=tuple(ids), source=src)


def write_measurements_csv(data: Measurements, path: str | Path) -> Path:
    """Write ``data`` as CSV (floats with ``repr``: it reads back bit for bit); unobserved
    markers get no row."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = data.gamma.shape[1]
    lines = []
    if data.units is not None:
        lines.append(f'# units = "{data.units}"')
    if any(data.gravity):
        lines.append(f"# gravity = [{', '.join(repr(float(g)) for g in data.gravity)}]")
    if data.fluid_density:
        lines.append(f"# fluid_density = {data.fluid_density!r}")
    if data.density is not None:
        lines.append(f"# density = {data.density!r}")
    cols = ["sample", *(f"gamma_{j}" for j in range(n)), "marker", "Z", "x", "y", "z"]
    cols += (["payload"] if data.payload is not None else []) + (["t"] if data.t is not None
                                                                 else [])
    cols += list(GRAVITY_COLUMNS) if data.sample_gravity is not None else []
    cols += list(ORIENTATION_COLUMNS) if data.tip_orientation is not None else []
    lines.append(",".join(cols))
    for i, s in enumerate(data.samples):
        for k, m in enumerate(data.markers):
            if not data.observed[i, k]:
                continue
            Zk = "" if math.isnan(data.Z[k]) else repr(float(data.Z[k]))  # "": centreline
            vals = [str(s), *(repr(float(g)) for g in data.gamma[i]), m, Zk,
                    *(repr(float(x)) for x in data.positions[i, k])]
            if data.payload is not None:
                vals.append(repr(float(data.payload[i])))
            if data.t is not None:
                vals.append(repr(float(data.t[i])))
            if data.sample_gravity is not None:
                vals += [repr(float(g)) for g in data.sample_gravity[i]]
            if data.tip_orientation is not None:  # on every row of the sample; empty: none
                q = data.tip_orientation[i]
                vals += [repr(float(x)) for x in q] if np.all(np.isfinite(q)) else [""] * 4
            lines.append(",".join(vals))
    path.write_text("\n".join(lines) + "\n")
    return path


__all__ = ["GRAVITY_COLUMNS", "HEADER_KEYS", "ORIENTATION_COLUMNS", "Measurements", "check_against",
           "read_measurements_csv", "write_measurements_csv"]
