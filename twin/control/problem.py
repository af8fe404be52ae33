"""A scenario compiled for the solvers: one call gives ``J``, ``grad J``, ``g`` and ``dg``.

Every quantity the objective and the constraints need is read off one shape evaluation on a
single sorted grid ``Zs`` (the tip ``Z = L``, the configuration points ``Z_i`` and, with
obstacles, ``clearance_samples`` uniform points). Values and exact derivatives come from the
model's evaluators (:mod:`twin.model.helix` for one helix rate, :mod:`twin.model.magnus`
otherwise, the same code as :func:`twin.model.kinematics.shape_jacobian`); the curvature and
extension constraints are affine/quadratic in ``Gamma`` and use the strains' derivative fields
(:func:`twin.model.strains.strain_derivatives`) directly.

Magnus arms (rings with different helix rates) are integrated with one fixed step for the
whole problem, ``h = 0.15 / rate`` with ``rate = zeta_max * min(u_max, rate bound of the
activation box) + max |k|``, so that the cost is a smooth function of ``Gamma`` (no step-count
jumps) and, for activations that satisfy the curvature bound, accurate to better than 1e-9 L
(2e-12 L measured on Fig. 3(c) against a 0.002 step; the
sixth-order error grows gracefully outside it). Reported answers are re-evaluated with the
forward model's own step.

The extension constraints hold on a grid ``Zz`` of ``Z``: ``Z = 0`` alone on a uniform arm
(``zeta_hat`` is constant), the curvature points plus the clearance points with obstacles on a
tapered one (docs/taper.md Sec. 7); ``dzeta_hat`` is ``(n, nz)`` either way.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from twin.control.constraints import (
    FEASIBILITY_TOLERANCE,
    CompiledConstraints,
    compile_constraints,
    constraint_values,
    violation,
)
from twin.control.objectives import (
    CompiledTerm,
    compile_objective,
    objective_residuals,
    objective_value,
    term_errors,
)
from twin.lie import cross
from twin.model.activation import fourier_coefficients, model_input
from twin.model.helix import helix
from twin.model.magnus import STEP_ROTATION, magnus
from twin.model.strains import (
    box_rotation_rate_bound,
    gamma_constants,
    strain_derivatives,
    strain_field,
    unit_coefficients,
)
from twin.spec.arm import Arm
from twin.spec.scenario import (
    ZETA_FLOOR,
    Constraints,
    Objective,
    Scenario,
    SolverSettings,
)


@dataclass(frozen=True, eq=False)
class Kinematics:
    """Shape data of a batch ``(B,)`` of activations on the problem grid ``Zs (nZ,)``."""

    gamma: np.ndarray  # (B, n)
    r: np.ndarray  # (B, nZ, 3)
    d3: np.ndarray  # (B, nZ, 3)
    zeta_hat: np.ndarray  # (B, nz) on the plan's zeta grid ``Zz``
    u_hat: np.ndarray  # (B, nu, 3) on the curvature grid
    dzeta_hat: np.ndarray  # (n, nz)
    dr: np.ndarray | None = None  # (B, nZ, 3, n)
    dtheta: np.ndarray | None = None  # (B, nZ, 3, n) spatial rotation sensitivities

    @property
    def n(self) -> int:
        return self.gamma.shape[-1]

    def dd3_at(self, i: int) -> np.ndarray:
        """``d d3(Zs[i]) / dGamma (B, 3, n) = dtheta x d3``."""
        return np.cross(self.dtheta[:, i], self.d3[:, i, :, None], axis=-2)


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Everything the solvers and the verdicts need at one ``Gamma``."""

    gamma: np.ndarray  # (n,)
    cost: float  # J
    grad: np.ndarray | None  # (n,)
    g: np.ndarray  # (m,) constraints, >= 0 when satisfied
    dg: np.ndarray | None  # (m, n)
    deviations: tuple[float, ...]  # per objective term (distance, RMS distance, or angle)
    violation: float  # worst violation over bounds and constraints
    endpoint: np.ndarray  # (3,) r(L)
    zeta_hat: np.ndarray  # (nz,) on the plan's zeta grid ``Zz``

    @property
    def feasible(self) -> bool:
        return self.violation <= FEASIBILITY_TOLERANCE


@dataclass(frozen=True)
class _Plan:
    Zs: np.ndarray  # (nZ,)
    tip_index: int
    terms: tuple[CompiledTerm, ...]
    cons: CompiledConstraints
    Zu: np.ndarray  # (nu,) curvature grid
    du: np.ndarray  # (nu, 3, n)
    Zz: np.ndarray  # (nz,) the extension-constraint grid
    dzeta: np.ndarray  # (n, nz): d zeta_hat(Zz) / dGamma
    max_step: float | None  # fixed Magnus step (None for the closed form)
    closed: bool
    directions: np.ndarray | None = None  # (n, M, 3) unit coefficients (Magnus Jacobians)


