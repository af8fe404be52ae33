"""Load-aware planning: activations that reach the goal under the arm's own weight and its loads.

The intrinsic solver (:mod:`twin.control.solver`) plans the *unloaded* shape; under gravity, a tip
mass or a tip force the arm settles elsewhere (docs/physics.md Sec. 8). Here the shape seen by the
objective and the obstacle constraints is the loaded equilibrium of the morphoelastic Kirchhoff
rod (:func:`twin.model.statics.solve_statics`) under the scenario's ``[loads]``:

* :func:`solve_loaded`: the same objective terms and constraints as :func:`twin.control.solver`
  (activation bounds; curvature bound on ``u_hat``, unchanged; extension; direction and obstacles
  on the *loaded* pose). It starts from the intrinsic solution and continues in the load factor
  ``lambda`` (all loads scaled together, ``0 -> 1`` in ``load_steps`` increments), so that it
  tracks the branch of the intrinsic answer; every step is an SLSQP solve warm-started from the
  previous one (activations and statics). Gradients are exact: the strains are affine in
  ``Gamma``, so ``d zeta_hat / d gamma_j`` and ``d u_hat / d gamma_j`` are fields of ``Z`` that do
  not depend on ``Gamma`` (the strain difference between unit activation ``j`` and none; on a
  tapered arm, docs/taper.md, both vary along ``Z``) and one
  :func:`~twin.model.statics.statics_sensitivity` call per evaluation gives ``dr/dGamma`` and the
  frame rotations at every node (no finite differences). On a tapered arm the extension
  constraints hold per ``Z`` on the plan's zeta grid ``Zz``, as in the intrinsic solver.
* :func:`twin.control.loaded_path.loaded_path`: a quasi-static path whose every waypoint is
  solved under load (warm started from the previous one).

(Correcting the plan on the settled twin itself needs the simulator and lives in a later stage,
:mod:`twin.loop.correct`.)

Objective and constraint values are read off the statics grid ``Z_k = k L / n_steps``; ``n_steps``
is chosen (at least ``min_steps``) so that the tip, the configuration points and the clearance
samples of the problem are nodes of that grid whenever possible, else linearly interpolated
(the derivatives are those of the interpolant, so values and gradients stay consistent).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from twin.control.constraints import FEASIBILITY_TOLERANCE, constraint_values, violation
from twin.control.objectives import objective_residuals, objective_value
from twin.control.problem import Kinematics, Problem
from twin.control.solver import SolveResult, extension_report, solve
from twin.model.activation import model_input
from twin.model.kinematics import contraction_ratio, intrinsic_shape
from twin.model.rod import activation_perturbations, rod_fields
from twin.model.statics import StaticsError, StaticsResult, solve_statics, statics_sensitivity
from twin.model.statics.sensitivity import perturbation_stages
from twin.model.strains import NonPhysicalActivation
from twin.spec.loads import Loads
from twin.spec.scenario import Scenario

#: Default least number of statics intervals (RKMK4, error O(h^4): ~1e-8 L at 100 for Fig. 2).
MIN_STEPS = 100
#: Cost assigned when no equilibrium exists at an activation (the solvers then back off).
FAILED_COST = 1e6


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LoadedResult:
    """The answer of :func:`solve_loaded` (fields as in :class:`~twin.control.solver.SolveResult`
    where they share a name; ``endpoint`` is the *loaded* tip)."""

    gamma: np.ndarray  # (n,)
    cost: float  # J on the loaded shape
    endpoint: np.ndarray  # (3,) loaded tip r(L)
    endpoint_intrinsic: np.ndarray  # (3,) intrinsic (unloaded) tip at gamma
    feasible: bool
    reached: bool
    zeta_hat: tuple[float, ...]  # at ``zeta_hat_at`` (the plan's zeta grid ``Zz``)
    time_s: float
    nfev: int  # loaded statics evaluations
    njev: int  # of which with sensitivities
    deviations: tuple[float, ...]
    constraints: dict
    message: str
    shape: StaticsResult  # the loaded equilibrium at gamma (r, D, n, m, u, zeta on its grid)
    load_factors: tuple[float, ...]  # continuation steps taken (lambda values)
    intrinsic: SolveResult | None = None  # the intrinsic solve it started from
    problem: Problem | None = field(default=None, repr=False)
    method: str = "loaded-slsqp"
    starts: int = 1
    seed: int = 0
    zeta_hat_at: tuple[float, ...] = (0.0,)  # the Z of ``zeta_hat``
    contraction_ratio: float = 1.0  # L_Gamma / L

    @property
    def deviation(self) -> float:
        return self.deviations[0]

    @property
    def optima(self) -> tuple:
        """The intrinsic solve's distinct optima (the loaded solve is one local solve)."""
        return self.intrinsic.optima if self.intrinsic is not None else ()

    def to_dict(self) -> dict:
        L = self.problem.arm.length if self.problem is not None else float("nan")
        return {
            "gamma": self.gamma.tolist(), "cost": self.cost, "endpoint": self.endpoint.tolist(),
            "endpoint_intrinsic": self.endpoint_intrinsic.tolist(), "feasible": self.feasible,
            "reached": self.reached,
            **extension_report(self.problem.arm, self.zeta_hat, self.zeta_hat_at,
                               self.contraction_ratio),
            "deviation": self.deviation, "deviation_over_L": self.deviation / L,
            "deviations": list(self.deviations), "time_s": self.time_s, "nfev": self.nfev,
            "njev": self.njev, "method": self.method, "starts": self.starts, "seed": self.seed,
            "constraints": self.constraints, "load_factors": list(self.load_factors),
            "stable": self.shape.stable, "statics_steps": self.shape.n_steps,
            "message": self.message, "loaded": True,
        }


