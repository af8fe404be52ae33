"""Multistart solvers of the inverse problem (paper Sec. III, docs/physics.md Sec. 6).

* ``method="gradient"``: SLSQP with the analytic gradient of ``J`` and the analytic Jacobian of
  every constraint (:mod:`twin.control.problem`). All ``starts`` seeded feasible points first
  descend *together* through batched, projected Levenberg-Marquardt steps on the augmented
  Lagrangian of the problem (every objective term is a sum of squares, and so is the
  augmented-Lagrangian penalty; one batched shape evaluation per step serves every start). The
  descended points are grouped (starts that met within 1e-3 of the box size are one), and SLSQP
  polishes one representative per group under the exact constraints, best presolve merit first,
  until a group hits the goal exactly (feasible, ``J`` at rounding level: nothing can beat it);
  the starts of the remaining groups are counted in ``unpolished`` (``polish_all = true``
  polishes every group, for a complete list of local optima). ``presolve_iterations = 0`` runs
  SLSQP from every start instead.
* ``method="nelder-mead"``: the paper-faithful baseline, Nelder-Mead on the exact (L1) penalty
  ``J + mu * sum max(0, -g)`` within the activation bounds, from the same starts.

Both return the best *feasible* local optimum and the distinct optima found (when several hit
the goal exactly, the one with the least activation ``|Gamma|``). When nothing
feasible is found the least-violating point is returned with ``feasible = False``; when the goal
is out of reach the best feasible point is returned with ``reached = False`` and its deviation.
Neither case raises.

Starting points: uniform in the activation box from ``numpy.random.default_rng(seed)``; a sample
that violates a constraint is pulled towards the rest activation (``0`` clipped to the box) by
halving until it is feasible (curvature and extension are convex in ``Gamma``, so this succeeds
for them); samples still infeasible (obstacles, direction) are replaced by further samples.
The same ``seed`` gives the same starts and the same answer.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from twin.control.clearance import body_clearance
from twin.control.constraints import FEASIBILITY_TOLERANCE
from twin.control.problem import Evaluation, Problem
from twin.model.kinematics import contraction_ratio, intrinsic_shape
from twin.model.strains import intrinsic_strains, strain_field
from twin.spec.arm import Arm
from twin.spec.scenario import METHODS, Scenario

#: Penalty weight of the Nelder-Mead baseline (per unit of constraint violation).
PENALTY = 1e4
#: Penalty parameter mu of the batched augmented-Lagrangian presolve.
ALM_PENALTY = 100.0
#: Uniform Z samples of the independent clearance check of a returned answer.
CHECK_SAMPLES = 2001


@dataclass(frozen=True, eq=False)
class Optimum:
    """A distinct local optimum: where it is, what it costs, how many starts ended there."""

    gamma: np.ndarray  # (n,)
    cost: float
    feasible: bool
    violation: float
    endpoint: np.ndarray  # (3,)
    count: int

    def to_dict(self) -> dict:
        return {"gamma": self.gamma.tolist(), "cost": self.cost, "feasible": self.feasible,
                "violation": self.violation, "endpoint": self.endpoint.tolist(),
                "count": self.count}


def extension_report(arm: Arm, zeta_hat, zeta_hat_at, contraction_ratio=None) -> dict:
    """The JSON keys for the arm's extension: ``zeta_hat`` (a number on a uniform arm, where it
    is constant; on a tapered arm the list at ``zeta_hat_at`` with its min and max) and, when
    given, ``contraction_ratio`` ``L_Gamma / L``."""
    if strain_field(arm).uniform:
        out: dict = {"zeta_hat": float(zeta_hat[0])}
    else:
        z = [float(v) for v in zeta_hat]
        out = {"zeta_hat": z, "zeta_hat_at": [float(v) for v in zeta_hat_at],
               "zeta_hat_min": min(z), "zeta_hat_max": max(z)}
    if contraction_ratio is not None:
        out["contraction_ratio"] = contraction_ratio
    return out


@dataclass(frozen=True, eq=False)
class SolveResult:
    """The answer of :func:`solve` (all arrays are fresh copies)."""

    gamma: np.ndarray  # (n,) the minimising activations
    cost: float  # J
    endpoint: np.ndarray  # (3,) r(L) of the forward model at gamma
    feasible: bool
    reached: bool  # feasible and every objective term within tolerance
    zeta_hat: tuple[float, ...]  # intrinsic stretch at ``zeta_hat_at`` (the plan's zeta grid)
    time_s: float
    nfev: int  # shape evaluations (with or without derivatives)
    njev: int  # of which with derivatives
    method: str
    starts: int
    seed: int
    deviations: tuple[float, ...]  # per objective term
    constraints: dict  # constraint values at gamma (see SolveResult.to_dict)
    optima: tuple[Optimum, ...]  # distinct local optima, best first
    message: str = ""
    local_success: int = 0  # starts whose local solve ended feasible
    unpolished: int = 0  # starts not polished because an exact hit was already found
    problem: Problem | None = field(default=None, repr=False)
    zeta_hat_at: tuple[float, ...] = (0.0,)  # the Z of ``zeta_hat``
    contraction_ratio: float = 1.0  # L_Gamma / L

    @property
    def deviation(self) -> float:
        """The first objective term's deviation (endpoint distance for Eq. 7)."""
        return self.deviations[0]

    def to_dict(self) -> dict:
        L = self.problem.arm.length if self.problem is not None else float("nan")
        return {
            "gamma": self.gamma.tolist(), "cost": self.cost, "endpoint": self.endpoint.tolist(),
            "feasible": self.feasible, "reached": self.reached,
            **extension_report(self.problem.arm, self.zeta_hat, self.zeta_hat_at,
                               self.contraction_ratio),
            "deviation": self.deviation,
            "deviation_over_L": self.deviation / L, "deviations": list(self.deviations),
            "time_s": self.time_s, "nfev": self.nfev, "njev": self.njev, "method": self.method,
            "starts": self.starts, "seed": self.seed, "local_success": self.local_success,
            "unpolished": self.unpolished,
            "constraints": self.constraints, "optima": [o.to_dict() for o in self.optima],
            "message": self.message,
        }


