"""The arm's intrinsic strains as fields of ``Z`` (docs/physics.md Secs. 3 and 5, paper Eqs. 3-6).

Everything is affine in the Fourier coefficients ``(a0, a1, b1)`` of each ring (paper Eq. 2,
:mod:`twin.model.activation`). Per ring ``i`` the strains are set by four factors, functions of
``Z``, and the fiber phase ``Theta2_i(Z)``:

    zeta_hat = 1 + sum_i c_zeta_i a0_i                                   (Eq. 3)
    u_hat1   = sum_i c_bend_i (b1_i cos Theta2_i + a1_i sin Theta2_i)      (Eq. 4)
    u_hat2   = -sum_i c_bend_i (a1_i cos Theta2_i - b1_i sin Theta2_i)     (Eq. 5)
    u_hat3   = sum_i c_twist_i a0_i                                        (Eq. 6)

(with ``A sin(phi - Theta2) = -(b1 cos Theta2 + a1 sin Theta2)``, ``A cos(phi - Theta2) =
a1 cos Theta2 - b1 sin Theta2``). A :class:`StrainField` holds these factors for one arm:

* a constant section (``uniform``; every shipped paper arm): ``c_zeta = E pi/2 delta0 / K0``,
  ``c_bend = E pi/3 delta1 / K1``, ``c_twist = E pi/2 delta3 / ((1+nu) K3)`` are constants and
  ``Theta2 = k Z`` with the helix rate ``k = tan(alpha2) / R2`` (Sec. 3). The fast path computes
  them once per arm and never evaluates anything per ``Z`` but ``k Z``.
* tapered rings (Sec. 5): ``c_zeta = E pi/4 delta0~ / K0(Z)``, ``c_bend = E pi/6 delta1~ / K1(Z)``,
  ``c_twist = E pi/6 delta3~ / K3(Z)`` from the tapered deltas and the local section, and
  ``Theta2(Z) = tan(alpha2~) int_0^Z sqrt(1 + R2'^2) / R2 ds`` (:func:`fiber_phase`).

Both give the same functions (:meth:`StrainField.factors`), so no caller needs to know which:
``zeta_hat`` is always ``(..., nZ)``, ``u_hat`` always ``(..., nZ, 3)``. The tapered factors
reduce to the constant ones as the taper vanishes (tests/model/test_taper.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from twin.errors import ModelError
from twin.lie import polyval
from twin.model.activation import fourier_coefficients, fourier_matrix, model_input
from twin.model.deltas import deltas, tapered_deltas
from twin.model.section import section
from twin.spec.arm import Arm

_THETA_NODES = 24  # Gauss-Legendre nodes per profile interval for Theta2 of tables
_TH_X, _TH_W = np.polynomial.legendre.leggauss(_THETA_NODES)
#: log1p(x)/x = sum (-x)^k / (k + 1); 20 terms leave < 1e-20 below |x| = 0.1
_LOG1P_TERMS = np.array([(-1.0) ** k / (k + 1) for k in range(20)])
#: Uniform ``Z`` samples on which bounds over a tapered arm are taken.
BOUND_SAMPLES = 65


class NonPhysicalActivation(ModelError, ValueError):
    """``zeta_hat <= 0``: the activation would shrink the arm to zero length or invert it."""


@dataclass(frozen=True)
class Factors:
    """Per-ring strain factors at ``nZ`` points, each ``(M, nZ)`` (read-only views)."""

    c_zeta: np.ndarray  # zeta_hat = 1 + sum c_zeta a0  (0 for an inextensible arm)
    c_bend: np.ndarray  # bending factor
    c_twist: np.ndarray  # u_hat3 = sum c_twist a0
    theta: np.ndarray  # fiber phase Theta2(Z)
    theta_rate: np.ndarray  # Theta2'(Z)


@dataclass(frozen=True, eq=False)
class StrainField:
    """The strains of one arm as fields of ``Z`` (module docstring); :func:`strain_field`."""

    arm: Arm
    K: np.ndarray  # (4,) section stiffness at Z = 0
    uniform: bool  # constant section: constant factors, Theta2 = k Z
    single_rate: bool  # uniform and one helix rate for every ring: the shape is a helix
    knots: tuple[float, ...]  # interior profile nodes (the integrators step onto them)
    c_zeta: np.ndarray | None = None  # (M,) the constants of a uniform arm
    c_bend: np.ndarray | None = None
    c_twist: np.ndarray | None = None
    k: np.ndarray | None = None  # (M,) helix rates tan(alpha2) / R2

    def factors(self, Z) -> Factors:
        """The factors at ``Z (nZ,)`` (cached for repeated grids, e.g. a twin's rest
        updates)."""
        Z = np.ascontiguousarray(np.atleast_1d(np.asarray(Z, dtype=float)))
        if self.uniform:
            return _uniform_factors(self, Z.tobytes())
        return _tapered_factors(self.arm, Z.tobytes())


@lru_cache(maxsize=256)
def _uniform_factors(field: StrainField, Z_bytes: bytes) -> Factors:
    """:meth:`StrainField.factors` of a uniform arm (cached per field, an identity key, and
    grid: the rest updates and step bounds of a twin ask for the same few grids)."""
    Z = np.frombuffer(Z_bytes, dtype=float)
    M, nZ = len(field.k), len(Z)
    theta = field.k[:, None] * Z
    theta.setflags(write=False)
    const = [np.broadcast_to(c[:, None], (M, nZ))
             for c in (field.c_zeta, field.c_bend, field.c_twist, field.k)]
    return Factors(c_zeta=const[0], c_bend=const[1], c_twist=const[2], theta=theta,
                   theta_rate=const[3])


@lru_cache(maxsize=256)
def strain_field(arm: Arm) -> StrainField:
    """The arm's :class:`StrainField` (cached per arm)."""
    K = section(arm).K
    if arm.tapered:
        return StrainField(arm=arm, K=K, uniform=False, single_rate=False, knots=arm.knots)
    R1 = np.array([r.inner_radius for r in arm.rings])
    R2 = np.array([r.outer_radius for r in arm.rings])
    a = np.array([r.helix_angle for r in arm.rings])
    nu = np.array([r.poisson for r in arm.rings])
    E = np.array([r.young for r in arm.rings])
    d0, d1, d3 = deltas(R1, R2, a, nu)
    c_zeta = np.zeros_like(d0) if arm.inextensible else E * np.pi / 2 * d0 / K[0]
    out = StrainField(arm=arm, K=K, uniform=True, single_rate=arm.single_helix_rate, knots=(),
                      c_zeta=c_zeta, c_bend=E * np.pi / 3 * d1 / K[1],
                      c_twist=E * np.pi / 2 * d3 / (1 + nu) / K[3], k=np.tan(a) / R2)
    for c in (out.c_zeta, out.c_bend, out.c_twist, out.k):
        c.setflags(write=False)
    return out


