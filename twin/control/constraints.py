"""The constraint set ``C`` (docs/physics.md Sec. 6) as ``g(Gamma) >= 0`` with exact Jacobians.

Activation bounds ``gamma_min <= gamma <= gamma_max`` are passed to the solvers as bounds. The
rest are blocks of one vector ``g``:

    curvature   1 - |u_hat(Z_j)|^2 / U_max^2             at u_max_at uniform Z_j    (linear u)
    zeta_min    zeta_hat - zeta_min                       (ZETA_FLOOR if not given)  (affine)
    zeta_max    zeta_max - zeta_hat
                (one row per Z of the plan's zeta grid: Z = 0 alone on a uniform arm)
    direction   d_G . d3(L) - cos(direction_tolerance)
    obstacle i  phi_i(r(Z_j)) - R0 - |zeta_hat| h / 2     at clearance_samples uniform Z_j

The obstacle block is a certificate, not a sample test: the centerline has constant speed
``|zeta_hat|`` and exact signed distances are 1-Lipschitz, so every point ``r(Z)`` lies within
``|zeta_hat| h / 2`` of a sample (spacing ``h = L / (samples - 1)``) and
``phi(r(Z)) >= phi(r(Z_j)) - |zeta_hat| h / 2``. The block being ``>= 0`` therefore proves
``phi(r(Z)) >= R0`` for every ``Z`` in ``[0, L]``: the whole tube of radius ``R0`` clears the
obstacle (:func:`twin.control.clearance.body_clearance`). Its price is a margin of at most
``|zeta_hat| L / (2 (samples - 1))`` (0.05 for the paper's arms with 101 samples). On a tapered
arm the speed ``|zeta_hat(Z)|`` varies and the margin uses its maximum over the zeta grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.control.clearance import lipschitz_margin

#: A constraint counts as satisfied when ``g >= -FEASIBILITY_TOLERANCE`` (and bounds likewise).
FEASIBILITY_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class CompiledConstraints:
    lower: np.ndarray  # (n,) gamma_min
    upper: np.ndarray  # (n,) gamma_max
    u_max: float | None
    du: np.ndarray  # (nu, 3, n): u_hat(Z_j) = du[j] @ gamma
    Zu: np.ndarray  # (nu,)
    zeta_min: float
    zeta_max: float | None
    direction: np.ndarray | None  # (3,)
    cos_tolerance: float
    tip_index: int  # row of Zs at Z = L
    obstacles: tuple
    clearance_index: np.ndarray  # (nc,) rows of Zs: uniform over [0, L]
    spacing: float  # h
    body_radius: float  # R0
    blocks: tuple[tuple[str, slice], ...]

    @property
    def size(self) -> int:
        return self.blocks[-1][1].stop if self.blocks else 0


def compile_constraints(constraints, *, arm, du, Zu, zeta_floor, obstacles, tip_index,
                        clearance_index, spacing, n_zeta: int = 1) -> CompiledConstraints:
    """``n_zeta``: rows of the extension blocks (the points of the plan's zeta grid)."""
    sizes = []
    if constraints.u_max is not None:
        sizes.append(("curvature", len(Zu)))
    sizes.append(("zeta_min", n_zeta))
    if constraints.zeta_max is not None:
        sizes.append(("zeta_max", n_zeta))
    if constraints.direction is not None:
        sizes.append(("direction", 1))
    for i, ob in enumerate(obstacles):
        sizes.append((f"obstacle {i}" + (f" ({ob.name})" if ob.name else ""),
                      len(clearance_index)))
    blocks, start = [], 0
    for name, k in sizes:
        blocks.append((name, slice(start, start + k)))
        start += k
    return CompiledConstraints(
        lower=np.asarray(constraints.gamma_min, dtype=float),
        upper=np.asarray(constraints.gamma_max, dtype=float),
        u_max=constraints.u_max, du=du, Zu=Zu,
        zeta_min=constraints.zeta_min if constraints.zeta_min is not None else zeta_floor,
        zeta_max=constraints.zeta_max,
        direction=None if constraints.direction is None else np.asarray(constraints.direction),
        cos_tolerance=float(np.cos(constraints.direction_tolerance)),
        tip_index=tip_index, obstacles=tuple(obstacles),
        clearance_index=np.asarray(clearance_index), spacing=spacing,
        body_radius=arm.outer_radius, blocks=tuple(blocks),
    )


def constraint_values(cc: CompiledConstraints, kin, *, jac: bool):
    """``g (B, m)`` and, with ``jac``, ``dg/dGamma (B, m, n)`` for a batch of kinematics."""
    B, n = kin.gamma.shape
    g = np.empty((B, cc.size))
    dg = np.zeros((B, cc.size, n)) if jac else None
    for name, sl in cc.blocks:
        if name in ("zeta_min", "zeta_max"):  # one row per Z of the plan's zeta grid
            s = 1.0 if name == "zeta_min" else -1.0
            bound = cc.zeta_min if name == "zeta_min" else cc.zeta_max
            g[:, sl] = s * (kin.zeta_hat - bound)
            if jac:
                dg[:, sl] = s * kin.dzeta_hat.T
        elif name == "curvature":
            u = kin.u_hat  # (B, nu, 3)
            g[:, sl] = 1 - np.sum(u * u, axis=-1) / cc.u_max**2
            if jac:
                dg[:, sl] = -2 * np.einsum("bjc,jcn->bjn", u, cc.du) / cc.u_max**2
        elif name == "direction":
            g[:, sl] = (kin.d3[:, cc.tip_index] @ cc.direction - cc.cos_tolerance)[:, None]
            if jac:
                dg[:, sl] = np.einsum("c,bcn->bn", cc.direction, kin.dd3_at(cc.tip_index))[:, None]
        else:  # obstacle i: the margin uses the fastest the centerline moves along the arm
            ob = cc.obstacles[int(name.split()[1])]
            x = kin.r[:, cc.clearance_index]  # (B, nc, 3)
            phi, grad = ob.signed_distance(x, gradient=jac)
            j = np.argmax(np.abs(kin.zeta_hat), axis=-1)
            zj = kin.zeta_hat[np.arange(B), j]
            g[:, sl] = phi - cc.body_radius - lipschitz_margin(zj, cc.spacing)[:, None]
            if jac:
                dg[:, sl] = np.einsum("bjc,bjcn->bjn", grad, kin.dr[:, cc.clearance_index])
                dg[:, sl] -= (np.sign(zj)[:, None] * cc.spacing / 2
                              * kin.dzeta_hat[:, j].T)[:, None]
    return g, dg


def bound_violation(cc: CompiledConstraints, gamma: np.ndarray) -> np.ndarray:
    """How far ``gamma (B, n)`` lies outside the activation bounds, ``(B,)``."""
    return np.max(np.maximum(0, np.maximum(cc.lower - gamma, gamma - cc.upper)), axis=-1)


def violation(cc: CompiledConstraints, gamma: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Worst violation ``(B,)`` over bounds and every constraint (0 when feasible)."""
    worst = np.max(-g, axis=-1, initial=0.0)
    return np.maximum(np.maximum(worst, 0.0), bound_violation(cc, gamma))


__all__ = ["CompiledConstraints", "FEASIBILITY_TOLERANCE", "bound_violation",
           "compile_constraints", "constraint_values", "violation"]