class _Counted:
    """Caches the last evaluation (SLSQP asks for f, grad, g, dg at the same x) and counts."""

    def __init__(self, problem: Problem):
        self.problem = problem
        self.nfev = 0
        self.njev = 0
        self._x = None
        self._ev: Evaluation | None = None

    def at(self, x, *, jac: bool = True) -> Evaluation:
        x = np.asarray(x, dtype=float)
        if self._x is not None and np.array_equal(x, self._x) and (
                not jac or self._ev.grad is not None):
            return self._ev
        ev = self.problem.evaluate(x, jac=jac)
        self.nfev += 1
        self.njev += jac
        if not np.isfinite(ev.cost):  # cannot happen for finite x; guard the solvers anyway
            ev = Evaluation(gamma=ev.gamma, cost=1e300, grad=np.zeros_like(x), g=ev.g,
                            dg=ev.dg, deviations=ev.deviations, violation=1e300,
                            endpoint=ev.endpoint, zeta_hat=ev.zeta_hat)
        self._x, self._ev = x.copy(), ev
        return ev


def starting_points(problem: Problem, count: int, seed: int, *, x0=None) -> np.ndarray:
    """``count`` seeded starting activations ``(count, n)``, feasible wherever possible."""
    lo, hi = problem.lower, problem.upper
    rng = np.random.default_rng(seed)
    rest = np.clip(0.0, lo, hi)
    chosen = [] if x0 is None else [np.clip(np.asarray(x0, dtype=float).reshape(-1), lo, hi)]
    fallback = []
    for _ in range(8):
        if len(chosen) >= count:
            break
        cand = lo + (hi - lo) * rng.random((max(2 * count, 8), problem.n))
        for _ in range(12):  # pull infeasible samples towards the rest activation
            _, _, viol, _ = problem.values(cand)
            bad = viol > 0
            if not np.any(bad):
                break
            cand[bad] = rest + 0.5 * (cand[bad] - rest)
        _, _, viol, _ = problem.values(cand)
        chosen.extend(cand[viol <= 0])
        fallback.extend(cand[viol > 0])
    pts = (chosen + fallback)[:count]
    while len(pts) < count:  # nothing feasible: use what there is
        pts.append(lo + (hi - lo) * rng.random(problem.n))
    return np.array(pts[:count])