@dataclass(frozen=True, eq=False)
class LoadedEvaluation:
    gamma: np.ndarray
    cost: float
    grad: np.ndarray | None
    g: np.ndarray
    dg: np.ndarray | None
    e: np.ndarray  # objective residuals (|e|^2 = J)
    de: np.ndarray | None  # (q, n)
    deviations: tuple[float, ...]
    violation: float
    statics: StaticsResult | None  # None when no equilibrium was found

    @property
    def feasible(self) -> bool:
        return self.violation <= FEASIBILITY_TOLERANCE


# --------------------------------------------------------------------------------------------
# the loaded problem
# --------------------------------------------------------------------------------------------


def _grid_steps(Zs: np.ndarray, L: float, min_steps: int) -> int:
    """Smallest ``n >= min_steps`` (up to ``8 min_steps``) with every ``Zs`` on ``k L / n``."""
    x = np.asarray(Zs, dtype=float) / L
    for n in range(min_steps, 8 * min_steps + 1):
        if np.all(np.abs(x * n - np.round(x * n)) <= 1e-9 * n):
            return n
    return min_steps


class LoadedProblem:
    """A :class:`~twin.control.problem.Problem` whose shape is the loaded equilibrium.

    ``loads`` (:class:`~twin.spec.loads.Loads`: their density sets the weight,
    :func:`twin.model.rod.rod_fields`); ``load_factor`` scales every load. Evaluations are
    warm-started from the last equilibrium found at the same load factor.
    """

    def __init__(self, problem: Problem, loads: Loads, *, min_steps: int = MIN_STEPS,
                 check_stability: bool = False):
        self.problem = problem
        self.arm = problem.arm
        self.loads = loads
        self.check_stability = check_stability
        p = problem.plan
        L = self.arm.length
        self.n_steps = _grid_steps(p.Zs, L, min_steps)
        x = p.Zs / L * self.n_steps
        i0 = np.clip(np.floor(x + 1e-9).astype(int), 0, self.n_steps - 1)
        self._i0, self._w = i0, np.clip(x - i0, 0.0, 1.0)  # r(Zs) = (1-w) r[i0] + w r[i0+1]
        self.perturbations = activation_perturbations(self.arm)
        self.warm_starts: dict[float, StaticsResult] = {}
        self._perturbation_stages: dict[float, tuple] = {}
        self.nfev = 0
        self.njev = 0

    @property
    def n(self) -> int:
        return self.problem.n

    @property
    def lower(self) -> np.ndarray:
        return self.problem.lower

    @property
    def upper(self) -> np.ndarray:
        return self.problem.upper

    def statics(self, gamma, load_factor: float = 1.0, *, warm: StaticsResult | None = None,
                check_stability: bool | None = None) -> StaticsResult:
        """The loaded equilibrium at ``gamma``; raises :class:`StaticsError` if none is found."""
        lam = float(load_factor)
        fields = rod_fields(self.arm, np.asarray(gamma, dtype=float), self.loads, check=False)
        warm = warm if warm is not None else self.warm_starts.get(lam)
        stab = self.check_stability if check_stability is None else check_stability
        st = solve_statics(fields, self.loads.scaled(lam), inextensible=self.arm.inextensible,
                           n_steps=self.n_steps, load_steps=4, warm_start=warm,
                           check_stability=stab)
        self.warm_starts[lam] = st
        return st

    def _kinematics(self, gamma: np.ndarray, st: StaticsResult, sens) -> Kinematics:
        p = self.problem.plan
        i0, w = self._i0, self._w[:, None]
        r = (1 - w) * st.r[i0] + w * st.r[i0 + 1]
        d3n = st.D[:, :, 2]
        d3 = (1 - w) * d3n[i0] + w * d3n[i0 + 1]
        dr = dth = None
        if sens is not None:
            R = np.moveaxis(sens.r, 0, -1)  # (n+1, 3, n)
            T = np.moveaxis(sens.rotation, 0, -1)
            wq = w[..., None]
            dr = (1 - wq) * R[i0] + wq * R[i0 + 1]
            dth = (1 - wq) * T[i0] + wq * T[i0 + 1]
        g2, x = gamma[None], model_input(self.arm, gamma)  # strains affine in x (gains in F)
        return Kinematics(gamma=g2, r=r[None], d3=d3[None], zeta_hat=1.0 + x[None] @ p.dzeta,
                          u_hat=(p.du @ x)[None], dzeta_hat=p.dzeta,
                          dr=None if dr is None else dr[None],
                          dtheta=None if dth is None else dth[None])

    def evaluate(self, gamma, load_factor: float = 1.0, *, jac: bool = True) -> LoadedEvaluation:
        """``J``, ``grad J``, residuals, ``g``, ``dg`` of the loaded shape at ``gamma (n,)``."""
        gamma = np.asarray(gamma, dtype=float).reshape(self.n)
        p = self.problem.plan
        self.nfev += 1
        try:
            st = self.statics(gamma, load_factor)
        except (StaticsError, NonPhysicalActivation):  # no equilibrium: back off
            q = sum(3 * len(t.index) for t in p.terms)
            return LoadedEvaluation(
                gamma=gamma, cost=FAILED_COST, grad=np.zeros(self.n) if jac else None,
                g=-np.ones(p.cons.size), dg=np.zeros((p.cons.size, self.n)) if jac else None,
                e=np.full(q, np.sqrt(FAILED_COST / max(q, 1))),
                de=np.zeros((q, self.n)) if jac else None,
                deviations=tuple(np.inf for _ in p.terms), violation=np.inf, statics=None)
        sens = None
        if jac:
            self.njev += 1
            fields = rod_fields(self.arm, gamma, self.loads, check=False)
            loads = self.loads.scaled(load_factor)
            # the perturbations on the grid do not depend on gamma: once per load factor
            key = float(load_factor)
            if key not in self._perturbation_stages:
                self._perturbation_stages[key] = perturbation_stages(
                    fields, loads, self.n_steps, self.perturbations)
            sens = statics_sensitivity(fields, loads, st, self.perturbations,
                                       stages=self._perturbation_stages[key])
        kin = self._kinematics(gamma, st, sens)
        J, dJ, dev = objective_value(p.terms, kin, grad=jac)
        g, dg = constraint_values(p.cons, kin, jac=jac)
        e, de = objective_residuals(p.terms, kin, jac=jac)
        e, de = e[0], None if de is None else de[0]
        return LoadedEvaluation(
            gamma=gamma, cost=float(J[0]), grad=None if dJ is None else dJ[0], g=g[0],
            dg=None if dg is None else dg[0], e=e, de=de,
            deviations=tuple(float(d[0]) for d in dev),
            violation=float(violation(p.cons, gamma[None], g)[0]), statics=st)

    def deviations(self, gamma, st: StaticsResult) -> tuple[float, ...]:
        """The objective terms' deviations of the equilibrium ``st`` at ``gamma`` (another
        branch than :meth:`evaluate`'s warm-started one, e.g. the stability-checked solve)."""
        gamma = np.asarray(gamma, dtype=float).reshape(self.n)
        kin = self._kinematics(gamma, st, None)
        _, _, dev = objective_value(self.problem.plan.terms, kin, grad=False)
        return tuple(float(d[0]) for d in dev)

    def residual_jacobian(self, gamma, load_factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Objective residuals ``e (q,)`` of the loaded shape and ``de/dGamma (q, n)``."""
        ev = self.evaluate(gamma, load_factor, jac=True)
        return ev.e, ev.de


def loaded_report(lp: LoadedProblem, gamma: np.ndarray, st: StaticsResult) -> dict:
    """Constraint values at ``gamma``: the intrinsic ones (``u_hat`` bound, ``zeta_hat``), the
    loaded curvature ``|u|`` and, with obstacles, the clearance of the loaded body: sampled at
    the statics nodes, and certified by subtracting ``max zeta h / 2`` (loaded speed ``zeta``,
    1-Lipschitz distances)."""
    prob, c = lp.problem, lp.problem.constraints
    x = model_input(prob.arm, gamma)  # the strains are affine in it (gains in F)
    u = lp.problem.plan.du @ x
    zeta = 1.0 + x @ prob.plan.dzeta  # (nz,) on the plan's zeta grid Zz
    out = {"u_hat_max": float(np.max(np.linalg.norm(u, axis=-1))), "u_max": c.u_max,
           **extension_report(prob.arm, zeta, prob.plan.Zz)}
    out.update({"zeta_min": prob.plan.cons.zeta_min, "zeta_max": c.zeta_max,
                "gamma_min": list(c.gamma_min), "gamma_max": list(c.gamma_max),
                "u_loaded_max": float(np.max(np.linalg.norm(st.u, axis=-1))),
                "stable": st.stable})
    if c.direction is not None:
        cosang = float(np.clip(st.D[-1, :, 2] @ np.asarray(c.direction), -1, 1))
        out["direction_angle"] = float(np.arccos(cosang))
        out["direction_tolerance"] = c.direction_tolerance
    if prob.obstacles:
        phis = [ob.signed_distance(st.r, gradient=False)[0] for ob in prob.obstacles]
        sampled = float(np.min(np.min(np.stack(phis), axis=0) - prob.arm.outer_radius))
        h = prob.arm.length / st.n_steps
        out["clearance_sampled"] = sampled
        out["clearance"] = sampled - float(np.max(np.abs(st.zeta))) * h / 2
    return out


# --------------------------------------------------------------------------------------------
# the loaded inverse solve
# --------------------------------------------------------------------------------------------


def _slsqp(lp: LoadedProblem, x0: np.ndarray, lam: float, *, maxiter: int, ftol: float):
    cache: dict = {}

    def at(x):
        x = np.asarray(x, dtype=float)
        if cache.get("x") is None or not np.array_equal(cache["x"], x):
            cache["x"], cache["ev"] = x.copy(), lp.evaluate(x, lam, jac=True)
        return cache["ev"]

    cons = []
    if lp.problem.plan.cons.size:
        cons = [{"type": "ineq", "fun": lambda x: at(x).g, "jac": lambda x: at(x).dg}]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(lambda x: (at(x).cost, at(x).grad), x0, jac=True, method="SLSQP",
                       bounds=list(zip(lp.lower, lp.upper, strict=True)), constraints=cons,
                       options={"maxiter": maxiter, "ftol": ftol})
    return np.clip(res.x, lp.lower, lp.upper)


def as_loaded(target, loads: Loads | None, min_steps: int = MIN_STEPS) -> LoadedProblem:
    """A :class:`LoadedProblem` from a scenario (its ``[loads]``), a :class:`Problem` with
    ``loads``, or a :class:`LoadedProblem` (returned as is)."""
    if isinstance(target, LoadedProblem):
        return target
    if isinstance(target, Scenario):
        loads = loads if loads is not None else target.loads
        problem = Problem.from_scenario(target)
    else:
        problem = target
        loads = loads if loads is not None else Loads()
    return LoadedProblem(problem, loads, min_steps=min_steps)


def solve_loaded(
    target: Scenario | Problem | LoadedProblem,
    *,
    loads: Loads | None = None,
    x0=None,
    intrinsic: SolveResult | None = None,
    load_steps: int = 3,
    continuation: bool = True,
    min_steps: int = MIN_STEPS,
    max_iterations: int | None = None,
) -> LoadedResult:
    """Minimise the scenario's objective on the *loaded* shape subject to its constraints.

    Args:
        target: a scenario (its ``[loads]``), a :class:`Problem` with ``loads``, or a
            :class:`LoadedProblem`.
        loads: the loads and the density (default: the scenario's ``[loads]``).
        x0: starting activation (default: the intrinsic solution, :func:`twin.control.solver`,
            or ``intrinsic.gamma``).
        intrinsic: an intrinsic solve to start from (saves solving it again).
        load_steps: continuation increments of the load factor from 0 to 1 (``continuation``);
            the intermediate solves are loose (a few SLSQP iterations), the last one tight.
        continuation: ``False`` solves at the full load from ``x0`` directly (e.g. a path
            waypoint next to the previous one).
        min_steps: least number of statics intervals.
        max_iterations: SLSQP iterations of the final solve (default: the scenario's
            ``[solver] max_iterations``).
    """
    t0 = time.perf_counter()
    lp = as_loaded(target, loads, min_steps)
    prob = lp.problem
    nfev0, njev0 = lp.nfev, lp.njev
    if x0 is None:
        if intrinsic is None:
            intrinsic = solve(prob)
        x = intrinsic.gamma.copy()
    else:
        x = np.clip(np.asarray(x0, dtype=float).reshape(prob.n), prob.lower, prob.upper)
    maxiter = max_iterations or prob.settings.max_iterations
    x_start = x.copy()

    def track(steps: int, inner: int) -> np.ndarray:
        y = x_start.copy()
        lams = list(np.linspace(0.0, 1.0, steps + 1)[1:]) if continuation else [1.0]
        for lam in lams[:-1]:  # track the branch: loose solves at the intermediate loads
            lp.statics(y, lam)
            y = _slsqp(lp, y, float(lam), maxiter=inner, ftol=1e-8)
        # at full load; the statics warm start comes from the last intermediate equilibrium
        if lams[:-1]:
            lp.warm_starts[1.0] = lp.warm_starts[float(lams[-2])]
        return _slsqp(lp, y, 1.0, maxiter=maxiter, ftol=1e-14), lams

    def merit(e):
        return (not e.feasible, e.cost if e.feasible else e.violation)

    x, lams = track(load_steps, 8)
    ev = lp.evaluate(x, 1.0, jac=False)
    if continuation and not (ev.feasible and prob.reached(ev.deviations)):
        # a harder branch: finer load increments, each solved fully; keep the better answer
        # (also against the start itself, evaluated under the full load)
        x2, lams2 = track(2 * load_steps, maxiter)
        for cand, lm in ((x2, lams2), (x_start, lams)):
            ev2 = lp.evaluate(cand, 1.0, jac=False)
            if merit(ev2) < merit(ev):
                x, ev, lams = cand, ev2, lm
        ev = lp.evaluate(x, 1.0, jac=False)
    st = ev.statics if ev.statics is not None else lp.statics(x, 1.0)
    if ev.statics is not None and lp.loads.any:
        # the answer's equilibrium with the stability test
        st = lp.statics(x, 1.0, warm=st, check_stability=True)
    report = loaded_report(lp, x, st)
    feasible = bool(ev.feasible and report.get("clearance", 0.0) >= -FEASIBILITY_TOLERANCE)
    # judged on the stability-checked equilibrium: the optimiser's warm-started statics may sit
    # on an unstable branch that meets the goal while the arm rests on another (issue 14)
    same = ev.statics is None or st is ev.statics or bool(
        np.max(np.abs(st.r - ev.statics.r)) <= 1e-9 * prob.arm.length)  # the same branch
    deviations = ev.deviations if same else lp.deviations(x, st)
    reached = bool(feasible and prob.reached(deviations))
    L = prob.arm.length
    if feasible and not reached and prob.reached(ev.deviations):
        message = (f"goal met only on an UNSTABLE equilibrium at the answer: the stable "
                   f"equilibrium there misses by {deviations[0]:.6g} ({deviations[0] / L:.4g} L)")
    elif not feasible:
        message = (f"no feasible activation found under load; returning the least violating one "
                   f"(violation {ev.violation:.3g})")
    elif reached:
        message = "goal reached under load"
    else:
        message = (f"goal not reachable under load within the constraints: best feasible "
                   f"deviation {deviations[0]:.6g} ({deviations[0] / L:.4g} L)")
    tip0 = intrinsic_shape(prob.arm, x, np.array([L]), check=False,
                           strains=False).r[-1]
    zeta = tuple((1.0 + x @ prob.plan.dzeta).tolist())
    return LoadedResult(
        gamma=x.copy(), cost=ev.cost, endpoint=st.r[-1].copy(), endpoint_intrinsic=tip0.copy(),
        feasible=feasible, reached=reached, zeta_hat=zeta, zeta_hat_at=tuple(prob.plan.Zz.tolist()),
        contraction_ratio=contraction_ratio(prob.arm, x),
        time_s=time.perf_counter() - t0, nfev=lp.nfev - nfev0, njev=lp.njev - njev0,
        deviations=deviations, constraints=report, message=message, shape=st,
        load_factors=tuple(float(v) for v in lams), intrinsic=intrinsic, problem=prob,
        seed=prob.settings.seed)


__all__ = ["FAILED_COST", "LoadedEvaluation", "LoadedProblem", "LoadedResult", "MIN_STEPS",
           "as_loaded", "loaded_report", "solve_loaded"]
