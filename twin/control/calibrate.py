"""Calibration: the arm parameters that best explain a measured run (docs/calibration.md).

Nonlinear least squares (``scipy.optimize.least_squares``, trust region reflective) of the
measured marker positions against the model's: the loaded statics (docs/physics.md Sec. 8) when
the run was loaded (gravity or a payload), the intrinsic shape (Secs. 3-4) when it was not,
placed in the measurement frame by the arm's base pose ``p = R(phi) r(Z) + t``.

The fit, in three passes:

1. a robust fit (``soft_l1`` loss, scale ``f_scale`` = the marker noise, given or 1 % of ``L``)
   from the nominal arm;
2. outlier rejection: the noise ``sigma`` is estimated robustly (1.4826 x the median absolute
   residual component), and an observation whose residual exceeds ``OUTLIER_SIGMAS sigma``
   (the 0.999 quantile of a 3-D Gaussian's distance is 4.03 sigma) is dropped and reported; the
   rejection is repeated on the refit until it stops changing;
3. a plain least-squares fit on the inliers, whose Jacobian ``J`` gives the covariance
   ``sigma^2 (J^T J)^-1`` with ``sigma^2 = SSR / (m - p)``.

Identifiability is decided on ``J`` with its columns scaled to unit norm: a parameter with no
effect (a zero column), or one with a large share of a direction whose singular value is below
``RANK_TOLERANCE`` of the largest (rank deficiency), is not identifiable: it is held at its
nominal value and reported without a standard error. Pairs of identified parameters with
``|correlation| > CORRELATION_LIMIT`` are reported as ``correlated``.

Derivatives: the spec's parameters change the arm (validated dataclasses), so ``J`` is by central
differences (``3-point``) in scaled parameters of order one (relative step ``eps^(1/3)``,
truncation ``O(h^2) ~ 1e-11``; the statics are solved to ``tol = 1e-12`` so their round-off
adds ``1e-12 / 6e-6 ~ 2e-7`` relative, far below any standard error of interest).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from twin.errors import ControlError, ModelError
from twin.lie import exp_so3, log_so3, quat_from_rotvec, quat_to_matrix
from twin.model.kinematics import intrinsic_shape
from twin.model.rod import rod_fields
from twin.model.section import section
from twin.model.statics import solve_statics
from twin.spec.arm import Arm
from twin.spec.loads import Loads
from twin.spec.measured import Measurements, check_against

FIT_GROUPS = ("young", "helix_angle", "gain", "offset", "density", "payload", "base_pose")
OUTLIER_SIGMAS = 4.03
RANK_TOLERANCE = 1e-6
CORRELATION_LIMIT = 0.99
#: statics grid and tolerance of a loaded fit (RKMK4, O(h^4): 50 steps put the discretisation
#: error near 1e-7 L, far below marker noise)
STATICS_STEPS, STATICS_TOL = 50, 1e-12
#: model evaluations of a fit: about EVALS_FIXED + EVALS_PER_PARAM p (calibrate's estimate)
EVALS_FIXED, EVALS_PER_PARAM = 80, 40


class CalibrationError(ControlError):
    """A calibration that cannot be set up as asked (a parameter name, a model the data need)."""


@dataclass(frozen=True)
class Parameter:
    """One fitted quantity, typed the way MuJoCo's sysid ``Parameter`` is: what it is
    (``quantity``: ``young``, ``helix_angle``, ``gain``, ``offset``, ``density``, ``payload``,
    ``base_rotation``, ``base_translation``), where (``ring``, ``sector``; ``index``: the
    component of a base pose), its nominal value and scale (``value = nominal + scale * (x -
    x0)`` with ``x`` of order one), its bounds, and whether it is ``frozen`` (held at its
    nominal value: the data cannot tell it apart). :attr:`name` is its text form
    (``gain[0][2]``), the key of the results and of ``--fit``."""

    quantity: str
    nominal: float
    scale: float
    lower: float = -np.inf
    upper: float = np.inf
    ring: int | None = None
    sector: int | None = None
    index: int | None = None
    frozen: bool = False

    @property
    def name(self) -> str:
        where = (i for i in (self.ring, self.sector, self.index) if i is not None)
        return self.quantity + "".join(f"[{i}]" for i in where)


#: The base pose's quantities (``--fit base_pose``).
_BASE = ("base_rotation", "base_translation")


def parameters(arm: Arm, data: Measurements, fit) -> tuple[Parameter, ...]:
    """The parameters named by ``fit`` (groups of :data:`FIT_GROUPS` or single names such as
    ``helix_angle[1]``), in a fixed order; a :class:`CalibrationError` names an unknown one."""
    every = _all_parameters(arm, data)
    chosen = []
    for token in fit:
        token = token.strip()
        hits = [p for p in every if token in (p.name, p.quantity)]
        if token == "base_pose":
            hits = [p for p in every if p.quantity in _BASE]
        if not hits and token in ("density", "payload"):
            raise CalibrationError(
                f"--fit {token}: " + ("the data are unloaded (no gravity, no payload), so the "
                                      "weight has no effect on them" if not data.loaded else
                                      "no density given (neither the arm's nor the data's)"))
        if not hits:
            names = ", ".join(FIT_GROUPS)
            raise CalibrationError(f"--fit: unknown parameter {token!r} (groups: {names}; or "
                                   "one of them indexed, e.g. helix_angle[0], gain[0][2])")
        chosen += [p for p in hits if p not in chosen]
    order = {p.name: i for i, p in enumerate(every)}
    return tuple(sorted(chosen, key=lambda p: order[p.name]))


def _all_parameters(arm: Arm, data: Measurements) -> list[Parameter]:
    out, L = [], arm.length
    for i, ring in enumerate(arm.rings):
        out.append(Parameter("young", ring.young, ring.young, 0.05 * ring.young, ring=i))
        out.append(Parameter("helix_angle", ring.helix_angle, 1.0, -1.5, 1.5, ring=i))
    for i, ring in enumerate(arm.rings):
        out += [Parameter("gain", g, 1.0, 0.05, ring=i, sector=j) for j, g in
                enumerate(ring.per_sector("gain"))]
    for i, ring in enumerate(arm.rings):
        out += [Parameter("offset", o, 1.0, ring=i, sector=j) for j, o in
                enumerate(ring.per_sector("offset"))]
    rho = arm.density if arm.density is not None else data.density  # the run's: a fallback
    if rho is not None:
        out.append(Parameter("density", rho, rho, 0.05 * rho))
        m_ref = rho * section(arm).area * L  # the arm's mass: the scale of a payload
        # an unknown tip mass added to every sample's (>= minus the smallest stated payload)
        least = 0.0 if data.payload is None else float(np.min(data.payload))
        out.append(Parameter("payload", 0.0, m_ref, -least))
    out += [Parameter("base_rotation", 0.0, 1.0, -math.pi, math.pi, index=k) for k in range(3)]
    out += [Parameter("base_translation", 0.0, L, index=k) for k in range(3)]
    return out


def apply(arm: Arm, params, values) -> Applied:
    """The arm with ``values`` of ``params`` substituted, and the non-arm values (density,
    payload, base pose) in a dict."""
    rings = [dict(young=r.young, helix_angle=r.helix_angle, gain=list(r.per_sector("gain")),
                  offset=list(r.per_sector("offset"))) for r in arm.rings]
    extra = {"base_rotation": np.zeros(3), "base_translation": np.zeros(3)}
    for p, v in zip(params, values, strict=True):
        key = p.quantity
        if key in ("young", "helix_angle"):
            rings[p.ring][key] = float(v)
        elif key in ("gain", "offset"):
            rings[p.ring][key][p.sector] = float(v)
        elif key in _BASE:
            extra[key][p.index] = float(v)
        else:  # density, payload
            extra[key] = float(v)
    new = []
    for r, old in zip(rings, arm.rings, strict=True):
        kw = {k: r[k] for k in ("young", "helix_angle")}
        for k in ("gain", "offset"):  # keep a scalar a scalar when every sector agrees
            vals = tuple(r[k])
            kw[k] = vals if vals != old.per_sector(k) or isinstance(getattr(old, k), tuple) \
                else getattr(old, k)
        new.append(dataclasses.replace(old, **kw))
    out = dataclasses.replace(arm, rings=tuple(new))
    if "density" in extra:
        out = dataclasses.replace(out, density=extra["density"])
    return Applied(out, extra)


# ---------------------------------------------------------------------------------------------
# the model of the measurements


def _hermite(st, Z: np.ndarray, der: bool = False):
    """The loaded centreline at ``Z`` by cubic Hermite interpolation of the nodes with
    ``r' = zeta d3`` (error ``O(h^4)``, below the statics' own); with ``der`` also its first
    and second derivatives in ``Z``."""
    Zn, r, dr = st.Z, st.r, st.zeta[:, None] * st.D[:, :, 2]
    h = Zn[1] - Zn[0]
    i = np.clip(((Z - Zn[0]) / h).astype(int), 0, len(Zn) - 2)
    s = ((Z - Zn[i]) / h)[:, None]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    pos = h00 * r[i] + h10 * h * dr[i] + h01 * r[i + 1] + h11 * h * dr[i + 1]
    if not der:
        return pos
    a, b, e = r[i] - r[i + 1], h * dr[i], h * dr[i + 1]
    d1 = ((6 * s**2 - 6 * s) * a + (3 * s**2 - 4 * s + 1) * b + (3 * s**2 - 2 * s) * e) / h
    return pos, d1, ((12 * s - 6) * a + (6 * s - 4) * b + (6 * s - 2) * e) / h**2


def _closest(st, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(points, unit tangents)`` (M, 3): the nearest points to ``P (M, 3)`` of the curve of
    :func:`_hermite` (``0 <= Z <= L``), by Newton on ``(c - P) . c' = 0`` from the nearest node
    (to round-off: the residual is then normal to the curve, and smooth in the parameters)."""
    Z = st.Z[np.argmin(np.linalg.norm(P[:, None] - st.r[None], axis=-1), axis=1)]
    for _ in range(4):  # quadratic: steps 3e-3, 5e-7, 6e-15 L from a node h = L/50 away
        c, d1, d2 = _hermite(st, Z, True)
        g, dg = np.sum((c - P) * d1, -1), np.sum(d1 * d1 + (c - P) * d2, -1)
        Z = np.clip(Z - g / np.where(dg > 0, dg, np.inf), st.Z[0], st.Z[-1])
    c, d1, _ = _hermite(st, Z, True)
    return c, d1 / np.linalg.norm(d1, axis=-1, keepdims=True)