def _batched_descent(problem: Problem, X: np.ndarray, iterations: int):
    """Augmented-Lagrangian Levenberg-Marquardt for every row of ``X (B, n)`` at once.

    The merit is ``J + 1/(2 mu) sum (max(0, lambda - mu g)^2 - lambda^2)`` (the augmented
    Lagrangian of ``g >= 0``), which is a sum of squares: residuals ``e`` of the objective and
    ``max(0, lambda - mu g) / sqrt(2 mu)`` of the constraints. Steps are projected Newton
    steps on the bounds (Bertsekas 1982); the multipliers are updated,
    ``lambda <- max(0, lambda - mu g)``, whenever a start's inner iteration has converged.
    Returns the descended points, their objective ``J`` plus violation, and the number of shape
    evaluations.
    """
    lo, hi = problem.lower, problem.upper
    B, n = X.shape
    X = X.copy()
    mu = ALM_PENALTY
    eye = np.eye(n)

    def merit(Xs, lam_s):
        e, de, g, dg, viol = problem.residuals(Xs)
        shifted = lam_s - mu * g
        act = shifted > 0
        ec = np.where(act, shifted, 0.0) / np.sqrt(2 * mu)
        dec = -np.sqrt(mu / 2) * np.where(act[..., None], dg, 0.0)
        ee = np.concatenate([e, ec], axis=1)
        return (ee, np.concatenate([de, dec], axis=1), np.sum(ee * ee, axis=1), g,
                np.sum(e * e, axis=1), viol)

    lam_c = np.zeros((B, problem.plan.cons.size))
    e, de, f, g, J, viol = merit(X, lam_c)
    lam = np.full(B, 1e-3)
    live = np.ones(B, bool)
    inner = np.zeros(B, int)
    nfev = B
    for _ in range(iterations):
        idx = np.flatnonzero(live)
        if idx.size == 0:
            break
        Jt = np.swapaxes(de[idx], 1, 2)  # (b, n, q)
        H = Jt @ de[idx]
        gr = np.einsum("bnq,bq->bn", Jt, e[idx])
        # projected Newton: a variable at a bound whose gradient pushes it out is held there
        x = X[idx]
        tol = 1e-10 * (hi - lo + 1.0)
        held = ((x <= lo + tol) & (gr > 0)) | ((x >= hi - tol) & (gr < 0))
        free = ~held
        H = H * (free[:, :, None] & free[:, None, :]) + held[:, :, None] * eye
        gr = np.where(free, gr, 0.0)
        diag = np.einsum("bii->bi", H)
        damp = lam[idx, None] * (diag + 1e-9 * np.max(diag, axis=1, keepdims=True) + 1e-12)
        step = -np.linalg.solve(H + damp[:, :, None] * eye, gr[..., None])[..., 0]
        Xn = np.clip(x + step, lo, hi)
        en, den, fn, gn, Jn, vn = merit(Xn, lam_c[idx])
        nfev += idx.size
        better = fn < f[idx]
        gain = f[idx] - fn
        moved = np.max(np.abs(Xn - x), axis=1)
        ok = idx[better]
        X[ok], e[ok], de[ok], f[ok], g[ok], J[ok], viol[ok] = (
            Xn[better], en[better], den[better], fn[better], gn[better], Jn[better], vn[better])
        lam[ok] /= 3.0
        lam[idx[~better]] *= 4.0
        inner[idx] += 1
        stalled = (better & ((gain <= 1e-12 * (1 + f[idx])) | (moved <= 1e-11))) | (
            lam[idx] > 1e6)
        # outer update of the multipliers where the inner iteration has settled (or every 8
        # inner steps); a start is finished when its multipliers no longer move
        upd = idx[stalled | (inner[idx] >= 8)]
        if upd.size:
            new = np.maximum(0.0, lam_c[upd] - mu * g[upd])
            change = np.max(np.abs(new - lam_c[upd]), axis=1, initial=0.0)
            settled = (change <= 1e-9 * (1 + np.max(new, axis=1, initial=0.0))) & (
                viol[upd] <= FEASIBILITY_TOLERANCE) & np.isin(upd, idx[stalled])
            live[upd[settled]] = False
            moving = upd[~settled]
            lam_c[moving] = new[~settled]
            inner[moving] = 0
            lam[moving] = 1e-3
            if moving.size:
                e[moving], de[moving], f[moving], g[moving], J[moving], viol[moving] = merit(
                    X[moving], lam_c[moving])
                nfev += moving.size
    return X, J + PENALTY * viol, nfev


