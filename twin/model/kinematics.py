"""The intrinsic centerline and director frames, and their derivatives (docs/physics.md Sec. 4,
paper Eq. 1).

    r'(Z) = zeta_hat d3,   D'(Z) = zeta_hat D [u_hat]_x,   r(0) = 0,  D(0) = I

Two evaluators, chosen automatically (``method="auto"``):

* ``closed``: every ring shares one helix rate (:mod:`twin.model.helix`): a helix in closed form,
  exact at any ``Z``;
* ``magnus``: rings with different helix rates, and every tapered arm
  (:mod:`twin.model.magnus`): the sixth-order Magnus integrator (compiled; large batches run
  on all cores, ``TWIN_THREADS`` to limit them, with results independent of the count).

:func:`intrinsic_shape` evaluates the shape, :func:`shape_jacobian` the shape and its exact
derivatives with respect to the activations (the same evaluator with its tangent map, so the
two shapes are identical). Shapes are batch-first: ``gamma (..., n)`` gives ``r (..., nZ, 3)``,
``zeta_hat (..., nZ)``, ``dr (..., nZ, 3, n)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.model.activation import model_input
from twin.model.helix import coefficient_constants, helix_shape, helix_tip, rows_per_slice
from twin.model.magnus import batch_strains, magnus
from twin.model.strains import (
    as_coefficients,
    bound_grid,
    check_physical,
    gamma_constants,
    strain_derivatives,
    strain_field,
    u_hat,
    u_hat_rate,
    unit_coefficients,
    zeta_hat,
)
from twin.spec.arm import Arm

METHODS = ("auto", "closed", "magnus")


@dataclass(frozen=True)
class Shape:
    """Intrinsic shape of a batch of activations (batch dims ``...`` as given)."""

    Z: np.ndarray  # (nZ,) reference coordinates
    r: np.ndarray  # (..., nZ, 3) centerline
    D: np.ndarray  # (..., nZ, 3, 3) directors as columns [d1 d2 d3]
    zeta_hat: np.ndarray  # (..., nZ)
    u_hat: np.ndarray | None  # (..., nZ, 3) body strains per unit grown length

    @property
    def tip(self) -> np.ndarray:
        return self.r[..., -1, :]


@dataclass(frozen=True)
class ShapeJacobian:
    """The intrinsic shape and its derivatives with respect to ``Gamma`` (``n`` entries)."""

    shape: Shape
    dr: np.ndarray  # (..., nZ, 3, n): dr(Z)/dGamma_j
    dtheta: np.ndarray  # (..., nZ, 3, n): d(d_i)/dGamma_j = dtheta[..., :, j] x d_i
    dzeta_hat: np.ndarray  # (nZ, n): d zeta_hat(Z) / dGamma_j (zeta_hat is affine)
    du_hat: np.ndarray  # (nZ, 3, n): d u_hat(Z) / dGamma_j (u_hat is linear)

    def d_director(self, i: int) -> np.ndarray:
        """``d(d_i)/dGamma (..., nZ, 3, n)`` for director ``i`` in 1, 2, 3."""
        d = self.shape.D[..., :, i - 1]  # (..., nZ, 3)
        return np.cross(self.dtheta, d[..., :, None], axis=-2)


def reference_grid(arm: Arm, n_points: int = 10) -> np.ndarray:
    """``n_points + 1`` uniformly spaced reference coordinates from 0 to L."""
    return np.linspace(0.0, arm.length, n_points + 1)


def _grid(arm: Arm, Z) -> np.ndarray:
    Z = reference_grid(arm) if Z is None else np.atleast_1d(np.asarray(Z, dtype=float))
    if Z.ndim != 1 or np.any(np.diff(Z) < 0) or Z[0] < 0:
        raise ValueError(f"Z must be sorted reference coordinates >= 0, got {Z}")
    return Z


def _method(field, method: str) -> str:
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "auto":
        return "closed" if field.single_rate else "magnus"
    if method == "closed" and not field.single_rate:
        raise ValueError("the closed form needs a uniform arm whose rings share one helix rate")
    return method


def _evaluate(arm: Arm, gamma, coefficients, Z, method, max_step, check: bool, jac: bool,
              strains: bool = True):
    """``(Shape, dr, dtheta)`` of :func:`intrinsic_shape` / :func:`shape_jacobian`;
    ``strains=False`` leaves ``Shape.u_hat`` out (``None``)."""
    Z = _grid(arm, Z)
    field = strain_field(arm)
    if (gamma is None) == (coefficients is None):
        as_coefficients(arm, gamma, coefficients)  # raises its error
    if _method(field, method) == "closed":
        return _closed(arm, gamma, coefficients, Z, check, jac, strains)
    coef = as_coefficients(arm, gamma, coefficients)
    z = zeta_hat(field, coef, Z)
    if check:
        check_physical(z)
        if not field.uniform:  # the shape at Z integrates zeta_hat over [0, Z]: check it there
            grid = bound_grid(field)
            check_physical(zeta_hat(field, coef, grid[grid <= Z.max()]))
    batch = coef.shape[:-2]
    flat = coef.reshape((-1,) + coef.shape[-2:])
    r, D, eta_w, eta_v = magnus(field, flat, Z, max_step=max_step,
                                directions=unit_coefficients(arm) if jac else None)
    r, D = r.reshape(batch + r.shape[1:]), D.reshape(batch + D.shape[1:])
    dr = dtheta = None
    if jac:
        dtheta = eta_w.reshape(batch + eta_w.shape[1:])
        dr = eta_v.reshape(dtheta.shape) + np.cross(dtheta, r[..., :, None], axis=-2)
    if not strains:
        return Shape(Z=Z, r=r, D=D, zeta_hat=z, u_hat=None), dr, dtheta
    u = batch_strains(field, flat, Z).reshape(batch + (len(Z), 3))  # one kernel pass
    return Shape(Z=Z, r=r, D=D, zeta_hat=z, u_hat=u), dr, dtheta


def _closed(arm: Arm, gamma, coefficients, Z, check: bool, jac: bool, strains: bool):
    """:func:`_evaluate` on the closed form: shape, ``zeta_hat``, the strains and the count of
    ``zeta_hat <= 0`` in one kernel pass (:func:`~twin.model.helix.helix_shape`), from the
    activations directly (no Fourier coefficients are formed)."""
    if coefficients is None:  # derivatives (jac) are always with respect to gamma
        g = np.asarray(gamma, dtype=float)
        if g.shape[-1:] != (arm.n_gamma,):
            as_coefficients(arm, g, None)  # raises the shape error
        x, constants = model_input(arm, g), gamma_constants(arm)
    else:
        coef = as_coefficients(arm, None, coefficients)
        x, constants = coef.reshape(coef.shape[:-2] + (-1,)), coefficient_constants(arm)
    h = helix_shape(constants, x, Z, jac=jac, strains=strains,
                    slice_rows=rows_per_slice(len(Z)))
    z = np.broadcast_to(h.zeta_hat[..., None], h.zeta_hat.shape + Z.shape)  # uniform: const
    if check and h.nonphysical:
        check_physical(z)
    return Shape(Z=Z, r=h.r, D=h.D, zeta_hat=z, u_hat=h.u_hat), h.dr, h.dtheta


def intrinsic_shape(
    arm: Arm,
    gamma=None,
    Z=None,
    *,
    coefficients=None,
    method: str = "auto",
    max_step: float | None = None,
    check: bool = True,
    strains: bool = True,
) -> Shape:
    """Centerline and frames for activations ``gamma (..., n_gamma)`` (or Fourier
    ``coefficients (..., M, 3)``) at sorted reference coordinates ``Z (nZ,)`` in ``[0, L]``
    (default: 11 uniform points).

    Raises :class:`~twin.model.strains.NonPhysicalActivation` if any ``zeta_hat <= 0``
    (``check=False``: no check). ``max_step`` bounds the Magnus step (default
    :data:`twin.model.magnus.STEP_ROTATION` radians of rotation per step, a global error below
    1e-9 L for the paper's arms). ``strains=False`` skips the strains (``u_hat`` is ``None``)
    for a caller that needs only the pose, e.g. the twin's rest update
    (:func:`twin.sim.rest.rest_configuration`); ``r``, ``D`` and ``zeta_hat`` are the same.
    """
    return _evaluate(arm, gamma, coefficients, Z, method, max_step, check, jac=False,
                     strains=strains)[0]


def shape_jacobian(
    arm: Arm,
    gamma,
    Z=None,
    *,
    method: str = "auto",
    max_step: float | None = None,
    check: bool = True,
) -> ShapeJacobian:
    """Intrinsic shape at sorted ``Z (nZ,)`` and its exact derivatives with respect to the
    sector activations ``gamma (..., n)``: the same evaluator as :func:`intrinsic_shape` with
    the same ``method`` and ``max_step``, so ``.shape`` equals it. ``check=False`` skips the
    ``zeta_hat > 0`` check (the solvers treat ``zeta_hat <= 0`` as a constraint violation)."""
    shape, dr, dtheta = _evaluate(arm, np.asarray(gamma, dtype=float), None, Z, method,
                                  max_step, check, jac=True)
    dzeta, du = strain_derivatives(strain_field(arm), shape.Z)
    return ShapeJacobian(shape=shape, dr=dr, dtheta=dtheta, dzeta_hat=dzeta.T, du_hat=du)


def tip(arm: Arm, gamma) -> np.ndarray:
    """Tip position ``r(L)`` ``(..., 3)`` of activations ``gamma (..., n_gamma)``.

    One activation on a uniform one-rate arm (the inner loop of a controller) takes the scalar
    fast path :func:`~twin.model.helix.helix_tip`; everything else goes through
    :func:`intrinsic_shape`. ``NonPhysicalActivation`` as there.
    """
    g = np.asarray(gamma, dtype=float)
    if g.ndim != 1 or not strain_field(arm).single_rate:
        return intrinsic_shape(arm, g, np.array([arm.length])).r[..., -1, :]
    if g.shape != (arm.n_gamma,):
        as_coefficients(arm, g, None)  # raises the shape error
    return helix_tip(arm, g)


def curvature_torsion(arm: Arm, gamma=None, Z=None, *, coefficients=None):
    """Centerline curvature ``kappa`` and torsion ``tau`` per unit current arclength
    ``(..., nZ)`` (docs/physics.md Sec. 4)."""
    coef = as_coefficients(arm, gamma, coefficients)
    field = strain_field(arm)
    Z = reference_grid(arm) if Z is None else np.atleast_1d(np.asarray(Z, dtype=float))
    z = zeta_hat(field, coef, Z)
    u = u_hat(field, coef, Z)
    du = u_hat_rate(field, coef, Z)
    b2 = u[..., 0] ** 2 + u[..., 1] ** 2
    kappa = np.sqrt(b2)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = u[..., 2] + (u[..., 0] * du[..., 1] - u[..., 1] * du[..., 0]) / (z * b2)
    tau = np.where(b2 > 0, tau, u[..., 2])
    return kappa, tau


def contraction_ratio(arm: Arm, gamma) -> float:
    """``L_Gamma / L`` of one activation: ``zeta_hat`` itself on a uniform arm, else
    :func:`current_length` over ``L``."""
    field = strain_field(arm)
    coef = as_coefficients(arm, np.asarray(gamma, dtype=float), None)
    if field.uniform:
        return float(zeta_hat(field, coef, np.zeros(1))[0])
    return current_length(arm, gamma) / arm.length


def current_length(arm: Arm, gamma) -> float:
    """``L_Gamma = int_0^L zeta_hat dZ`` of one activation: ``zeta_hat L`` on a uniform arm,
    else 64-point Gauss-Legendre per interval between profile nodes."""
    field = strain_field(arm)
    coef = as_coefficients(arm, np.asarray(gamma, dtype=float), None)
    if field.uniform:
        return float(zeta_hat(field, coef, np.zeros(1))[0]) * arm.length
    x, w = np.polynomial.legendre.leggauss(64)
    edges = np.unique(np.concatenate([[0.0], list(arm.knots), [arm.length]]))
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        Zq = a + 0.5 * (b - a) * (x + 1)
        total += 0.5 * (b - a) * float(np.sum(w * zeta_hat(field, coef, Zq)))
    return total


__all__ = ["METHODS", "Shape", "ShapeJacobian", "contraction_ratio", "current_length",
           "curvature_torsion", "intrinsic_shape", "reference_grid", "shape_jacobian", "tip"]