class MeasurementModel:
    """Predicted marker positions ``(S, K, 3)`` in the measurement frame for parameter values;
    the loaded statics keep warm starts per sample."""

    def __init__(self, arm: Arm, data: Measurements, params, *, loaded: bool | None = None):
        self.arm, self.data, self.params = arm, data, tuple(params)
        self.loaded = data.loaded if loaded is None else loaded
        if not self.loaded and any(p.quantity in ("density", "payload") for p in self.params):
            raise CalibrationError("--fit density/payload: the data are unloaded (no gravity, "
                                   "no payload), so the weight has no effect on them")
        # markers with a reference arc length Z; the others (Z NaN) are centreline points,
        # matched to the nearest point of the predicted centreline
        self.labelled = np.isfinite(data.Z)
        self.order = np.argsort(data.Z[self.labelled], kind="stable")
        self.tangents = None  # (S, K, 3) unit tangents at the centreline points' matches
        self._warm: dict[int, object] = {}
        self.evaluations = 0
        self.progress = None  # progress(evaluations, estimated total), for the CLI
        # tip orientations in the fit: which samples' are used, and the weight (length unit
        # per radian: marker noise / orientation noise) that puts them on the markers' scale
        self.tip_keep, self.tip_weight, self.tip_sigma = None, 0.0, None
        q = data.tip_orientation
        self.tip_measured = None if q is None else quat_to_matrix(
            (np.nan_to_num(q, nan=1.0) / np.linalg.norm(np.nan_to_num(q, nan=1.0), axis=1,
                                                        keepdims=True)).T)

    def predict(self, values, params=None) -> np.ndarray:
        """Marker positions ``(S, K, 3)`` with ``values`` of ``params`` (default: all)."""
        return self.predict_pose(values, params)[0]

    def predict_pose(self, values, params=None, *, tip: bool = False):
        """``(positions (S, K, 3), tip frames (S, 3, 3) or None)`` in the measurement frame;
        the tip frame ``R(phi) D(L)`` only with ``tip``."""
        arm, extra = apply(self.arm, self.params if params is None else params, values)
        d = self.data
        self.evaluations += 1
        if self.progress is not None:
            total = evaluations_estimate(len(self.params))
            self.progress(min(self.evaluations, total - 1), total)
        Zs, lab = d.Z[self.labelled][self.order], self.labelled
        S, grid = d.n_samples, np.linspace(0.0, arm.length, STATICS_STEPS + 1)
        if self.loaded:
            sts = [self._statics(arm, extra, i) for i in range(S)]
            r = np.stack([_hermite(st, Zs) for st in sts])
            Dt = np.stack([st.D[-1] for st in sts]) if tip else None
        else:  # Z = L added only when the tip frame is asked for (else the very same call)
            sh = intrinsic_shape(arm, d.gamma, np.r_[Zs, arm.length] if tip else Zs) \
                if tip or lab.any() else None
            r = np.zeros((S, 0, 3)) if sh is None else sh.r[:, :-1] if tip else sh.r
            Dt = sh.D[:, -1] if tip else None
            if not lab.all():  # the centreline on a grid, for the centreline points
                g = intrinsic_shape(arm, d.gamma, grid)
                sts = [SimpleNamespace(Z=grid, r=g.r[i], D=g.D[i], zeta=np.broadcast_to(
                    g.zeta_hat[i], grid.shape)) for i in range(S)]
        out = np.full((S, len(d.Z), 3), np.nan)
        out[:, np.flatnonzero(lab)[self.order]] = r
        R, t = exp_so3(extra["base_rotation"]), extra["base_translation"]
        if not lab.all():
            self.tangents = np.full_like(out, np.nan)
            for i in range(S):  # measured points into the base frame, matched there
                ok = ~lab & np.all(np.isfinite(d.positions[i]), axis=-1)
                if ok.any():
                    out[i, ok], self.tangents[i, ok] = _closest(sts[i], (d.positions[i, ok]
                                                                        - t) @ R)
            self.tangents = self.tangents @ R.T
        return out @ R.T + t, None if Dt is None else R @ Dt

    def _statics(self, arm: Arm, extra: dict, i: int):
        d = self.data
        tip = (0.0 if d.payload is None else float(d.payload[i])) + extra.get("payload", 0.0)
        loads = Loads(gravity=d.gravity_of(i), density=arm.density if arm.density else d.density,
                      tip_mass=tip, fluid_density=d.fluid_density)
        st = solve_statics(rod_fields(arm, d.gamma[i], loads), loads,
                           inextensible=arm.inextensible, n_steps=STATICS_STEPS,
                           load_steps=2, tol=STATICS_TOL, warm_start=self._warm.get(i),
                           check_stability=False)
        self._warm[i] = st
        return st

    def tip_errors(self, frames: np.ndarray) -> np.ndarray:
        """``(S, 3)`` rotation vectors ``log(R_pred^T R_meas)`` (rad) of the predicted tip
        frames against the measured ones (meaningless where none was measured)."""
        return log_so3(np.swapaxes(frames, -1, -2) @ self.tip_measured)


