"""Exact tangent of the discrete equilibrium along perturbations of the strains and the loads
(docs/physics.md Sec. 8): the linearised multiple-shooting system with the exact derivatives
of the RKMK4 map (compiled, forward mode) as right-hand sides. tests/reference.py keeps the
complex-step numpy version (``statics_sensitivity_numpy``) they are tested against."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from twin.model.kernels import statics_tangents
from twin.model.statics.grid import (
    FieldFn,
    RodFields,
    build_grid,
    eval_field,
    fine_abscissae,
    stage_index,
    vec3,
    weight_integral,
)
from twin.model.statics.solve import StaticsResult, condense
from twin.spec.loads import Loads


@dataclass(frozen=True)
class Perturbation:
    """A direction in which to differentiate the solution (see :func:`statics_sensitivity`).

    Each entry is the derivative of the corresponding input along the direction, e.g. for an
    activation ``gamma_j`` the fields ``d zeta_hat / d gamma_j`` and ``d u_hat / d gamma_j``.
    ``None`` means "does not change".
    """

    zeta_hat: FieldFn | None = None
    u_hat: FieldFn | None = None
    gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_moment: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "gravity", vec3(self.gravity, "Perturbation.gravity"))
        object.__setattr__(self, "tip_force", vec3(self.tip_force, "Perturbation.tip_force"))
        object.__setattr__(self, "tip_moment", vec3(self.tip_moment, "Perturbation.tip_moment"))


@dataclass(frozen=True)
class Sensitivity:
    """Tangent of a :class:`StaticsResult` along ``p`` perturbations (leading axis ``p``).

    Attributes:
        r: ``(p, n+1, 3)`` derivative of the centerline.
        rotation: ``(p, n+1, 3)`` world-frame infinitesimal rotation of the frames:
            ``dD = [rotation]_x D``.
        n: ``(p, n+1, 3)`` derivative of the internal force.
        m: ``(p, n+1, 3)`` derivative of the internal moment.
        base_force: ``(p, 3)``; base_moment: ``(p, 3)``.
    """

    r: np.ndarray
    rotation: np.ndarray
    n: np.ndarray
    m: np.ndarray
    base_force: np.ndarray
    base_moment: np.ndarray


def perturbation_stages(fields: RodFields, loads: Loads, n_steps: int,
                        perturbations: Sequence[Perturbation]):
    """The perturbations on the grid, ``(dstage (p, n, 3, 11), dn_nodes (p, n+1, 3),
    dm_tip (3, p))``: the derivatives of the stage fields in the kernel's layout
    (:func:`~twin.model.statics.grid.pack_stages`; only ``zeta_hat``, ``u_hat`` and ``n(Z)``
    vary), of the internal force at the nodes and of the tip moment. They depend on the
    perturbations, the loads and the weight, not on the strains: a caller that differentiates
    many equilibria along the same directions (an inverse solver) computes them once and
    passes them to :func:`statics_sensitivity`."""
    perturbations = list(perturbations)
    p = len(perturbations)
    fine = fine_abscissae(fields.length, n_steps)
    W_fine = weight_integral(fields, n_steps)
    fine_d = np.zeros((p, len(fine), 11))
    dn_nodes = np.empty((p, n_steps + 1, 3))
    dm_tip = np.empty((3, p))
    for j, pert in enumerate(perturbations):
        if pert.zeta_hat is not None:
            fine_d[j, :, 0] = eval_field(pert.zeta_hat, fine, (), "zeta_hat (perturbation)")
        if pert.u_hat is not None:
            fine_d[j, :, 1:4] = eval_field(pert.u_hat, fine, (3,), "u_hat (perturbation)")
        # n(Z) = tip_force + tip_net_mass g + g W(Z) is linear in the loads.
        dn_fine = (pert.tip_force + loads.tip_net_mass * pert.gravity)[None] + (
            W_fine[:, None] * pert.gravity[None]
        )
        fine_d[j, :, 8:] = dn_fine
        dn_nodes[j] = dn_fine[::2]
        dm_tip[:, j] = pert.tip_moment
    return np.ascontiguousarray(fine_d[:, stage_index(n_steps)]), dn_nodes, dm_tip


def statics_sensitivity(
    fields: RodFields,
    loads: Loads,
    result: StaticsResult,
    perturbations: Sequence[Perturbation],
    *,
    stages: tuple | None = None,
) -> Sensitivity:
    """Exact tangent of the discrete equilibrium along the given perturbations.

    Linearising the multiple-shooting equations ``F(x, p) = 0`` at the converged ``x`` gives
    ``dF/dx dx = -dF/dp dp``: the same condensed system as a Newton step, with the exact
    derivative of the RKMK4 map along each perturbation (compiled, forward mode) as
    right-hand side. The cost is about one Newton iteration for all perturbations together.

    Args:
        fields, loads: exactly those that produced ``result``.
        result: a converged :class:`StaticsResult` (its grid, clamp and ``inextensible`` flag
            are reused: the grid is that of ``fields`` and ``loads``).
        perturbations: directions ``Perturbation(zeta_hat=..., u_hat=..., gravity=...,
            tip_force=..., tip_moment=...)``.
        stages: :func:`perturbation_stages` of the same perturbations, loads and grid, if the
            caller has them (else computed here).

    Returns:
        :class:`Sensitivity` with a leading axis over ``perturbations``.
    """
    perturbations = list(perturbations)
    p = len(perturbations)
    n_steps = result.n_steps
    grid = result.grid
    if grid is None or grid.extensible == result.inextensible:
        grid = build_grid(fields, loads, n_steps, result.inextensible)
    if p == 0:
        empty = np.zeros((0, n_steps + 1, 3))
        return Sensitivity(
            empty, empty.copy(), empty.copy(), empty.copy(), np.zeros((0, 3)), np.zeros((0, 3))
        )
    D, m = result.D, result.m
    if stages is None:
        stages = perturbation_stages(fields, loads, n_steps, perturbations)
    dstage, dn_nodes, dm_tip = stages
    if dstage.shape != (p, n_steps, 3, 11):
        raise ValueError(f"stages: expected {p} perturbations on {n_steps} intervals")
    # The exact interval Jacobians of the RKMK4 map along the 6 node directions (right
    # rotations, moments) and the p perturbations, by forward-mode differentiation of the
    # kernel's step (twin.model.kernels.statics_tangents).
    J = np.empty((n_steps, 6, 6 + p))
    Rj = np.empty((n_steps, 3, 6 + p))
    statics_tangents(grid.packed, dstage, grid.params, 1.0, np.ascontiguousarray(D),
                     np.ascontiguousarray(m), J, Rj)

    return sensitivity_from_jacobians(J, Rj, D, dm_tip, dn_nodes)


def sensitivity_from_jacobians(J: np.ndarray, Rj: np.ndarray, D: np.ndarray,
                               dm_tip: np.ndarray, dn_nodes: np.ndarray,
                               condense=condense) -> Sensitivity:
    """The tangent from the interval Jacobians of the RKMK4 map, ``J (n, 6, 6 + p)`` (node
    rotation and moment directions, then the perturbations) and ``Rj (n, 3, 6 + p)`` (their
    chord increments): the condensed system solved for the node perturbations with the tip
    moments ``dm_tip (3, p)``, the centerline summed from the clamp, the rotations in the world
    frame of ``D (n+1, 3, 3)``; ``dn_nodes (p, n+1, 3)`` are the force perturbations.
    ``condense`` is the one of :mod:`twin.model.statics.solve` (the tests pass the numpy one)."""
    p = J.shape[2] - 6
    x = condense(J[:, :, :6], J[:, :, 6:], dm_tip)  # (n+1, 6, p)
    dr_steps = Rj[:, :, :6] @ x[:-1] + Rj[:, :, 6:]  # (n, 3, p)
    d_r = np.concatenate([np.zeros((1, 3, p)), np.cumsum(dr_steps, axis=0)]).transpose(2, 0, 1)
    xi = x[:, :3].transpose(2, 0, 1)  # body right-perturbations, (p, n+1, 3)
    rotation = np.einsum("kij,pkj->pki", D, xi)
    d_m = x[:, 3:].transpose(2, 0, 1)
    return Sensitivity(
        r=d_r,
        rotation=rotation,
        n=dn_nodes,
        m=d_m,
        base_force=dn_nodes[:, 0].copy(),
        base_moment=d_m[:, 0].copy(),
    )