def _group(X: np.ndarray, merit: np.ndarray, span: float) -> list[tuple[np.ndarray, int]]:
    """Representatives (lowest merit) of points within ``1e-3 span`` of each other, with their
    group sizes."""
    reps: list[list] = []
    for i in np.argsort(merit, kind="stable"):
        for rep in reps:
            if np.max(np.abs(X[i] - rep[0])) <= 1e-3 * span:
                rep[1] += 1
                break
        else:
            reps.append([X[i], 1])
    return [(x, c) for x, c in reps]


def _local_gradient(counted: _Counted, x0: np.ndarray) -> np.ndarray:
    p = counted.problem
    m = p.plan.cons.size

    def fun(x):
        ev = counted.at(x)
        return ev.cost, ev.grad

    cons = []
    if m:
        cons = [{"type": "ineq", "fun": lambda x: counted.at(x).g,
                 "jac": lambda x: counted.at(x).dg}]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(fun, x0, jac=True, method="SLSQP", bounds=list(zip(p.lower, p.upper,
                                                                            strict=True)),
                       constraints=cons,
                       options={"maxiter": p.settings.max_iterations, "ftol": 1e-14})
    return np.clip(res.x, p.lower, p.upper)


def _local_nelder_mead(counted: _Counted, x0: np.ndarray) -> np.ndarray:
    p = counted.problem
    lo, hi = p.lower, p.upper
    span = np.where(hi > lo, hi - lo, 1.0)

    def penalised(x):
        ev = counted.at(x, jac=False)
        return ev.cost + PENALTY * float(np.sum(np.maximum(0.0, -ev.g)))

    # initial simplex: 10% of the box along each axis, pointing inwards
    simplex = [x0]
    for i in range(p.n):
        step = 0.1 * span[i] * (1 if x0[i] - lo[i] <= hi[i] - x0[i] else -1)
        v = x0.copy()
        v[i] = np.clip(v[i] + step, lo[i], hi[i])
        simplex.append(v)
    maxfev = p.settings.max_evaluations or 1000 * p.n
    res = minimize(penalised, x0, method="Nelder-Mead", bounds=list(zip(lo, hi, strict=True)),
                   options={"initial_simplex": np.array(simplex), "maxfev": maxfev,
                            "xatol": 1e-10, "fatol": 1e-15})
    return np.clip(res.x, lo, hi)