# ---------------------------------------------------------------------------------------------
# the fit


@dataclass(frozen=True)
class Outlier:
    sample: int
    marker: str
    residual: float  # distance between measured and predicted, the arm's length unit


@dataclass(frozen=True)
class CalibrationResult:
    """``twin calibrate``: estimates (identified parameters fitted, the others at their
    nominal values), standard errors (None where not identifiable), the calibrated arm."""

    arm: Arm
    names: tuple[str, ...]
    nominal: tuple[float, ...]
    estimates: tuple[float, ...]
    std_errors: tuple[float | None, ...]
    identifiable: tuple[bool, ...]
    why_not: tuple[str, ...]
    correlated: tuple[tuple[str, str, float], ...]
    condition_number: float
    residual_rms: float
    sigma: float
    outliers: tuple[Outlier, ...]
    per_sample: tuple[float, ...]  # RMS distance per sample (inliers)
    per_marker: tuple[float, ...]  # RMS distance per marker (inliers)
    markers: tuple[str, ...]
    samples: tuple[int, ...]
    model: str  # "statics" or "intrinsic"
    extra: dict  # base pose and payload estimates
    nfev: int
    out: str | None = None
    evaluations: int = 0  # model evaluations in all (each: every sample once)
    orientation_rms: float | None = None  # RMS tip angle error (rad, inliers), if measured
    orientation_sigma: float | None = None  # the angular noise used (given or estimated)

    def to_dict(self) -> dict:
        def d(vals):
            return dict(zip(self.names, vals, strict=True))
        return {
            "estimates": d(self.estimates), "std_errors": d(self.std_errors),
            "identifiable": d(self.identifiable), "nominal": d(self.nominal),
            "why_not_identifiable": {n: w for n, w in zip(self.names, self.why_not, strict=True)
                                     if w},
            "correlated": [{"a": a, "b": b, "correlation": c} for a, b, c in self.correlated],
            "condition_number": self.condition_number, "residual_rms": self.residual_rms,
            "sigma": self.sigma, "outliers": [dataclasses.asdict(o) for o in self.outliers],
            "residual_per_sample": dict(zip(map(str, self.samples), self.per_sample,
                                            strict=True)),
            "residual_per_marker": dict(zip(self.markers, self.per_marker, strict=True)),
            "model": self.model, "nfev": self.nfev, "evaluations": self.evaluations,
            "out": self.out,
        } | ({} if self.orientation_rms is None else {
            "orientation_rms": self.orientation_rms, "orientation_sigma": self.orientation_sigma})


