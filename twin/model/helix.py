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

(``E = [e3]_x``; ``d, e`` the left-Jacobian coefficients). :func:`helix` evaluates all of it for
any batch: the strains, ``W``, ``W^2`` and the coefficients as numpy arrays, the centerline and
frames from them entry by entry in C (twin/model/_kernels.c, ``helix_assemble``: numpy's
operations in numpy's order, so the shapes are bit for bit those of the array formula, which
tests/reference.py keeps as ``helix_numpy``; recorded runs replay bitwise), the derivatives as
numpy arrays. tests/reference.py also holds the slow obvious version (6x6 blocks at every
``Z``) it is checked against. :func:`helix_tip` is the scalar fast path of one activation's tip
(a controller's inner loop).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from twin.lie import SERIES_MATRIX, SERIES_POWERS
from twin.model.activation import model_input
from twin.model.magnus import _kernels  # the compiled kernels (imported there, or a build hint)
from twin.model.strains import (
    check_physical,
    gamma_constants,
    strain_field,
    u_hat,
)
from twin.spec.arm import Arm

_SERIES_BELOW = 1.0  # t^2 below which the five coefficients come from their series
#: Activations x output points per slice of a batch: the temporaries of a 1e5-activation
#: batch would otherwise spill from the cache and run several times slower (measured).
CHUNK_ELEMENTS = 1 << 13


def _coefficients(t2: np.ndarray, count: int) -> np.ndarray:
    """``a, b, c, d, e`` (the first ``count``) of ``t^2 (...)``: closed forms, and the series
    (one matrix product) where ``t^2 < 1``."""
    small = t2 < _SERIES_BELOW
    any_small = bool(small.any())
    ts2 = np.where(small, 1.0, t2) if any_small else t2
    t = np.sqrt(ts2)
    st, ct = np.sin(t), np.cos(t)
    out = np.empty((count,) + t2.shape)
    out[0] = st / t
    omc = (1 - ct) / ts2
    out[1] = omc
    out[2] = (t - st) / (ts2 * t)
    if count > 3:
        out[3] = (0.5 - omc) / ts2
        out[4] = (2 * t - 3 * st + t * ct) / (2 * ts2 * ts2 * t)
    if any_small:  # a, b, c by one product whatever count is: the same bits with d, e or not
        powers = t2[small][None, :] ** SERIES_POWERS
        out[:3, small] = SERIES_MATRIX[:3] @ powers
        if count > 3:
            out[3:count, small] = SERIES_MATRIX[3:count] @ powers
    return out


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


def helix(constants, x, Z, *, jac: bool = False, frames: bool = True,
          slice_rows: int | None = None):
    """The closed-form shape for inputs ``x (..., n)`` at ``Z (nZ,)``.

    ``constants = (U0 (3, n), dzeta (n,), k)`` (:func:`~twin.model.strains.gamma_constants`
    for activations, :func:`coefficient_constants` for coefficients). Returns ``r (..., nZ, 3)``,
    the frames ``D (..., nZ, 3, 3)`` (columns ``d1 d2 d3``; ``frames=False``: only
    ``d3 (..., nZ, 3)``), ``zeta_hat (...)`` and, with ``jac``, ``dr`` and ``dtheta``
    ``(..., nZ, 3, n)`` (else None). ``slice_rows`` evaluates the batch in slices of that
    many activations, written into the outputs (:func:`rows_per_slice`: the temporaries stay in
    cache; numpy's matrix products may round a row differently in another slice, so a caller
    keeps its slicing). The values are the same with and without ``jac``, bit for bit. No
    checks: the solvers' inner loop.
    """
    U0, dzeta, k = constants
    x = np.asarray(x, dtype=float)
    Z = np.ascontiguousarray(Z, dtype=float)
    batch, n = x.shape[:-1], x.shape[-1]
    x = x.reshape(-1, n)
    B, nZ = x.shape[0], len(Z)
    out = (np.empty((B, nZ, 3)), np.empty((B, nZ, 3, 3) if frames else (B, nZ, 3)),
           np.empty(B), np.empty((B, nZ, 3, n)) if jac else None,
           np.empty((B, nZ, 3, n)) if jac else None)
    rot = (np.ascontiguousarray(np.cos(k * Z)), np.ascontiguousarray(np.sin(k * Z)))
    chunk = max(1, B if slice_rows is None else int(slice_rows))
    for s in range(0, B, chunk):
        sl = slice(s, s + chunk)
        _slice(U0, dzeta, k, x[sl], Z, rot, jac, [None if o is None else o[sl] for o in out])
    shape = batch + (nZ,)
    r, D, z, dr, dtheta = out
    return (r.reshape(shape + (3,)), D.reshape(shape + D.shape[2:]), z.reshape(batch),
            None if dr is None else dr.reshape(shape + (3, n)),
            None if dtheta is None else dtheta.reshape(shape + (3, n)))


def rows_per_slice(nZ: int) -> int:
    """Activations per slice of a large batch at ``nZ`` points (:data:`CHUNK_ELEMENTS`)."""
    return max(1, CHUNK_ELEMENTS // max(1, nZ))


def _slice(U0, dzeta, k, x, Z, rot, jac, out):
    """One slice of :func:`helix`, written into ``out = [r, D, z, dr, dtheta]``. The strains,
    ``W``, ``W^2`` and the coefficients are numpy as they always were; the centerline and the
    frames are assembled from them entry by entry in C (``_kernels.helix_assemble``: the same
    operations as numpy's array expressions, so the same bits, without their temporaries)."""
    r, D, zo = out[0], out[1], out[2]
    z = 1.0 + x @ dzeta  # (B,)
    zo[...] = z
    u0 = x @ U0.T  # (B, 3)
    w = z[:, None] * u0
    w[:, 2] += k
    W = np.zeros(w.shape + (3,))
    W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    W[:, 1, 0], W[:, 2, 0], W[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    WW = W @ W
    w2 = w * w  # |w|^2 summed in numpy's order for a short axis, as np.sum did
    t2 = (Z * Z) * ((w2[:, 0] + w2[:, 1]) + w2[:, 2])[:, None]  # (B, nZ)
    trig = not jac and not np.any(t2 < _SERIES_BELOW)
    if trig:  # _coefficients' closed forms, their divisions done in C (the same operations)
        co = np.empty((4,) + t2.shape)
        co[0] = t2
        np.sqrt(t2, out=co[1])
        np.sin(co[1], out=co[2])
        np.cos(co[1], out=co[3])
    else:
        co = _coefficients(t2, 5 if jac else 3)
    Je3 = np.empty(r.shape) if jac else None
    # r = zeta Z J(Z w) e3, J e3 = e3 + b Z W e3 + c Z^2 W^2 e3, exp(Z W) = I + a Z W + b Z^2 W^2
    _kernels.helix_assemble(z, W, WW, co, Z, rot[0], rot[1], r, D, Je3, trig)
    if jac:
        _derivatives(U0, dzeta, z, u0, W, co, Z, Je3, r, out[3], out[4])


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


def helix_tip(arm: Arm, gamma) -> np.ndarray:
    """Tip ``r(L) (3,)`` of one activation ``gamma (n,)`` in plain floats (~7 us instead of the
    ~50 us of numpy's per-call overhead): the module's closed form with ``x = L w``,
    ``r(L) = zeta_hat L (e3 + b (x cross e3) + c x cross (x cross e3))``. Raises
    :class:`~twin.model.strains.NonPhysicalActivation` for ``zeta_hat <= 0``."""
    U0, dzeta, k = gamma_constants(arm)
    gl = model_input(arm, np.asarray(gamma, dtype=float)).tolist()
    z = 1.0 + sum(d * v for d, v in zip(dzeta.tolist(), gl, strict=True))
    if not z > 0:
        check_physical(np.array(z))
    L = arm.length
    x0, x1, x2 = (L * z * sum(u * v for u, v in zip(row, gl, strict=True)) for row in U0.tolist())
    x2 += L * k
    t2 = x0 * x0 + x1 * x1 + x2 * x2
    if t2 < 1e-3:
        b = 0.5 - t2 / 24 * (1 - t2 / 30 * (1 - t2 / 56))
        c = 1 / 6 - t2 / 120 * (1 - t2 / 42 * (1 - t2 / 72))
    else:
        t = math.sqrt(t2)
        b, c = (1 - math.cos(t)) / t2, (t - math.sin(t)) / (t2 * t)
    # x cross e3 = (x1, -x0, 0); x cross (x cross e3) = (x0 x2, x1 x2, -(x0^2 + x1^2))
    s = z * L
    return np.array([s * (b * x1 + c * x0 * x2), s * (-b * x0 + c * x1 * x2),
                     s * (1.0 - c * (x0 * x0 + x1 * x1))])


__all__ = ["CHUNK_ELEMENTS", "coefficient_constants", "helix", "helix_tip",
           "rows_per_slice"]