# ---------------------------------------------------------------------------------------------
# tapered factors (docs/physics.md Sec. 5)


def _log1p_over(x: np.ndarray) -> np.ndarray:
    """``log1p(x) / x`` for ``x > -1`` (1 at 0), accurate through ``x = 0``."""
    small = np.abs(x) < 0.1
    xs = np.where(small, 1.0, x)
    return np.where(small, polyval(_LOG1P_TERMS, np.where(small, x, 0.0)), np.log1p(xs) / xs)


def _theta_integrand(arm: Arm, i: int, s: np.ndarray) -> np.ndarray:
    ring = arm.rings[i]
    _, R2 = ring.radii(s, arm.length)
    _, dR2 = ring.radii(s, arm.length, 1)
    return np.sqrt(1.0 + dR2 * dR2) / R2


@lru_cache(maxsize=64)
def _theta_table(arm: Arm, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Profile nodes of ring ``i`` and ``int_0^node sqrt(1 + R2'^2)/R2 ds`` at them."""
    nodes = np.asarray(arm.rings[i].profile.Z)
    a, b = nodes[:-1], nodes[1:]
    s = (a[:, None] + b[:, None]) / 2 + (b - a)[:, None] / 2 * _TH_X
    val = np.sum(_theta_integrand(arm, i, s) * _TH_W, axis=-1) * (b - a) / 2
    return nodes, np.concatenate([[0.0], np.cumsum(val)])


def fiber_phase(arm: Arm, i: int, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Theta2(Z)`` of ring ``i`` and its rate ``Theta2'(Z)``, ``(nZ,)`` each: ``k Z`` for a
    ring of constant radii, the closed form ``ln(R2(Z)/R2(0)) sqrt(1 + m^2)/m`` (through
    ``m = 0``) for a linear taper, Gauss-Legendre per profile interval for tables."""
    ring = arm.rings[i]
    Z = np.asarray(Z, dtype=float)
    t = math.tan(ring.helix_angle)
    rate = t * _theta_integrand(arm, i, Z)
    if ring.profile is None:
        b = ring.outer_radius
        tip = b if ring.outer_radius_tip is None else ring.outer_radius_tip
        m = (tip - b) / arm.length
        return t * math.sqrt(1 + m * m) * Z / b * _log1p_over(m * Z / b), rate
    nodes, cum = _theta_table(arm, i)
    k = np.clip(np.searchsorted(nodes, Z, side="right") - 1, 0, len(nodes) - 2)
    a = nodes[k]
    s = (a[:, None] + Z[:, None]) / 2 + (Z - a)[:, None] / 2 * _TH_X
    part = np.sum(_theta_integrand(arm, i, s) * _TH_W, axis=-1) * (Z - a) / 2
    return t * (cum[k] + part), rate


@lru_cache(maxsize=16)
def _tapered_factors(arm: Arm, Z_bytes: bytes) -> Factors:
    Z = np.frombuffer(Z_bytes, dtype=float)
    R1, R2 = arm.radii(Z)
    _, dR2 = arm.radii(Z, 1)
    rings = arm.rings
    E = np.array([r.young for r in rings])[:, None]
    nu = np.array([r.poisson for r in rings])[:, None]
    ta = np.array([math.tan(r.helix_angle) for r in rings])[:, None]
    beta = np.array([r.fiber_angle_out_of_plane for r in rings])[:, None]
    d0, d1, d3 = tapered_deltas(R1, R2, ta / R2, -dR2 / R2, beta, nu)
    K = section(arm, Z).K.T[:, None, :]  # (4, 1, nZ)
    c_zeta = np.zeros_like(d0) if arm.inextensible else E * np.pi / 4 * d0 / K[0]
    phase = [fiber_phase(arm, i, Z) for i in range(len(rings))]
    out = Factors(
        c_zeta=c_zeta, c_bend=E * np.pi / 6 * d1 / K[1], c_twist=E * np.pi / 6 * d3 / K[3],
        theta=np.stack([p[0] for p in phase]), theta_rate=np.stack([p[1] for p in phase]))
    for a in vars(out).values():
        a.setflags(write=False)
    return out


# ---------------------------------------------------------------------------------------------
# strains


def zeta_hat(field: StrainField, coefficients: np.ndarray, Z) -> np.ndarray:
    """Intrinsic stretch ``(..., nZ)`` at ``Z (nZ,)`` from coefficients ``(..., M, 3)``
    (Eq. 3)."""
    Z = np.atleast_1d(np.asarray(Z, dtype=float))
    if field.uniform:  # constant along the arm: a read-only view, no copy per Z
        z = 1.0 + coefficients[..., 0] @ field.c_zeta
        return np.broadcast_to(z[..., None], z.shape + Z.shape)
    return 1.0 + coefficients[..., 0] @ field.factors(Z).c_zeta


def zeta_hat_slope(field: StrainField, coefficients: np.ndarray, Z) -> np.ndarray:
    """``zeta_hat - 1 = sum_i c_zeta_i a0_i`` ``(..., nZ)``: the linear part of Eq. 3, i.e. the
    derivative of ``zeta_hat`` along the coefficients ``coefficients``."""
    Z = np.atleast_1d(np.asarray(Z, dtype=float))
    if field.uniform:
        s = coefficients[..., 0] @ field.c_zeta
        return np.broadcast_to(s[..., None], s.shape + Z.shape)
    return coefficients[..., 0] @ field.factors(Z).c_zeta


def u_hat(field: StrainField, coefficients: np.ndarray, Z) -> np.ndarray:
    """Intrinsic strains ``(..., nZ, 3)`` in the body frame at ``Z (nZ,)`` (Eqs. 4-6)."""
    p = field.factors(Z)
    a0, a1, b1 = (coefficients[..., None, :, j] for j in range(3))  # (..., 1, M)
    c, s = np.cos(p.theta.T), np.sin(p.theta.T)  # (nZ, M)
    cb = p.c_bend.T
    u1 = np.sum(cb * (b1 * c + a1 * s), axis=-1)
    u2 = -np.sum(cb * (a1 * c - b1 * s), axis=-1)
    u3 = np.sum(p.c_twist.T * a0, axis=-1)
    return np.stack([u1, u2, np.broadcast_to(u3, u1.shape)], axis=-1)


def u_hat_rate(field: StrainField, coefficients: np.ndarray, Z) -> np.ndarray:
    """``d u_hat / dZ (..., nZ, 3)``, for the torsion of the centerline: exact for a uniform
    arm; a fourth-order central difference (~1e-9 relative) where the factors depend on ``Z``
    through the radii and their slopes."""
    Z = np.atleast_1d(np.asarray(Z, dtype=float))
    if not field.uniform:
        h = 1e-3 * field.arm.length
        f = [u_hat(field, coefficients, Z + d * h) for d in (-2, -1, 1, 2)]
        return (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h)
    a1, b1 = coefficients[..., None, :, 1], coefficients[..., None, :, 2]
    kZ = Z[:, None] * field.k
    c, s = np.cos(kZ), np.sin(kZ)
    ck = field.c_bend * field.k
    du1 = np.sum(ck * (-b1 * s + a1 * c), axis=-1)
    du2 = -np.sum(ck * (-a1 * s - b1 * c), axis=-1)
    return np.stack([du1, du2, np.zeros_like(du1)], axis=-1)


def strain_derivatives(field: StrainField, Z) -> tuple[np.ndarray, np.ndarray]:
    """``d zeta_hat / d Gamma (n, nZ)`` and ``d u_hat / d Gamma (nZ, 3, n)`` at ``Z``: the strains
    are affine in the activations, so these are the strains of unit activations (minus rest)
    and do not depend on ``Gamma``."""
    F = unit_coefficients(field.arm)
    return zeta_hat_slope(field, F, Z), np.moveaxis(u_hat(field, F, Z), 0, -1)


def unit_coefficients(arm: Arm) -> np.ndarray:
    """``(n, M, 3)``: the Fourier coefficients of each unit activation ``gamma_j = 1``."""
    return np.moveaxis(fourier_matrix(arm), -1, 0)


@lru_cache(maxsize=256)
def gamma_constants(arm: Arm) -> tuple[np.ndarray, np.ndarray, float]:
    """The strains of a uniform arm as direct affine maps of ``Gamma``: ``u_hat(0) = U0 Gamma``
    with ``U0 (3, n)``, ``zeta_hat = 1 + dzeta . Gamma``, and the helix rate ``k`` of the first
    ring (the rate of every ring when ``single_rate``)."""
    field = strain_field(arm)
    if not field.uniform:
        raise ValueError(f"arm {arm.name!r} is tapered: its strains vary along Z")
    F = unit_coefficients(arm)
    U0 = u_hat(field, F, np.zeros(1))[:, 0, :].T.copy()
    dzeta = F[..., 0] @ field.c_zeta
    for a in (U0, dzeta):
        a.setflags(write=False)
    return U0, dzeta, float(field.k[0])


# ---------------------------------------------------------------------------------------------
# bounds


def bound_grid(field: StrainField) -> np.ndarray:
    """Where bounds and extremes over the arm are taken: ``Z = 0`` for a uniform arm (the
    factors are constant), else :data:`BOUND_SAMPLES` uniform ``Z`` and the profile nodes."""
    if field.uniform:
        return np.zeros(1)
    return np.union1d(np.linspace(0.0, field.arm.length, BOUND_SAMPLES), field.knots)


def u_hat_bound(field: StrainField, coefficients: np.ndarray, Z=None) -> np.ndarray:
    """``hypot(sum_i |c_bend_i| A_i, |u_hat3|) >= |u_hat|`` ``(..., nZ)`` at ``Z`` (default
    :func:`bound_grid`): the bending part of ring ``i`` has magnitude ``|c_bend_i| A_i`` whatever
    its phase, so the triangle inequality bounds the sum over rings."""
    Z = bound_grid(field) if Z is None else np.atleast_1d(np.asarray(Z, dtype=float))
    p = field.factors(Z)
    amp = np.hypot(coefficients[..., 1], coefficients[..., 2])  # (..., M)
    return np.hypot(amp @ np.abs(p.c_bend), coefficients[..., 0] @ p.c_twist)


def rotation_rate_bound(field: StrainField, coefficients: np.ndarray) -> float:
    """A bound on the body rotation rate ``|zeta_hat u_hat|`` and on the fiber phase rate over
    the arm (tapered arms: on :func:`bound_grid`) for coefficients ``(..., M, 3)``; the Magnus
    step is chosen from it (:mod:`twin.model.magnus`)."""
    Z = bound_grid(field)
    z = np.abs(zeta_hat(field, coefficients, Z))
    rate = float(np.max(z * u_hat_bound(field, coefficients, Z), initial=0.0))
    return max(rate, float(np.max(np.abs(field.factors(Z).theta_rate))), 1e-12)


def box_rotation_rate_bound(field: StrainField, lower, upper, u_max: float | None) -> float:
    """:func:`rotation_rate_bound` over every activation of the box ``lower <= Gamma <= upper``
    (``|u_hat|`` capped at ``u_max`` when a curvature bound is given): ``zeta_hat`` is affine in
    ``Gamma``, so its extremes are at the box's corners; ``|a1|``, ``|b1|``, ``|a0|`` are bounded
    by ``|F| max(|lower|, |upper|)``."""
    arm = field.arm
    lower = model_input(arm, np.asarray(lower, dtype=float))  # the box the strains see
    upper = model_input(arm, np.asarray(upper, dtype=float))
    F = fourier_matrix(arm)  # (M, 3, n)
    amax = np.abs(F) @ np.maximum(np.abs(lower), np.abs(upper))  # (M, 3)
    Z = bound_grid(field)
    p = field.factors(Z)
    dz = (unit_coefficients(arm)[..., 0] @ p.c_zeta)  # (n, nZ)
    hi = 1.0 + np.sum(np.maximum(dz * lower[:, None], dz * upper[:, None]), axis=0)
    lo = 1.0 + np.sum(np.minimum(dz * lower[:, None], dz * upper[:, None]), axis=0)
    zmax = float(np.max(np.maximum(np.abs(hi), np.abs(lo))))
    bend = (amax[:, 1] + amax[:, 2]) @ np.abs(p.c_bend)  # (nZ,)
    twist = amax[:, 0] @ np.abs(p.c_twist)
    u = float(np.max(bend + twist))
    u = u if u_max is None else min(u, u_max)
    return max(zmax * u + float(np.max(np.abs(p.theta_rate))), 1e-12)


# ---------------------------------------------------------------------------------------------
# the public strains


def check_physical(zeta: np.ndarray) -> None:
    """Reject ``zeta_hat <= 0`` (docs/physics.md Sec. 3), naming how many and the worst value."""
    zeta = np.asarray(zeta)
    bad = ~(zeta > 0)
    if np.any(bad):
        raise NonPhysicalActivation(
            f"activation gives zeta_hat = {float(np.min(zeta)):.6g} <= 0 "
            f"({int(bad.sum())} of {zeta.size} values): the arm would contract to zero "
            "length; reduce the contraction (|gamma|) or the sector width"
        )


@dataclass(frozen=True)
class Strains:
    zeta_hat: np.ndarray  # (..., nZ)
    u_hat: np.ndarray  # (..., nZ, 3)


def as_coefficients(arm: Arm, gamma, coefficients) -> np.ndarray:
    """Exactly one of sector activations ``gamma`` or Fourier ``coefficients`` -> coefficients."""
    if (gamma is None) == (coefficients is None):
        raise ValueError("give exactly one of gamma (sector activations) or coefficients")
    if coefficients is None:
        return fourier_coefficients(arm, gamma)
    coefficients = np.asarray(coefficients, dtype=float)
    if coefficients.shape[-2:] != (len(arm.rings), 3):
        raise ValueError(
            f"coefficients must have shape (..., {len(arm.rings)}, 3) (a0, a1, b1 per ring), "
            f"got {coefficients.shape}"
        )
    return coefficients


def intrinsic_strains(
    arm: Arm, gamma=None, Z=None, *, coefficients=None, check: bool = True
) -> Strains:
    """Intrinsic strains for activations ``gamma (..., n_gamma)`` or Fourier ``coefficients
    (..., M, 3)`` at reference coordinates ``Z (nZ,)`` (default ``[0]``): ``zeta_hat (..., nZ)``
    and ``u_hat (..., nZ, 3)``."""
    coefficients = as_coefficients(arm, gamma, coefficients)
    field = strain_field(arm)
    Z = np.zeros(1) if Z is None else np.atleast_1d(np.asarray(Z, dtype=float))
    z = zeta_hat(field, coefficients, Z)
    if check:
        check_physical(z)
    return Strains(zeta_hat=z, u_hat=u_hat(field, coefficients, Z))


__all__ = [
    "BOUND_SAMPLES", "Factors", "NonPhysicalActivation", "StrainField", "Strains",
    "as_coefficients", "bound_grid", "box_rotation_rate_bound", "check_physical", "fiber_phase",
    "gamma_constants", "intrinsic_strains", "rotation_rate_bound", "strain_derivatives",
    "strain_field", "u_hat", "u_hat_bound", "u_hat_rate", "unit_coefficients", "zeta_hat",
    "zeta_hat_slope",
]