def _residuals(model: MeasurementModel, params, x, keep: np.ndarray) -> np.ndarray:
    """Marker residuals of the observations ``keep`` and, where ``model.tip_keep``, the tip
    rotation-vector errors times ``model.tip_weight`` (length unit)."""
    values = [p.nominal + p.scale * (xi - 1.0) for p, xi in zip(params, x, strict=True)]
    tk = model.tip_keep
    n_tip = 0 if tk is None else int(tk.sum())
    try:
        pred, frames = model.predict_pose(values, params, tip=n_tip > 0)
    except ModelError:  # no equilibrium, zeta_hat <= 0: a step too far (the solver backs off)
        return np.full(3 * (int(keep.sum()) + n_tip), 10.0 * model.arm.length)
    f = (pred - model.data.positions)[keep].reshape(-1)
    if n_tip:
        f = np.r_[f, model.tip_weight * model.tip_errors(frames)[tk].reshape(-1)]
    return f


def _fit(model, params, keep, x0, loss, f_scale):
    if not params:  # nothing to fit: the nominal arm
        return SimpleNamespace(x=np.zeros(0), nfev=1)
    lo = [1.0 + (p.lower - p.nominal) / p.scale for p in params]
    hi = [1.0 + (p.upper - p.nominal) / p.scale for p in params]
    x0 = np.clip(x0, np.nextafter(lo, np.inf), np.nextafter(hi, -np.inf))
    return least_squares(lambda x: _residuals(model, params, x, keep), x0, jac="3-point",
                         bounds=(lo, hi), loss=loss, f_scale=f_scale, x_scale=1.0,
                         xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200 * (len(params) + 1))