def _distinct(problem: Problem, finals: list[Evaluation], counts: list[int]) -> list[Optimum]:
    """Group local answers that are the same optimum (activations within 1e-4 of the box size,
    or the same pose: tips within 1e-6 L and costs equal to 1e-9 relative)."""
    span = float(np.max(problem.upper - problem.lower)) or 1.0
    L = problem.arm.length
    order = sorted(range(len(finals)), key=lambda i: (not finals[i].feasible, finals[i].cost
                                                       if finals[i].feasible
                                                       else finals[i].violation))
    groups: list[list] = []
    for i in order:
        ev = finals[i]
        for grp in groups:
            ref = grp[0]
            if ev.feasible != ref.feasible:
                continue
            same_x = np.max(np.abs(ev.gamma - ref.gamma)) <= 1e-4 * span
            same_pose = (np.linalg.norm(ev.endpoint - ref.endpoint) <= 1e-6 * L
                         and abs(ev.cost - ref.cost) <= 1e-9 * max(1.0, abs(ref.cost)))
            if same_x or (same_pose and len(problem.plan.terms) == 1 and
                          problem.plan.terms[0].kind == "endpoint" and ref.cost > 1e-12):
                grp[1] += counts[i]
                break
        else:
            groups.append([ev, counts[i]])
    return [Optimum(gamma=ev.gamma.copy(), cost=ev.cost, feasible=ev.feasible,
                    violation=ev.violation, endpoint=ev.endpoint.copy(), count=c)
            for ev, c in groups]


def constraint_report(problem: Problem, gamma: np.ndarray) -> dict:
    """Constraint values at ``gamma``, from the forward model (independent of the solver grid).

    ``clearance`` is a certified lower bound on ``min_Z phi(r(Z)) - R0`` over every obstacle
    (the better of the solver-grid and a 2001-point certificate), ``clearance_sampled`` the
    smallest sampled value on the dense grid.
    """
    arm, c = problem.arm, problem.constraints
    L = arm.length
    gamma = np.asarray(gamma, dtype=float)
    Zu = problem.plan.Zu
    out: dict = {}
    u = intrinsic_strains(arm, gamma, Zu, check=False).u_hat
    out["u_hat_max"] = float(np.max(np.linalg.norm(u, axis=-1)))
    out["u_max"] = c.u_max
    Zz = problem.plan.Zz  # zeta_hat(Z) on the extension-constraint grid (docs/taper.md)
    out.update(extension_report(arm, intrinsic_strains(arm, gamma, Zz, check=False).zeta_hat,
                                Zz))
    out["zeta_min"] = problem.plan.cons.zeta_min
    out["zeta_max"] = c.zeta_max
    out["gamma_min"] = list(c.gamma_min)
    out["gamma_max"] = list(c.gamma_max)
    tip = intrinsic_shape(arm, gamma, np.array([L]), check=False, strains=False)
    if c.direction is not None:
        d3 = tip.D[-1, :, 2]
        out["direction_angle"] = float(np.arccos(np.clip(d3 @ np.asarray(c.direction), -1, 1)))
        out["direction_tolerance"] = c.direction_tolerance
    if problem.obstacles:
        Zd = np.linspace(0, L, CHECK_SAMPLES)
        dense = intrinsic_shape(arm, gamma, Zd, check=False, strains=False)
        sampled, cert_dense = body_clearance(problem.obstacles, dense.r, dense.zeta_hat,
                                             arm.outer_radius, L / (CHECK_SAMPLES - 1))
        nc = problem.settings.clearance_samples
        Zc = np.linspace(0, L, nc)
        coarse = intrinsic_shape(arm, gamma, Zc, check=False, strains=False)
        _, cert_coarse = body_clearance(problem.obstacles, coarse.r, coarse.zeta_hat,
                                        arm.outer_radius, L / (nc - 1))
        out["clearance"] = float(max(cert_dense, cert_coarse))
        out["clearance_sampled"] = float(sampled)
    return out


