"""Exact tangent of the discrete equilibrium along perturbations of the strains and the loads
(docs/physics.md Sec. 8): the linearised multiple-shooting system with complex-step derivatives
of the RKMK4 map as right-hand sides."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from twin.lie import vee
from twin.model.statics.grid import (
    FieldFn,
    RodFields,
    Stages,
    build_grid,
    eval_field,
    fine_abscissae,
    rkmk_step,
    stage_view,
    vec3,
)
from twin.model.statics.solve import StaticsResult, condense
from twin.spec.loads import Loads

# Complex-step size: the derivative is Im(f(x + i h v)) / h with no subtractive cancellation, so h
# can be tiny; 1e-20 keeps O(h^2) terms (1e-40) far below double precision while staying far
# above underflow for any physical scale of D (order 1) and m.
_CS = 1e-20
# Skew matrices of e1, e2, e3: the generators of right perturbations D exp([xi]_x).
_GENERATORS = np.array(
    [
        [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
        [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    ]
)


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


def perturbed_batch(D: np.ndarray, m: np.ndarray):
    """Inputs for the complex step in the 6 node directions: right rotations, then moments."""
    n = len(D)
    DB = np.empty((6, n, 3, 3), dtype=complex)
    DB[:3] = D[None] + (1j * _CS) * (D[None] @ _GENERATORS[:, None])
    DB[3:] = D[None]
    mB = np.empty((6, n, 3), dtype=complex)
    mB[:] = m[None]
    mB[3:] += (1j * _CS) * np.eye(3)[:, None, :]
    return DB, mB


def statics_sensitivity(
    fields: RodFields,
    loads: Loads,
    result: StaticsResult,
    perturbations: Sequence[Perturbation],
) -> Sensitivity:
    """Exact tangent of the discrete equilibrium along the given perturbations.

    Linearising the multiple-shooting equations ``F(x, p) = 0`` at the converged ``x`` gives
    ``dF/dx dx = -dF/dp dp``: the same condensed system as a Newton step, with the derivative
    of the RKMK4 map along each perturbation (complex step) as right-hand side. The cost is about
    one Newton iteration for all perturbations together.

    Args:
        fields, loads: exactly those that produced ``result``.
        result: a converged :class:`StaticsResult` (its grid, clamp and ``inextensible`` flag
            are reused).
        perturbations: directions ``Perturbation(zeta_hat=..., u_hat=..., gravity=...,
            tip_force=..., tip_moment=...)``.

    Returns:
        :class:`Sensitivity` with a leading axis over ``perturbations``.
    """
    perturbations = list(perturbations)
    p = len(perturbations)
    n_steps = result.n_steps
    grid = build_grid(fields, loads, n_steps, result.inextensible)
    if p == 0:
        empty = np.zeros((0, n_steps + 1, 3))
        return Sensitivity(
            empty, empty.copy(), empty.copy(), empty.copy(), np.zeros((0, 3)), np.zeros((0, 3))
        )
    D, m = result.D, result.m
    fine = fine_abscissae(fields.length, n_steps)
    B = 6 + p
    st = grid.stages
    zh = np.empty((3, B, n_steps), dtype=complex)
    uh = np.empty((3, B, n_steps, 3), dtype=complex)
    nw = np.empty((3, B, n_steps, 3), dtype=complex)
    zh[:] = st.zh[:, None]
    uh[:] = st.uh[:, None]
    nw[:] = st.nw[:, None]
    dn_nodes = np.empty((p, n_steps + 1, 3))
    dm_tip = np.empty((3, p))
    for j, pert in enumerate(perturbations):
        if pert.zeta_hat is not None:
            dz = eval_field(pert.zeta_hat, fine, (), "zeta_hat (perturbation)")
            zh[:, 6 + j] += (1j * _CS) * stage_view(dz)
        if pert.u_hat is not None:
            du = eval_field(pert.u_hat, fine, (3,), "u_hat (perturbation)")
            uh[:, 6 + j] += (1j * _CS) * stage_view(du)
        # n(Z) = tip_force + tip_mass g + g W(Z) is linear in the loads.
        dn_fine = (pert.tip_force + loads.tip_mass * pert.gravity)[None] + (
            grid.W_fine[:, None] * pert.gravity[None]
        )
        nw[:, 6 + j] += (1j * _CS) * stage_view(dn_fine)
        dn_nodes[j] = dn_fine[::2]
        dm_tip[:, j] = pert.tip_moment
    stages = Stages(zh=zh, uh=uh, ik=st.ik, ik0=st.ik0, nw=nw)

    DB = np.empty((B, n_steps, 3, 3), dtype=complex)
    mB = np.empty((B, n_steps, 3), dtype=complex)
    DB[:6], mB[:6] = perturbed_batch(D[:-1], m[:-1])
    DB[6:] = D[None, :-1]
    mB[6:] = m[None, :-1]
    Dn, mn, dr = rkmk_step(DB, mB, stages, 1.0, grid.h, grid.extensible)[:3]
    D_end = Dn[0].real
    eta = vee(np.swapaxes(D_end, -1, -2)[None] @ Dn.imag) / _CS  # (B, n, 3)
    J = np.concatenate([eta, mn.imag / _CS], axis=-1).transpose(1, 2, 0)  # (n, 6, B)
    Rj = (dr.imag / _CS).transpose(1, 2, 0)  # (n, 3, B)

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
