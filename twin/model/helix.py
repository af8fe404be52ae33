"""The closed-form intrinsic shape of a uniform arm whose rings share one helix rate
(docs/physics.md Sec. 4, paper Eq. 1), with its exact derivatives.

When every ring has the same helix rate ``k``, the body strains rotate rigidly about ``d3`` at
rate ``k``. With ``w = zeta_hat u_hat(0) + k e3`` the frame ``E = D R_e3(k Z)`` obeys
``E' = E [w]_x``, so, with ``W = [w]_x`` and the angle ``t = Z |w|``,

    D(Z) = exp(Z W) R_e3(-k Z),     r(Z) = zeta_hat Z J(Z w) e3,
    exp(Z W) = I + a Z W + b Z^2 W^2,       J(Z w) = I + b Z W + c Z^2 W^2,

with ``a, b, c`` the Rodrigues coefficients of ``t`` (:func:`twin.lie.jl_coefficients`). The
strains are affine in the inputs ``x`` (the activations ``Gamma``, or the Fourier coefficients):
``zeta_hat = 1 + dzeta . x``, ``u_hat(0) = U0 x``, so ``dw_j = zeta_hat U0_j + u_hat(0) dzeta_j``
and, with the SE(3) left Jacobian of ``Z (w, zeta_hat e3)``,

    dtheta_j = Z dw_j + b Z^2 W dw_j + c Z^3 W^2 dw_j                 (d d_i = dtheta x d_i)
    dr_j     = v_j + dtheta_j x r,   v_j = Z dzeta_j J e3 + Z Q dw_j,
    Z Q dw   = zeta_hat (Z^2/2 E dw + c Z^3 (W E + E W) dw + c Z^4 W E W dw
               + d Z^4 (W W E + E W W - 3 W E W) dw + e Z^5 (W E W W + W W E W) dw)

(``E = [e3]_x``; ``d, e`` the left-Jacobian coefficients). :func:`helix` evaluates it for any
batch: the values (strains, ``w``, the coefficients, centerline and frames) row by row in one
kernel (:func:`twin.model.kernels.helix_rows`, compiled or numpy, with the Magnus kernel's
series of the coefficients below ``t = 1``), the derivatives from the kernel's coefficients in
numpy. tests/reference.py holds the numpy array formula the kernel replaced (``helix_numpy``)
and the slow obvious version (6x6 blocks at every ``Z``) it is checked against.
:func:`helix_shape` is :func:`helix` with the strains ``u_hat(Z)`` and the ``zeta_hat <= 0``
count from the same kernel pass (the batch path of
:func:`~twin.model.kinematics.intrinsic_shape`). :func:`helix_tip` is the same kernel on one
activation without the batch's set-up (a controller's inner loop).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from twin.lie import hat
from twin.model import kernels
from twin.model.activation import activation_shift
from twin.model.magnus import map_rows
from twin.model.strains import (
    check_physical,
    gamma_constants,
    strain_field,
    u_hat,
)
from twin.spec.arm import Arm

#: Activations x output points per slice of a batch with derivatives: the temporaries of a
#: 1e5-activation batch would otherwise spill from the cache and run several times slower
#: (measured).
CHUNK_ELEMENTS = 1 << 13


@lru_cache(maxsize=256)
def coefficient_constants(arm: Arm) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`~twin.model.strains.gamma_constants` in the space of the Fourier coefficients
    ``(M, 3)`` flattened to ``3 M`` inputs."""
    field = strain_field(arm)
    M = len(arm.rings)
    basis = np.eye(3 * M).reshape(3 * M, M, 3)
    U0 = u_hat(field, basis, np.zeros(1))[:, 0, :].T.copy()
    dzeta = basis[..., 0] @ field.c_zeta
    for a in (U0, dzeta):
        a.setflags(write=False)
    return U0, dzeta, float(field.k[0])


def _cross_e3(v):
    """``e3 x v`` for ``v (..., 3, n)`` (columns are vectors)."""
    out = np.zeros_like(v)
    out[..., 0, :] = -v[..., 1, :]
    out[..., 1, :] = v[..., 0, :]
    return out


class HelixShape(NamedTuple):
    """:func:`helix_shape`'s outputs; the first five are :func:`helix`'s, in its order."""

    r: np.ndarray  # (..., nZ, 3) centerline
    D: np.ndarray  # (..., nZ, 3, 3) frames (frames=False: d3 (..., nZ, 3))
    zeta_hat: np.ndarray  # (...) the stretch (constant along a uniform arm)
    dr: np.ndarray | None  # (..., nZ, 3, n) with jac
    dtheta: np.ndarray | None  # (..., nZ, 3, n) with jac
    u_hat: np.ndarray | None  # (..., nZ, 3) the strains (docs/physics.md Eqs. 4-6), or None
    nonphysical: int  # how many rows have zeta_hat <= 0 (or NaN)