def solve(
    target: Scenario | Problem,
    *,
    method: str | None = None,
    starts: int | None = None,
    seed: int | None = None,
    x0=None,
) -> SolveResult:
    """Minimise the scenario's objective subject to its constraints.

    ``method``, ``starts`` and ``seed`` default to the scenario's ``[solver]`` table. ``x0``
    ``(n,)`` is used as the first start (a warm start; ``starts=1`` makes it the only one).
    """
    t0 = time.perf_counter()
    problem = target if isinstance(target, Problem) else Problem.from_scenario(target)
    s = problem.settings
    method = method or s.method
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    starts = s.starts if starts is None else int(starts)
    seed = s.seed if seed is None else int(seed)
    if starts < 1:
        raise ValueError(f"starts must be >= 1, got {starts}")
    counted = _Counted(problem)
    x_starts = starting_points(problem, starts, seed, x0=x0)
    pre_fev = 0
    if method == "gradient" and s.presolve_iterations > 0 and len(x_starts) > 1:
        X, merit, pre_fev = _batched_descent(problem, x_starts, s.presolve_iterations)
        span = float(np.max(problem.upper - problem.lower)) or 1.0
        groups = _group(X, merit, span)
    else:
        groups = [(x, 1) for x in x_starts]
    local = _local_gradient if method == "gradient" else _local_nelder_mead
    exact = (1e-3 * s.tolerance * problem.arm.length) ** 2  # J of an exact hit
    finals, counts = [], []
    unpolished = 0
    for x, c in groups:
        if (method == "gradient" and not s.polish_all and finals
                and any(f.feasible and f.cost <= exact for f in finals)):
            unpolished += c  # the goal is hit exactly: no other optimum can do better
            continue
        finals.append(problem.evaluate(local(counted, x), jac=False))
        counts.append(c)
    optima = _distinct(problem, finals, counts)
    best = optima[0]
    # several activations can hit a goal exactly (J at rounding level): report the one with
    # the least activation |Gamma| among them; the others stay in `optima`
    if best.feasible and best.cost <= exact:
        hits = [o for o in optima if o.feasible and o.cost <= exact]
        best = min(hits, key=lambda o: float(np.linalg.norm(o.gamma)))
    ev = problem.evaluate(best.gamma, jac=False)
    tip = intrinsic_shape(problem.arm, best.gamma, np.array([problem.arm.length]), check=False,
                          strains=False)
    report = constraint_report(problem, best.gamma)
    feasible = bool(ev.feasible and report.get("clearance", 0.0) >= -FEASIBILITY_TOLERANCE)
    reached = bool(feasible and problem.reached(ev.deviations))
    n_ok = sum(c for f, c in zip(finals, counts, strict=True) if f.feasible)
    if not feasible:
        message = (f"no feasible activation found from {starts} starts; returning the least "
                   f"violating one (violation {ev.violation:.3g})")
    elif reached:
        message = "goal reached"
    else:
        message = (f"goal not reachable within the constraints: best feasible deviation "
                   f"{ev.deviations[0]:.6g} ({ev.deviations[0] / problem.arm.length:.4g} L)")
    Zz = problem.plan.Zz
    zeta = tuple(intrinsic_strains(problem.arm, best.gamma, Zz, check=False).zeta_hat.tolist())
    return SolveResult(
        gamma=best.gamma.copy(), cost=ev.cost, endpoint=tip.r[-1].copy(), feasible=feasible,
        reached=reached, zeta_hat=zeta, zeta_hat_at=tuple(Zz.tolist()),
        contraction_ratio=contraction_ratio(problem.arm, best.gamma),
        time_s=time.perf_counter() - t0,
        nfev=counted.nfev + pre_fev, njev=counted.njev + pre_fev, method=method, starts=starts,
        seed=seed,
        deviations=ev.deviations, constraints=report, optima=tuple(optima), message=message,
        local_success=n_ok, unpolished=unpolished, problem=problem,
    )


__all__ = ["METHODS", "Optimum", "SolveResult", "constraint_report", "extension_report", "solve",
           "starting_points"]