class Identifiability(NamedTuple):
    """Which parameters the data can tell apart: ``identifiable (p,)`` and, for the others,
    ``why`` not (``""`` for the identifiable ones)."""

    identifiable: np.ndarray
    why: list[str]


class Applied(NamedTuple):
    """:func:`apply`'s result: the arm with the values substituted, and the values that are
    not the arm's (``density``, ``payload``, ``base_rotation``, ``base_translation``)."""

    arm: Arm
    extra: dict


def identifiability(J: np.ndarray, names) -> Identifiability:
    """Which of the parameters ``names`` the Jacobian ``J`` with unit-norm columns can tell
    apart (module docstring)."""
    p = J.shape[1]
    ok, why = np.ones(p, bool), [""] * p
    norms = np.linalg.norm(J, axis=0)
    scale = max(float(norms.max(initial=0.0)), 1e-300)
    for j in np.flatnonzero(norms <= RANK_TOLERANCE * scale):
        ok[j], why[j] = False, "no effect on the measured positions"
    while ok.sum() > 0:
        idx = np.flatnonzero(ok)
        Jn = J[:, idx] / norms[idx]
        # p zero rows: with fewer measured numbers than parameters, the SVD of Jn alone has too
        # few singular values to show its null space (issue 25: "identified 4 of 4")
        _, s, Vt = np.linalg.svd(np.vstack([Jn, np.zeros((len(idx),) * 2)]), full_matrices=False)
        if s[-1] > RANK_TOLERANCE * s[0]:
            break
        v = np.abs(Vt[-1])
        partners = [names[idx[k]] for k in np.flatnonzero(v > 0.1)]
        for k in np.flatnonzero(v > 0.1):
            ok[idx[k]] = False
            why[idx[k]] = "not separable from " + ", ".join(
                n for n in partners if n != names[idx[k]]) + " on these data"
    return Identifiability(ok, why)