def helix(constants, x, Z, *, jac: bool = False, frames: bool = True,
          slice_rows: int | None = None, threads: int | None = None):
    """The closed-form shape for inputs ``x (..., n)`` at ``Z (nZ,)``.

    ``constants = (U0 (3, n), dzeta (n,), k)`` (:func:`~twin.model.strains.gamma_constants`
    for activations, :func:`coefficient_constants` for coefficients). Returns ``r (..., nZ, 3)``,
    the frames ``D (..., nZ, 3, 3)`` (columns ``d1 d2 d3``; ``frames=False``: only
    ``d3 (..., nZ, 3)``), ``zeta_hat (...)`` and, with ``jac``, ``dr`` and ``dtheta``
    ``(..., nZ, 3, n)`` (else None). The values are the kernel's (``kernels.helix_rows``), row by
    row, so they do not depend on the batch, its split across ``threads`` (default
    :func:`~twin.model.magnus.default_threads` for a large batch) or ``jac``, bit for bit. The
    derivatives are numpy, over slices of ``slice_rows`` activations (:func:`rows_per_slice`:
    their temporaries stay in cache; numpy's matrix products may round a row differently in
    another slice, so a caller keeps its slicing). No checks: the solvers' inner loop.
    """
    return tuple(helix_shape(constants, x, Z, jac=jac, frames=frames, strains=False,
                             slice_rows=slice_rows, threads=threads))[:5]


def helix_shape(constants, x, Z, *, jac: bool = False, frames: bool = True,
                strains: bool = True, slice_rows: int | None = None,
                threads: int | None = None) -> HelixShape:
    """:func:`helix` and, in the same kernel pass (``strains``), the strains ``u_hat (..., nZ,
    3)`` at ``Z`` and the count of rows with ``zeta_hat <= 0``: the batch path of
    :func:`~twin.model.kinematics.intrinsic_shape`, which then needs no numpy temporaries of
    the Fourier coefficients. With one helix rate ``k`` the bending strains turn rigidly with
    the fiber phase ``k Z`` (docs/physics.md Eqs. 4-6): with ``u = u_hat(0) = U0 x`` and
    ``ck, sk = cos, sin (k Z)``, ``u_hat(Z) = (ck u1 - sk u2, sk u1 + ck u2, u3)``. They equal
    :func:`~twin.model.strains.u_hat` to rounding (the same affine map summed in another order:
    tests/model/test_batch_strains.py); ``zeta_hat`` is the kernel's ``1 + dzeta . x``, the
    stretch ``r`` was computed with. Every output of a row is its own sequence of operations,
    independent of the batch, its split and ``threads``."""
    U0, dzeta, k = constants
    x = np.asarray(x, dtype=float)
    Z = np.ascontiguousarray(Z, dtype=float)
    batch, n = x.shape[:-1], x.shape[-1]
    x = np.ascontiguousarray(x.reshape(-1, n))
    B, nZ = x.shape[0], len(Z)
    out = (np.empty((B, nZ, 3)), np.empty((B, nZ, 3, 3) if frames else (B, nZ, 3)),
           np.empty(B), np.empty((B, nZ, 3, n)) if jac else None,
           np.empty((B, nZ, 3, n)) if jac else None)
    u = np.empty((B, nZ, 3)) if strains else None
    rot = (np.ascontiguousarray(np.cos(k * Z)), np.ascontiguousarray(np.sin(k * Z)))
    r, D, z, dr, dtheta = out
    if jac:
        chunk = max(1, B if slice_rows is None else int(slice_rows))
        bad = 0
        for s in range(0, B, chunk):
            sl = slice(s, s + chunk)
            bad += _slice_with_derivatives(U0, dzeta, k, x[sl], Z, rot, [o[sl] for o in out],
                                           None if u is None else u[sl])
    else:
        bad = sum(map_rows(lambda sl: kernels.helix_rows(
            x, U0, dzeta, k, Z, *rot, r, D, z, None, None, None, sl.start, sl.stop, u=u),
            B, threads))
    shape = batch + (nZ,)
    return HelixShape(r.reshape(shape + (3,)), D.reshape(shape + D.shape[2:]), z.reshape(batch),
                      None if dr is None else dr.reshape(shape + (3, n)),
                      None if dtheta is None else dtheta.reshape(shape + (3, n)),
                      None if u is None else u.reshape(shape + (3,)), int(bad))


