"""Rotations and rigid motions: the one SO(3) / SE(3) / quaternion kit every stage uses.

Arrays are batch-first, ``(..., 3)`` vectors and ``(..., 3, 3)`` matrices, except where a
function says *component-first*: the Magnus kernel (:mod:`twin.model.magnus`) keeps its
twists, quaternions and translations as ``(6, ...)``, ``(4, ...)``, ``(3, ...)`` so that every
component is one contiguous array over the whole batch.

Every map is analytic in its arguments (Taylor series below a small angle instead of
``0 / 0`` guards, comparisons on the real part only), so complex-step derivatives
(``Im f(x + i h v) / h``, :mod:`twin.model.statics`) are exact to rounding through the
identity. Quaternions are ``(w, x, y, z)``, MuJoCo's order.
"""

from __future__ import annotations

from math import factorial

import numpy as np

#: ``t^2`` below which :func:`rodrigues` uses its series (exact to ~1e-19 there).
SMALL_ANGLE2 = 1e-3
#: ``t^2`` below which the SE(3) left-Jacobian coefficients use their series (< 1e-16).
_JL_SERIES_BELOW = 1.0
_SERIES_ABC = (np.array([(-1.0) ** j / factorial(2 * j + 1) for j in range(10)]),
               np.array([(-1.0) ** j / factorial(2 * j + 2) for j in range(10)]),
               np.array([(-1.0) ** j / factorial(2 * j + 3) for j in range(10)]))
# d(t) = (t^2/2 + cos t - 1)/t^4, e(t) = (2t - 3 sin t + t cos t)/(2 t^5) (Barfoot & Furgale 2014)
_SERIES_D = np.array([(-1.0) ** j / factorial(2 * j + 4) for j in range(9)])
_SERIES_E = np.array([0.5 * (-1.0) ** j * (1 / factorial(2 * j + 4) - 3 / factorial(2 * j + 5))
                      for j in range(9)])
#: all five series (a, b, c, d, e) as one (5, 10) matrix times powers of t^2
SERIES_MATRIX = np.stack([*_SERIES_ABC, np.pad(_SERIES_D, (0, 1)), np.pad(_SERIES_E, (0, 1))])
SERIES_POWERS = np.arange(10)[:, None]