def evaluations_estimate(p: int) -> int:
    """About how many model evaluations a fit of ``p`` parameters takes (``EVALS_PER_PARAM``
    per parameter and ``EVALS_FIXED``; measured on the test fits: 40 to 105 for 1 parameter,
    226 to 253 for 4, 450 to 492 for 10)."""
    return EVALS_FIXED + EVALS_PER_PARAM * p


def calibrate(arm: Arm, data: Measurements, fit=("young", "helix_angle", "gain"), *,
              noise: float | None = None, orientation_noise: float | None = None,
              loaded: bool | None = None, progress=None) -> CalibrationResult:
    """Fit the parameters named by ``fit`` to the measured run ``data`` (module docstring);
    measured tip orientations, if any, are residuals too, weighted by ``orientation_noise``
    (rad; default: estimated like the marker noise). ``progress(done, total)`` is called after
    each model evaluation (total: an estimate)."""
    check_against(data, arm)
    params = parameters(arm, data, fit)
    model = MeasurementModel(arm, data, params, loaded=loaded)
    model.progress = progress
    keep = data.observed.copy()
    f_scale = noise if noise else 0.01 * arm.length
    tips = None if data.tip_orientation is None else np.all(np.isfinite(data.tip_orientation),
                                                            axis=1)
    if tips is not None and tips.any():
        model.tip_keep = tips.copy()  # first pass: a rigid body of markers 0.1 L across
        model.tip_weight = f_scale / (orientation_noise or f_scale / (0.1 * arm.length))
    x = np.ones(len(params))
    # which parameters the data can tell apart, at the nominal arm (fixed ones held there)
    J0 = _fit_jacobian(model, params, keep, x)
    ok, why = identifiability(J0, [p.name for p in params])
    params = tuple(dataclasses.replace(p, frozen=not o) for p, o in zip(params, ok, strict=True))
    free = [p for p in params if not p.frozen]
    res = _fit(model, free, keep, np.ones(len(free)), "soft_l1", f_scale)
    nfev = res.nfev
    for it in range(5):  # reject, refit, until the inliers stop changing
        pred, frames = model.predict_pose(_values(free, res.x), free,
                                          tip=model.tip_keep is not None)
        resid = pred - data.positions
        sigma = 1.4826 * float(np.median(np.abs(_components(model, resid, data.observed))))
        dist = np.linalg.norm(resid, axis=-1)
        new_keep = data.observed & ~(dist > OUTLIER_SIGMAS * max(sigma, 1e-300))
        new_tip = _tip_rejection(model, frames, tips, sigma, orientation_noise)
        if it > 0 and np.array_equal(new_keep, keep) and np.array_equal(new_tip, model.tip_keep):
            break
        keep, model.tip_keep = new_keep, new_tip
        res = _fit(model, free, keep, res.x, "linear", f_scale)
        nfev += res.nfev
    # standard errors, identifiability at the optimum, residuals, outliers
    x = np.asarray(res.x, dtype=float)
    J = _fit_jacobian(model, free, keep, x)
    ok2, why2 = identifiability(J, [p.name for p in free]) if free else (np.ones(0, bool), [])
    f = _residuals(model, free, x, keep)
    # a centreline point's residual along the curve is zero (its match is the nearest point)
    m, p = f.size - int((keep & ~model.labelled[None]).sum()), len(free)
    sigma2 = float(f @ f) / max(m - p, 1)
    # no residual degree of freedom: the noise is unknown, so nothing is identified
    ok2, why2 = (ok2, why2) if m > p else (ok2 & False, [f"no residual ({m} numbers)"] * p)
    se, corr, cond = _uncertainty(J, ok2, sigma2, [q.name for q in free])
    fitted = dict(zip([q.name for q in free], _values(free, x), strict=True))
    fse = {q.name: float(q.scale * se[k]) if ok2[k] else None for k, q in enumerate(free)}
    fwhy = {q.name: why2[k] for k, q in enumerate(free) if not ok2[k]}
    names = tuple(q.name for q in params)
    est = tuple(float(fitted.get(n, q.nominal)) for n, q in zip(names, params, strict=True))
    ident = tuple(not q.frozen and fse.get(q.name) is not None for q in params)
    reasons = tuple(w or fwhy.get(n, "") for n, w in zip(names, why, strict=True))
    cal, extra = apply(arm, params, est)
    dist = _distances(model, free, x)
    d2 = np.where(keep, dist, np.nan) ** 2
    with np.errstate(invalid="ignore"):
        per_s = np.sqrt(np.nanmean(d2, axis=1))
        per_m = np.sqrt(np.nanmean(d2, axis=0))
    out_idx = np.argwhere(data.observed & ~keep)
    outliers = tuple(Outlier(int(data.samples[i]), data.markers[k], float(dist[i, k]))
                     for i, k in out_idx)
    o_rms = None
    if model.tip_keep is not None:  # tip orientations: outliers named "tip_orientation"
        _, frames = model.predict_pose(_values(free, x), free, tip=True)
        ang = np.linalg.norm(model.tip_errors(frames), axis=-1)
        tips = np.all(np.isfinite(data.tip_orientation), axis=1)
        outliers += tuple(Outlier(int(data.samples[i]), "tip_orientation", float(ang[i]))
                          for i in np.flatnonzero(tips & ~model.tip_keep))
        o_rms = float(np.sqrt(np.mean(ang[model.tip_keep] ** 2))) if model.tip_keep.any() \
            else None
    out = CalibrationResult(
        arm=cal, names=names, nominal=tuple(q.nominal for q in params), estimates=est,
        std_errors=tuple(fse.get(n) if i else None for n, i in zip(names, ident, strict=True)),
        identifiable=ident, why_not=reasons, correlated=tuple(corr), condition_number=cond,
        residual_rms=float(np.sqrt(np.nanmean(d2))), sigma=math.sqrt(sigma2),
        outliers=outliers, per_sample=tuple(map(float, per_s)),
        per_marker=tuple(map(float, per_m)), markers=data.markers, samples=data.samples,
        model="statics" if model.loaded else "intrinsic",
        extra={k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in extra.items()},
        nfev=int(nfev), orientation_rms=o_rms, orientation_sigma=model.tip_sigma)
    if progress is not None:
        progress(model.evaluations, model.evaluations)
    return dataclasses.replace(out, evaluations=model.evaluations)