def rows_per_slice(nZ: int) -> int:
    """Activations per slice of a large batch at ``nZ`` points (:data:`CHUNK_ELEMENTS`)."""
    return max(1, CHUNK_ELEMENTS // max(1, nZ))


def _slice_with_derivatives(U0, dzeta, k, x, Z, rot, out, u=None) -> int:
    """One slice of :func:`helix` with derivatives, written into ``out = [r, D, z, dr,
    dtheta]`` (and the strains into ``u``): the values and the coefficients ``a .. e`` from the
    kernel, the derivatives from them in numpy; returns the kernel's count of rows with
    ``zeta_hat <= 0``."""
    r, D, z = out[0], out[1], out[2]
    B, nZ = len(x), len(Z)
    u0, co, Je3 = np.empty((B, 3)), np.empty((5, B, nZ)), np.empty((B, nZ, 3))
    bad = kernels.helix_rows(x, U0, dzeta, k, Z, *rot, r, D, z, u0, co, Je3, 0, B, u=u)
    w = z[:, None] * u0  # the kernel's w = zeta u0 + k e3, the same two roundings
    w[:, 2] += k
    _derivatives(U0, dzeta, z, u0, hat(w), co, Z, Je3, r, out[3], out[4])
    return bad


def _derivatives(U0, dzeta, z, u0, W, co, Z, Je3, r, dr_out, dtheta_out):
    """``dr`` and ``dtheta`` of one slice (module docstring), written into the outputs."""
    n = len(dzeta)
    b, c, d, e = co[1], co[2], co[3], co[4]
    dw = z[:, None, None] * U0 + u0[:, :, None] * dzeta  # (B, 3, n)
    A1 = W @ dw
    A2 = W @ A1
    E0, EA1, EA2 = _cross_e3(np.stack([dw, A1, A2]))
    WE0 = W @ E0
    WEA1 = W @ EA1
    Z2 = Z * Z
    Z4 = Z2 * Z2
    B = len(z)
    # dtheta = Z dw + b Z^2 W dw + c Z^3 W^2 dw
    cz = np.empty(b.shape + (3,))
    cz[..., 0] = Z
    cz[..., 1] = b * Z2
    cz[..., 2] = c * Z2 * Z
    dtheta = (cz @ np.stack([dw, A1, A2], axis=1).reshape(B, 3, 3 * n)).reshape(B, -1, 3, n)
    # Z Q dw (module docstring) with E dw = E0, WE dw = WE0, EW dw = EA1, WEW dw = WEA1,
    # EWW dw = EA2
    rows = np.stack([E0, WE0 + EA1, WEA1, W @ WE0 + EA2, W @ EA2 + W @ WEA1],
                    axis=1).reshape(B, 5, 3 * n)
    cq = np.empty(b.shape + (5,))
    cq[..., 0] = 0.5 * Z2
    cq[..., 1] = c * Z2 * Z
    cq[..., 2] = (c - 3 * d) * Z4
    cq[..., 3] = d * Z4
    cq[..., 4] = e * Z4 * Z
    coef = z[:, None, None] * cq
    dr = (coef @ rows).reshape(B, -1, 3, n) + (Z[:, None] * Je3)[..., None] * dzeta
    dr[..., 0, :] += dtheta[..., 1, :] * r[..., 2, None] - dtheta[..., 2, :] * r[..., 1, None]
    dr[..., 1, :] += dtheta[..., 2, :] * r[..., 0, None] - dtheta[..., 0, :] * r[..., 2, None]
    dr[..., 2, :] += dtheta[..., 0, :] * r[..., 1, None] - dtheta[..., 1, :] * r[..., 0, None]
    dr_out[...] = dr
    dtheta_out[...] = dtheta


@lru_cache(maxsize=256)
def _tip_plan(arm: Arm):
    """:func:`helix_tip`'s inputs of an arm in one cache lookup (hashing an arm costs about
    as much as the kernel): ``(U0, dzeta, k, Z = [L], cos (k L), sin (k L))`` and the
    activations' offset shift (:func:`~twin.model.activation.activation_shift`)."""
    U0, dzeta, k = gamma_constants(arm)
    Z = np.array([arm.length])
    grid = (Z, np.cos(k * Z), np.sin(k * Z))
    for a in grid:
        a.setflags(write=False)
    plan = (U0, dzeta, k) + grid
    # checked once here, so that helix_tip's kernel call needs to check only the activation
    kernels.helix_rows(np.zeros((1, len(dzeta))), *plan, np.empty((1, 1, 3)),
                       np.empty((1, 1, 3)), np.empty(1))
    return plan, activation_shift(arm)


def helix_tip(arm: Arm, gamma) -> np.ndarray:
    """Tip ``r(L) (3,)`` of one activation ``gamma (n,)``: the kernel of :func:`helix` on one
    row (the same bits as the tip of any batch holding it) without the batch's set-up (~4 us;
    a controller's inner loop). Raises :class:`~twin.model.strains.NonPhysicalActivation`
    for ``zeta_hat <= 0``."""
    plan, shift = _tip_plan(arm)
    x = np.array(gamma, dtype=float, ndmin=2)  # (1, n), a copy: the caller's array untouched
    if shift is not None:  # model_input's shift, from the cached plan
        x += shift
    r, d3, z = np.empty((1, 1, 3)), np.empty((1, 1, 3)), np.empty(1)
    kernels.helix_tip_row(x, plan, r, d3, z)
    if not z[0] > 0:
        check_physical(z)
    return r[0, 0]


__all__ = ["CHUNK_ELEMENTS", "HelixShape", "coefficient_constants", "helix", "helix_shape",
           "helix_tip", "rows_per_slice"]