def polyval(terms: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``sum_k terms[k] x^k`` by Horner's rule."""
    out = np.zeros_like(x)
    for c in terms[::-1]:
        out = out * x + c
    return out


# ---------------------------------------------------------------------------------------------
# vectors and skew matrices


def cross(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    """``a x b`` with the components along ``axis`` (-1: batch-first, 0: component-first).

    Written out component by component: ``np.cross`` costs more per call and conjugates
    nothing, which the complex step needs."""
    if axis == -1:
        a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
        b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    elif axis == 0:
        a0, a1, a2 = a
        b0, b1, b2 = b
    else:
        a0, a1, a2 = np.moveaxis(a, axis, 0)
        b0, b1, b2 = np.moveaxis(b, axis, 0)
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=axis)


def hat(x: np.ndarray) -> np.ndarray:
    """``[x]_x``: ``(..., 3) -> (..., 3, 3)`` with ``[x]_x y = x cross y``."""
    x = np.asarray(x)
    out = np.zeros(x.shape + (3,), dtype=x.dtype)  # entry by entry: 4x cheaper than stacks
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -x[..., 2], x[..., 1], -x[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = x[..., 2], -x[..., 1], x[..., 0]
    return out


def vee(A: np.ndarray) -> np.ndarray:
    """Axial vector of the skew part of ``A (..., 3, 3)`` (the inverse of :func:`hat`)."""
    return 0.5 * np.stack([A[..., 2, 1] - A[..., 1, 2], A[..., 0, 2] - A[..., 2, 0],
                           A[..., 1, 0] - A[..., 0, 1]], axis=-1)


# ---------------------------------------------------------------------------------------------
# SO(3)


def rodrigues(t2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sin t / t``, ``(1 - cos t)/t^2``, ``(t - sin t)/t^3`` as functions of ``t^2 (...)``
    (series below :data:`SMALL_ANGLE2`)."""
    small = np.real(t2) < SMALL_ANGLE2
    ts = np.sqrt(np.where(small, 1.0, t2))
    s2 = np.where(small, t2, 0.0)
    sin_t, cos_t = np.sin(ts), np.cos(ts)
    a = np.where(small, 1 - s2 / 6 * (1 - s2 / 20 * (1 - s2 / 42)), sin_t / ts)
    b = np.where(small, 0.5 - s2 / 24 * (1 - s2 / 30 * (1 - s2 / 56)), (1 - cos_t) / ts**2)
    c = np.where(small, 1 / 6 - s2 / 120 * (1 - s2 / 42 * (1 - s2 / 72)), (ts - sin_t) / ts**3)
    return a, b, c


def rodrigues_of(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`rodrigues` of ``t = |x|`` for ``x (..., 3)``, shaped ``(..., 1, 1)`` for matrices."""
    return tuple(c[..., None, None] for c in rodrigues(np.sum(x * x, axis=-1)))


def exp_so3(x: np.ndarray) -> np.ndarray:
    """``exp([x]_x) = cos t I + (sin t / t) [x]_x + ((1 - cos t) / t^2) x x^T``, ``t = |x|``,
    ``(..., 3) -> (..., 3, 3)`` (Rodrigues).

    Real input guards only exact zeros: ``(1 - cos t)/t^2`` loses relative accuracy at tiny
    angles, but it multiplies ``x x^T ~ t^2``, so the absolute error in ``R`` stays at rounding.
    Complex input (the complex step) takes the series of :func:`rodrigues` below
    :data:`SMALL_ANGLE2`, with ``cos t = 1 - b t^2`` in both branches, so it stays analytic."""
    t2 = np.einsum("...i,...i->...", x, x)
    if np.iscomplexobj(x):
        a, b, _ = rodrigues(t2)
        c = 1.0 - b * t2
    else:
        nz = t2 != 0
        t = np.sqrt(t2)
        c = np.cos(t)
        a = np.sin(t) / np.where(nz, t, 1.0)
        b = (1.0 - c) / np.where(nz, t2, 1.0)
    # c I + a [x]_x + b x x^T, assembled in place (fewer temporaries than hat() and stacking)
    R = (b[..., None] * x)[..., :, None] * x[..., None, :]
    ax = a[..., None] * x
    R[..., 0, 1] -= ax[..., 2]
    R[..., 1, 0] += ax[..., 2]
    R[..., 0, 2] += ax[..., 1]
    R[..., 2, 0] -= ax[..., 1]
    R[..., 1, 2] -= ax[..., 0]
    R[..., 2, 1] += ax[..., 0]
    R.reshape(*R.shape[:-2], 9)[..., ::4] += c[..., None]
    return R


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of ``R (..., 3, 3)`` (real, angle below pi): ``atan2`` of the skew part
    and the trace, accurate at every angle (``arccos`` of the trace loses half the digits near
    the identity)."""
    w = vee(R)
    s = np.sqrt(np.einsum("...i,...i->...", w, w))
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    th = np.arctan2(s, c)
    small = s < 1e-6
    factor = np.where(small, 1.0 + th * th / 6.0, th / np.where(small, 1.0, s))
    return factor[..., None] * w


def rot_z(angle: np.ndarray) -> np.ndarray:
    """Rotation ``R_e3(angle)``, ``(...) -> (..., 3, 3)``."""
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def align_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vector ``a`` onto unit ``b``: ``(..., 3) -> (..., 3, 3)``.

    ``R = I + [v]_x + [v]_x^2 / (1 + c)`` with ``v = a x b``, ``c = a . b``; requires ``c > -1``.
    """
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    if np.any(c <= -1 + 1e-12):
        raise ValueError("align_rotation: vectors are antiparallel")
    V = hat(v)
    return np.eye(3) + V + (V @ V) / (1 + c)[..., None, None]


def frame_with_z(z) -> np.ndarray:
    """A right-handed orthonormal frame (columns) whose third axis is the direction of ``z``."""
    z = np.asarray(z, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def prefix_products(M: np.ndarray, *, left: bool = False) -> np.ndarray:
    """Inclusive prefix products along axis -3 of ``(..., S, k, k)``, by doubling (Hillis-Steele,
    ``log2(S)`` batched matmuls instead of ``S`` Python-level ones).

    ``left=False``: ``P_n = M_1 M_2 ... M_n`` (a chain of body-frame steps); ``left=True``:
    ``P_n = M_n ... M_2 M_1`` (left-accumulated, e.g. transposed frames)."""
    P = M.copy() if left else M
    d, n = 1, M.shape[-3]
    while d < n:
        if left:
            P[..., d:, :, :] = P[..., d:, :, :] @ P[..., :-d, :, :]
        else:
            P = np.concatenate([P[..., :d, :, :], P[..., :-d, :, :] @ P[..., d:, :, :]], axis=-3)
        d *= 2
    return P


# ---------------------------------------------------------------------------------------------
# SE(3)


def exp_se3(omega: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Homogeneous ``(..., 4, 4)`` exponential of the twist ``(omega, v)``."""
    a, b, c = rodrigues_of(omega)
    X = hat(omega)
    XX = X @ X
    out = np.zeros(omega.shape[:-1] + (4, 4), dtype=np.result_type(omega, v))
    out[..., :3, :3] = np.eye(3) + a * X + b * XX
    out[..., :3, 3] = np.einsum("...ij,...j->...i", np.eye(3) + b * X + c * XX, v)
    out[..., 3, 3] = 1.0
    return out


def jl_coefficients(t2: np.ndarray) -> list[np.ndarray]:
    """``a, b, c`` (:func:`rodrigues`) and ``d, e`` of the SE(3) left Jacobian as functions of
    ``t^2`` (series below 1, where the closed forms cancel)."""
    small = np.real(t2) < _JL_SERIES_BELOW
    ts2 = np.where(small, 1.0, t2)
    t = np.sqrt(ts2)
    st, ct = np.sin(t), np.cos(t)
    s2 = np.where(small, t2, 0.0)
    big = (st / t, (1 - ct) / ts2, (t - st) / (ts2 * t), (0.5 - (1 - ct) / ts2) / ts2,
           (2 * t - 3 * st + t * ct) / (2 * ts2 * ts2 * t))
    series = (*_SERIES_ABC, _SERIES_D, _SERIES_E)
    return [np.where(small, polyval(s, s2), f) for s, f in zip(series, big, strict=True)]


def se3_left_jacobian(omega: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blocks of the SE(3) left Jacobian of the twist ``(omega, v)``, each ``(..., 3, 3)``.

    ``exp(X + dX) exp(-X) = exp(J_l(X) dX) + O(dX^2)`` with, in ``(omega, v)`` order,
    ``J_l = [[J, 0], [Q, J]]``: ``J`` the SO(3) left Jacobian of ``omega`` and
    ``Q = 1/2 V + c (W V + V W + W V W) + d (W W V + V W W - 3 W V W)
    + e (W V W W + W W V W)`` with ``W = [omega]_x``, ``V = [v]_x`` (Barfoot & Furgale 2014).
    """
    _, b, c, d, e = (x[..., None, None] for x in jl_coefficients(np.sum(omega * omega, -1)))
    W = hat(omega)
    V = hat(v)
    WW = W @ W
    WV = W @ V
    VW = V @ W
    WVW = WV @ W
    J = np.eye(3) + b * W + c * WW
    Q = (0.5 * V + c * (WV + VW + WVW) + d * (WW @ V + VW @ W - 3 * WVW)
         + e * (WVW @ W + W @ WVW))
    return J, Q


# ---------------------------------------------------------------------------------------------
# quaternions


def quat_from_rotvec(phi: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of ``exp([phi]_x)``: ``(..., 3) -> (..., 4)``."""
    phi = np.asarray(phi)
    t2 = np.sum(phi * phi, axis=-1)
    small = np.real(t2) < 1e-8
    ts = np.sqrt(np.where(small, 1.0, t2))
    s = np.where(small, 0.5 - t2 / 48, np.sin(ts / 2) / ts)  # sin(t/2)/t
    return np.concatenate([np.cos(np.sqrt(t2) / 2)[..., None], s[..., None] * phi], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` of unit quaternions, component-first ``q (4, ...)`` (a
    single ``(4,)`` quaternion gives ``(3, 3)``)."""
    w, x, y, z = q
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R(q) v`` for component-first unit quaternions ``q (4, ...)`` and vectors ``v (3, ...)``
    (``v + 2 w (u x v) + 2 u x (u x v)``, ``u`` the vector part)."""
    u = q[1:]
    t = 2.0 * cross(u, v, axis=0)
    return v + q[0] * t + cross(u, t, axis=0)


def se3_compose(qa, pa, qb, pb):
    """``(qa, pa) (qb, pb)`` of rigid motions as component-first unit quaternions ``(4, ...)``
    and translations ``(3, ...)``: rotation ``qa qb``, translation ``pa + R(qa) pb``."""
    aw, ax, ay, az = qa
    bw, bx, by, bz = qb
    q = np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                  aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])
    u = qa[1:]
    t = 2.0 * cross(u, pb, axis=0)
    return q, pa + pb + aw * t + cross(u, t, axis=0)


def se3_exp_quat(omega: np.ndarray):
    """SE(3) exponential of component-first twists ``(6, ...)`` (rotation first) as a unit
    quaternion ``(4, ...)`` and a translation ``(3, ...)``."""
    w, v = omega[:3], omega[3:]
    t2 = np.sum(w * w, axis=0)
    _, b, c = rodrigues(t2)
    small = np.real(t2) < SMALL_ANGLE2
    ts = np.sqrt(np.where(small, 1.0, t2))
    half = np.where(small, 0.5 - t2 / 48 * (1 - t2 / 80), np.sin(ts / 2) / ts)  # sin(t/2)/t
    q = np.concatenate([np.cos(np.sqrt(t2) / 2)[None], half * w])
    wv = cross(w, v, axis=0)
    return q, v + b * wv + c * cross(w, wv, axis=0)


__all__ = ["SMALL_ANGLE2", "align_rotation", "cross", "exp_se3", "exp_so3", "frame_with_z",
           "hat", "jl_coefficients", "log_so3", "polyval", "prefix_products",
           "quat_from_rotvec", "quat_rotate", "quat_to_matrix", "rodrigues", "rodrigues_of",
           "rot_z", "se3_compose", "se3_exp_quat", "se3_left_jacobian", "vee"]