@dataclass(frozen=True, eq=False)
class Problem:
    """An inverse problem: minimise ``J(Gamma)`` over the bounds subject to ``g(Gamma) >= 0``."""

    arm: Arm
    objective: Objective
    constraints: Constraints
    obstacles: tuple = ()
    settings: SolverSettings = field(default_factory=SolverSettings)
    name: str = "problem"

    def __post_init__(self):
        n = self.arm.n_gamma
        for key in ("gamma_min", "gamma_max"):
            v = getattr(self.constraints, key)
            if len(v) != n:
                raise ValueError(f"constraints.{key} must have {n} entries (one per sector of "
                                 f"arm {self.arm.name!r}), got {len(v)}")

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Problem:
        return cls(arm=scenario.arm, objective=scenario.objective,
                   constraints=scenario.constraints, obstacles=tuple(scenario.obstacles),
                   settings=scenario.solver, name=scenario.name)

    def with_objective(self, objective: Objective) -> Problem:
        """The same arm, constraints and obstacles with another objective (path sub-problems)."""
        return dataclasses.replace(self, objective=objective)

    @property
    def n(self) -> int:
        return self.arm.n_gamma

    @property
    def lower(self) -> np.ndarray:
        return self.plan.cons.lower

    @property
    def upper(self) -> np.ndarray:
        return self.plan.cons.upper

    @cached_property
    def plan(self) -> _Plan:
        arm, L = self.arm, self.arm.length
        field = strain_field(arm)
        parts = [np.array([L])]
        for term in self.objective.terms:
            parts.append(np.asarray(getattr(term, "at", ()), dtype=float))
        nc = self.settings.clearance_samples
        clearance_Z = np.linspace(0.0, L, nc)
        if self.obstacles:
            parts.append(clearance_Z)
        Zs = np.unique(np.concatenate(parts))

        def grid_index(Z):
            return np.searchsorted(Zs, np.asarray(Z, dtype=float))

        Zu = np.linspace(0.0, L, self.constraints.u_max_at)
        du = strain_derivatives(field, Zu)[1]  # (nu, 3, n)
        if field.uniform:  # zeta_hat is constant along the arm: one row per constraint
            Zz = np.zeros(1)
        else:  # zeta_hat(Z) is affine in Gamma at every Z: constrain it on a grid
            Zz = np.unique(np.concatenate([Zu, clearance_Z] if self.obstacles else [Zu]))
        dzeta = strain_derivatives(field, Zz)[0]  # (n, nz)
        tip = int(grid_index([L])[0])
        terms = compile_objective(self.objective, grid_index, L)
        cons = compile_constraints(
            self.constraints, arm=arm, du=du, Zu=Zu, zeta_floor=ZETA_FLOOR,
            obstacles=self.obstacles, tip_index=tip,
            clearance_index=grid_index(clearance_Z) if self.obstacles else np.zeros(0, int),
            spacing=L / (nc - 1), n_zeta=len(Zz))
        closed = bool(field.single_rate)
        max_step = None if closed else STEP_ROTATION / box_rotation_rate_bound(
            field, cons.lower, cons.upper, self.constraints.u_max)
        return _Plan(Zs=Zs, tip_index=tip, terms=terms, cons=cons, Zu=Zu, du=du, Zz=Zz,
                     dzeta=dzeta, max_step=max_step, closed=closed,
                     directions=None if closed else np.ascontiguousarray(unit_coefficients(arm)))

    # ------------------------------------------------------------------------------------------

    def kinematics(self, gamma: np.ndarray, *, jac: bool) -> Kinematics:
        """Shape data for ``gamma (B, n)``; with ``jac`` also its derivatives."""
        p = self.plan
        gamma = np.asarray(gamma, dtype=float)
        x = model_input(self.arm, gamma)  # the strains are affine in it (gains in F)
        if p.closed:
            r, d3, _, dr, dth = helix(gamma_constants(self.arm), x, p.Zs, jac=jac,
                                      frames=False)
        else:  # values and derivatives of one and the same discrete Magnus map
            r, D, dth, eta_v = magnus(strain_field(self.arm),
                                      fourier_coefficients(self.arm, gamma), p.Zs,
                                      max_step=p.max_step,
                                      directions=p.directions if jac else None)
            d3 = D[..., :, 2]
            # dr = eta_v + eta_w x r, the components on axis -2: the same products as
            # cross(..., axis=-2) on swapped views, without its moveaxis/stack round trip
            dr = None if eta_v is None else eta_v + cross(
                np.swapaxes(dth, -1, -2), r[..., None, :]).swapaxes(-1, -2)
        return Kinematics(gamma=gamma, r=r, d3=d3, zeta_hat=1.0 + x @ p.dzeta,
                          u_hat=np.einsum("jcn,bn->bjc", p.du, x), dzeta_hat=p.dzeta,
                          dr=dr, dtheta=dth)

    def pose_kinematics(self, centerline: np.ndarray, tip_frame: np.ndarray) -> Kinematics:
        """The :class:`Kinematics` of a pose given by its centerline ``(N+1, 3)`` at uniform
        ``Z`` from 0 to ``L`` and its tip frame ``(3, 3)`` (a settled twin, a loaded
        equilibrium): positions interpolated linearly at the plan's grid, ``d3`` at the tip
        only. The objective's residuals and term errors of any pose are then read as for the
        model (:mod:`twin.control.objectives`)."""
        p = self.plan
        Zc = np.linspace(0.0, self.arm.length, len(centerline))
        r = np.stack([np.interp(p.Zs, Zc, centerline[:, i]) for i in range(3)], -1)
        d3 = np.full_like(r, np.nan)
        d3[p.tip_index] = tip_frame[:, 2]
        n = self.n
        return Kinematics(gamma=np.full((1, n), np.nan), r=r[None], d3=d3[None],
                          zeta_hat=np.full((1, len(p.Zz)), np.nan),
                          u_hat=np.full((1, len(p.Zu), 3), np.nan), dzeta_hat=p.dzeta)

    def values(self, gamma: np.ndarray):
        """Batched values (no derivatives): ``J (B,)``, ``g (B, m)``, violation ``(B,)`` and
        term deviations (list of ``(B,)``) for ``gamma (B, n)``."""
        gamma = np.atleast_2d(np.asarray(gamma, dtype=float))
        kin = self.kinematics(gamma, jac=False)
        J, _, dev = objective_value(self.plan.terms, kin, grad=False)
        g, _ = constraint_values(self.plan.cons, kin, jac=False)
        return J, g, violation(self.plan.cons, gamma, g), dev

    def residuals(self, gamma: np.ndarray):
        """Least-squares pieces for a batch ``gamma (B, n)``: objective residuals ``e (B, q)``
        with ``|e|^2 = J`` and their Jacobian ``(B, q, n)``, constraints ``g (B, m)`` with their
        Jacobian ``(B, m, n)``, and the violation ``(B,)``. Every objective term is a sum of
        squares, so Gauss-Newton on ``e`` needs no second derivatives."""
        gamma = np.atleast_2d(np.asarray(gamma, dtype=float))
        kin = self.kinematics(gamma, jac=True)
        e, de = objective_residuals(self.plan.terms, kin)
        g, dg = constraint_values(self.plan.cons, kin, jac=True)
        return e, de, g, dg, violation(self.plan.cons, gamma, g)

    def evaluate(self, gamma, *, jac: bool = True) -> Evaluation:
        """``J``, ``grad J``, ``g``, ``dg/dGamma`` and verdict data at one ``gamma (n,)``."""
        gamma = np.asarray(gamma, dtype=float).reshape(1, self.n)
        kin = self.kinematics(gamma, jac=jac)
        J, dJ, dev = objective_value(self.plan.terms, kin, grad=jac)
        g, dg = constraint_values(self.plan.cons, kin, jac=jac)
        return Evaluation(
            gamma=gamma[0], cost=float(J[0]), grad=None if dJ is None else dJ[0], g=g[0],
            dg=None if dg is None else dg[0], deviations=tuple(float(d[0]) for d in dev),
            violation=float(violation(self.plan.cons, gamma, g)[0]),
            endpoint=kin.r[0, self.plan.tip_index].copy(), zeta_hat=kin.zeta_hat[0].copy())

    def goal_errors(self, gamma) -> list[dict]:
        """:func:`~twin.control.objectives.term_errors` of the intrinsic pose ``gamma (n,)``."""
        kin = self.kinematics(np.asarray(gamma, dtype=float).reshape(1, self.n), jac=False)
        return term_errors(self.plan.terms, kin, self.arm.length)

    def reached(self, deviations) -> bool:
        """Every term within tolerance: positions ``<= tolerance * L``, directions
        ``<= angle_tolerance``."""
        tol = self.settings.tolerance * self.arm.length
        for t, d in zip(self.plan.terms, deviations, strict=True):
            limit = self.settings.angle_tolerance if t.kind == "direction" else tol
            if not d <= limit:
                return False
        return True


__all__ = ["Evaluation", "Kinematics", "Problem"]