def _uncertainty(J: np.ndarray, ok: np.ndarray, sigma2: float, names):
    """``(std_errors (p,), correlated, condition_number)`` of the fit at the optimum: the
    Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` over the identifiable columns ``ok`` of the
    Jacobian ``J`` (NaN for the others), the pairs correlated beyond
    :data:`CORRELATION_LIMIT`, and the condition number of the column-normalised ``J``."""
    se = np.full(J.shape[1], np.nan)
    corr = []
    cond = math.inf
    if ok.any():
        idx = np.flatnonzero(ok)
        Jk = J[:, idx]
        norms = np.linalg.norm(Jk, axis=0)
        sv = np.linalg.svd(Jk / norms, compute_uv=False)
        cond = float(sv[0] / sv[-1])
        cov = sigma2 * np.linalg.inv(Jk.T @ Jk)
        se[idx] = np.sqrt(np.diag(cov))
        c = cov / np.outer(se[idx], se[idx])
        for a in range(len(idx)):
            for b in range(a + 1, len(idx)):
                if abs(c[a, b]) > CORRELATION_LIMIT:
                    corr.append((names[idx[a]], names[idx[b]], float(c[a, b])))
    return se, corr, cond


def _components(model, resid: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The residual components that carry noise, for its robust estimate (MAD): all three of
    a marker, the two normal to the curve of a centreline point (its match's tangent ``t``)."""
    lab, cur = model.labelled[None] & mask, ~model.labelled[None] & mask
    if not cur.any():
        return resid[lab]
    t = model.tangents[cur]
    helper = np.eye(3)[np.argmin(np.abs(t), axis=1)]  # an axis far from t
    e1 = np.cross(t, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    n = resid[cur]
    normal = np.stack([np.sum(n * e1, -1), np.sum(n * np.cross(t, e1), -1)], -1)
    return np.r_[resid[lab].reshape(-1), normal.reshape(-1)]


def _tip_rejection(model, frames, tips, sigma: float, given: float | None):
    """The tip orientations kept (None: none measured), and ``model.tip_weight`` set to
    ``sigma / sigma_angle``: ``sigma_angle`` given, else robust (1.4826 x the median absolute
    error component); an angle above ``OUTLIER_SIGMAS sigma_angle`` is rejected."""
    if model.tip_keep is None:
        return None
    e = model.tip_errors(frames)
    s_ang = max(given or 1.4826 * float(np.median(np.abs(e[tips]))), 1e-300)
    model.tip_weight = max(sigma, 1e-300) / s_ang
    model.tip_sigma = s_ang
    return tips & ~(np.linalg.norm(e, axis=-1) > OUTLIER_SIGMAS * s_ang)


def _values(params, x):
    return [p.nominal + p.scale * (xi - 1.0) for p, xi in zip(params, x, strict=True)]


def _distances(model, params, x) -> np.ndarray:
    """``(S, K)`` measured-to-predicted distances (NaN where not observed)."""
    return np.linalg.norm(model.predict(_values(params, x), params) - model.data.positions,
                          axis=-1)


def _fit_jacobian(model, params, keep, x) -> np.ndarray:
    """Central differences of the residuals in the scaled parameters (step as least_squares'
    ``3-point``: ``eps^(1/3) max(1, |x|)``); second-order one-sided ones next to a bound."""
    f0 = _residuals(model, params, x, keep)
    J = np.empty((f0.size, len(params)))
    for j, p in enumerate(params):
        h = np.finfo(float).eps ** (1 / 3) * max(1.0, abs(x[j]))
        e = np.zeros_like(x)
        e[j] = h
        lo, hi = 1.0 + (p.lower - p.nominal) / p.scale, 1.0 + (p.upper - p.nominal) / p.scale

        def f(k, e=e):
            return _residuals(model, params, x + k * e, keep)
        if x[j] - h < lo:
            J[:, j] = (-3 * f0 + 4 * f(1) - f(2)) / (2 * h)
        elif x[j] + h > hi:
            J[:, j] = (3 * f0 - 4 * f(-1) + f(-2)) / (2 * h)
        else:
            J[:, j] = (f(1) - f(-1)) / (2 * h)
    return J


def synthetic_run(arm: Arm, gamma, Z, *, markers=None, noise: float = 0.0, seed: int = 0,
                  outliers: float = 0.0, gravity=(0.0, 0.0, 0.0), payload=None,
                  base_rotation=(0.0, 0.0, 0.0), base_translation=(0.0, 0.0, 0.0),
                  units: str | None = None, tip_noise: float | None = None) -> Measurements:
    """A measured run made by the model itself: ``arm`` (the "true" arm) at commands
    ``gamma (S, n)``, markers at ``Z (K,)``, under ``gravity`` (3,) or per sample ``(S, 3)``,
    seen from a frame where the base has this pose,
    Gaussian noise ``noise`` per component, and a fraction ``outliers`` of the observations
    replaced by gross errors (a marker swapped or lost: uniform within ``L / 4``); with
    ``tip_noise`` (rad) the tip orientation too, ``R(phi) D(L) exp([n]_x)``, ``n`` Gaussian
    of ``tip_noise`` per component (drawn after the markers' noise and outliers)."""
    rng = np.random.default_rng(seed)
    gamma = np.atleast_2d(np.asarray(gamma, dtype=float))
    Z = np.asarray(Z, dtype=float)
    names = tuple(markers or (f"m{k}" for k in range(len(Z))))
    pay = None if payload is None else np.broadcast_to(np.asarray(payload, float),
                                                        (len(gamma),)).copy()
    g = np.asarray(gravity, dtype=float)  # (3,) for the run, or (S, 3) sample by sample
    base = Measurements(gamma=gamma, markers=names, Z=Z, positions=np.zeros((len(gamma),
                        len(Z), 3)), payload=pay,
                        gravity=tuple(map(float, g)) if g.ndim == 1 else (0.0, 0.0, 0.0),
                        sample_gravity=g if g.ndim == 2 else None, density=arm.density,
                        units=units)
    params = [p for p in _all_parameters(arm, base) if p.quantity in _BASE]
    model = MeasurementModel(arm, base, params)
    pos, frames = model.predict_pose([*base_rotation, *base_translation], params,
                                     tip=tip_noise is not None)
    pos = pos + noise * rng.standard_normal(pos.shape)
    bad = rng.random(pos.shape[:2]) < outliers
    pos[bad] += rng.uniform(-0.25, 0.25, (int(bad.sum()), 3)) * arm.length
    q = None
    if tip_noise is not None:
        R = frames @ exp_so3(tip_noise * rng.standard_normal((len(gamma), 3)))
        q = quat_from_rotvec(log_so3(R))
    return dataclasses.replace(base, positions=pos, tip_orientation=q)


__all__ = ["FIT_GROUPS", "Applied", "CalibrationError", "CalibrationResult", "Identifiability",
           "MeasurementModel", "Outlier", "Parameter", "apply", "calibrate", "identifiability",
           "parameters", "synthetic_run"]
