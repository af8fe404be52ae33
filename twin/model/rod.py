"""An arm under loads as a rod: its fields of ``Z`` for the loaded statics, its weight and its
gravity number (docs/physics.md Sec. 8).

:func:`rod_fields` hands the statics (:mod:`twin.model.statics`) what the arm and an activation
make of each reference coordinate: the intrinsic strains (:mod:`twin.model.strains`), the section
stiffnesses and the weight per unit reference length ``rho A(Z)`` (:mod:`twin.model.section`).
Every caller that needs the loaded arm (the load-aware planner, the twin's reference, loaded
reachability clouds) goes through it.
"""

from __future__ import annotations

import numpy as np

from twin.model.activation import check_activation, fourier_coefficients
from twin.model.section import section
from twin.model.statics import Perturbation, RodFields, StaticsResult, solve_statics
from twin.model.strains import (
    check_physical,
    strain_field,
    u_hat,
    unit_coefficients,
    zeta_hat,
    zeta_hat_slope,
)
from twin.spec.arm import Arm
from twin.spec.loads import Loads, density_of, net_density


def weight_per_length(arm: Arm, loads: Loads, Z=0.0):
    """``rho A(Z)``: mass per unit reference length (it does not change with stretch)."""
    return density_of(arm, loads) * section(arm, Z).area


def rod_fields(arm: Arm, gamma, loads: Loads, *, check: bool = True) -> RodFields:
    """:class:`~twin.model.statics.RodFields` of the arm at activation ``gamma (n_gamma,)``
    under ``loads`` (their density, less a surrounding fluid's, sets the weight: buoyancy).
    ``check``: reject ``zeta_hat <= 0``
    anywhere along the arm (:class:`~twin.model.strains.NonPhysicalActivation`)."""
    g = check_activation(arm, gamma)
    field = strain_field(arm)
    coef = fourier_coefficients(arm, g)
    rho = net_density(arm, loads)
    if check:
        Zc = np.union1d(np.linspace(0.0, arm.length, 65), arm.knots) if not field.uniform \
            else np.zeros(1)
        check_physical(zeta_hat(field, coef, Zc))
    if field.uniform:  # constant section: no per-Z section integrals
        K = section(arm).K
        mu = rho * section(arm).area
        return RodFields(
            length=arm.length,
            zeta_hat=lambda Z: zeta_hat(field, coef, Z),
            u_hat=lambda Z: u_hat(field, coef, np.asarray(Z)),
            stiffness=lambda Z: np.broadcast_to(K, (len(Z), 4)),
            weight=lambda Z: np.full(np.shape(Z), mu),
        )
    return RodFields(
        length=arm.length,
        zeta_hat=lambda Z: zeta_hat(field, coef, Z),
        u_hat=lambda Z: u_hat(field, coef, np.asarray(Z)),
        stiffness=lambda Z: section(arm, np.asarray(Z)).K,
        weight=lambda Z: rho * section(arm, np.asarray(Z)).area,
    )


def activation_perturbations(arm: Arm) -> list[Perturbation]:
    """``d zeta_hat / d gamma_j`` and ``d u_hat / d gamma_j`` as fields of ``Z``, one
    :class:`~twin.model.statics.Perturbation` per activation, for
    :func:`~twin.model.statics.statics_sensitivity`: the strains are affine in ``Gamma``, so each
    is the strains of the unit activation ``j`` less those of none: exact, and free of
    ``Z``-independent offsets (``u_hat`` is linear, ``zeta_hat - 1`` too)."""
    field = strain_field(arm)
    F = unit_coefficients(arm)  # (n, M, 3)

    def dzeta_field(Fj):
        def f(Z):
            Zf = np.atleast_1d(np.asarray(Z, dtype=float))
            return zeta_hat_slope(field, Fj, Zf).reshape(np.shape(Z))
        return f

    def du_field(Fj):
        def f(Z):
            return u_hat(field, Fj, np.atleast_1d(np.asarray(Z, dtype=float)))
        return f

    return [Perturbation(zeta_hat=dzeta_field(F[j]), u_hat=du_field(F[j]))
            for j in range(len(F))]


def gravity_number(arm: Arm, loads: Loads) -> float:
    """``G = rho |g| A L^3 / (E I)`` with the section at the clamp (``A(0)``, ``K1(0)``): how
    strongly the arm's own weight bends it (docs/physics.md Sec. 8; Greenhill's upright column
    buckles at ``G = 7.84``). For a tapered arm it is the number of the uniform arm with the
    clamp's section. In a fluid ``rho`` is the net density ``rho - fluid_density``
    (buoyancy), so a neutrally buoyant arm has ``G = 0``."""
    sec = section(arm)
    mu = net_density(arm, loads) * sec.area
    return mu * float(np.linalg.norm(loads.gravity)) * arm.length**3 / float(sec.K[1])


def loads_for_gravity_number(arm: Arm, G: float, direction=(0.0, -1.0, 0.0), **kw) -> Loads:
    """:class:`~twin.spec.loads.Loads` with ``|g| = 1`` along ``direction`` and the density that
    makes :func:`gravity_number` equal ``G``; ``kw`` are further loads (``tip_mass``, ...)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    sec = section(arm)
    rho = G * float(sec.K[1]) / (sec.area * arm.length**3)
    return Loads(density=rho, gravity=tuple(d), **kw)


def equilibrium(arm: Arm, gamma, loads: Loads, *, n_steps: int = 400, load_steps: int = 4,
                **kw) -> StaticsResult:
    """The arm's loaded equilibrium at ``gamma`` (:func:`~twin.model.statics.solve_statics`
    with :func:`rod_fields`; ``kw`` are further options of the solver, e.g.
    ``seek_stable=False``). Its stability is part of the result (``stable``,
    ``unstable_modes``, ``left_unstable_branch``, ``note``; docs/physics.md Sec. 8.5): past a
    buckling load it is the stable buckled neighbour, or flagged unstable."""
    return solve_statics(rod_fields(arm, gamma, loads), loads, inextensible=arm.inextensible,
                         n_steps=n_steps, load_steps=load_steps, **kw)


__all__ = ["activation_perturbations", "equilibrium", "gravity_number",
           "loads_for_gravity_number", "rod_fields", "weight_per_length"]
