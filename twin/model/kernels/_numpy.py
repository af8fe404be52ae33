"""The numpy backend of twin's kernels: the same entries, arguments and outputs as the compiled
extension (twin/model/kernels/_native.c), for where it is not built (``TWIN_KERNELS=numpy``).

Called only through :mod:`twin.model.kernels`, which has checked every argument. The schemes
are the native ones (docs/physics.md Sec. 4 and 8); the operation order is numpy's, so the
results agree with the native backend to rounding, not bit for bit, except where noted
(docs/benchmarks.md, "Kernel backends", states the bounds and tests/model/test_kernels.py
checks them):

* ``magnus``: every step's sixth-order Magnus exponent, its SE(3) exponential and left Jacobian
  at once over (rows, steps), the poses as prefix products by doubling (``log2 S`` passes
  instead of ``S`` sequential compositions; the kernel composes in order).
* ``helix_rows``: the closed form of twin/model/helix.py with :func:`twin.lie.jl_coefficients`.
* ``rest_frames`` / ``rest_joints``: every sum written element by element in the kernel's
  order (no BLAS), so the two agree to the last bit where ``sqrt``, ``sin`` and ``cos`` do.
* the statics (:mod:`twin.model.kernels._numpy_statics`).
"""

from __future__ import annotations

import numpy as np

from twin.lie import (
    cross,
    jl_coefficients,
    quat_rotate,
    quat_to_matrix,
    se3_compose,
    se3_exp_quat,
)
from twin.model.kernels._numpy_statics import (  # noqa: F401 - entries of this backend
    statics_batch,
    statics_condense,
    statics_continuation,
    statics_modes,
    statics_newton,
    statics_tangents,
)

#: What ``twin --version`` reports of this backend.
ISA = "numpy"
#: Rows per block of a threaded batch (twin/model/magnus.py splits on whole blocks).
LANES = 32
#: (rows x steps x (1 + directions)) per slice of :func:`magnus`: its temporaries (about 60
#: arrays of that size) stay within a few MB.
SLICE_ELEMENTS = 1 << 14

# ---------------------------------------------------------------------------------------------
# the Magnus integrator (twin/model/magnus.py states the scheme)


def _bracket(p, q):
    """Lie bracket for the right-invariant form ``g' = g xi``: ``[q, p]`` of component-first
    se(3) twists ``(6, ...)`` (rotation first)."""
    return np.concatenate([cross(q[:3], p[:3], axis=0),
                           cross(q[:3], p[3:], axis=0) - cross(p[:3], q[3:], axis=0)])


def _parts(xi, h):
    """``a1, a2, a3`` of twists at the three Gauss nodes ``xi (6, ..., 3)``."""
    A1, A2, A3 = xi[..., 0], xi[..., 1], xi[..., 2]
    return h * A2, (np.sqrt(15) / 3) * h * (A3 - A1), (10 / 3) * h * (A3 - 2 * A2 + A1)


def magnus_exponent(xi, h, dxi=None):
    """``Omega (6, ...)`` of the twists at the Gauss nodes ``xi (6, ..., 3)`` and, with
    ``dxi (6, n, ..., 3)``, its derivatives ``(6, n, ...)`` (twin/model/magnus.py)."""
    a1, a2, a3 = _parts(xi, h)
    c1 = _bracket(a1, a2)
    c2 = -_bracket(a1, 2 * a3 + c1) / 60
    p, q = -20 * a1 - a3 + c1, a2 + c2
    omega = a1 + a3 / 12 + _bracket(p, q) / 240
    if dxi is None:
        return omega, None
    b1, b2, b3 = _parts(dxi, h)
    A1, A2, A3, C1 = (x[:, None] for x in (a1, a2, a3, c1))  # broadcast over the directions
    dc1 = _bracket(b1, A2) + _bracket(A1, b2)
    dc2 = -(_bracket(b1, 2 * A3 + C1) + _bracket(A1, 2 * b3 + dc1)) / 60
    domega = b1 + b3 / 12 + (_bracket(-20 * b1 - b3 + dc1, q[:, None])
                             + _bracket(p[:, None], b2 + dc2)) / 240
    return omega, domega


def left_jacobian(omega, d):
    """``J_l(Omega) dOmega`` for component-first twists ``omega (6, ...)``, ``d (6, n, ...)``:
    ``(J dw, J dv + Q dw)`` with ``J = I + b W + c W^2`` and Barfoot & Furgale's ``Q``, written
    as nested cross products (``W x = w x x``, ``V x = v x x``)."""
    w, v = omega[:3, None], omega[3:, None]
    dw, dv = d[:3], d[3:]
    _, b, c, dd, e = jl_coefficients(np.sum(omega[:3] * omega[:3], axis=0))
    b, c, dd, e = (x[None] for x in (b, c, dd, e))

    def W(x):
        return cross(w, x, axis=0)

    def V(x):
        return cross(v, x, axis=0)

    def J(x):
        Wx = W(x)
        return x + b * Wx + c * W(Wx)

    Wd = W(dw)
    WWd = W(Wd)
    VWd = V(Wd)
    WVd = W(V(dw))
    WVWd = W(VWd)
    Q = (0.5 * V(dw) + c * (WVd + VWd + WVWd) + dd * (W(WVd) + V(WWd) - 3 * WVWd)
         + e * (W(V(WWd)) + W(WVWd)))
    return np.concatenate([J(dw), J(dv) + Q])


def se3_adjoint(q, p, eta):
    """``Ad_(q, p) eta`` for component-first poses ``q (4, ...)``, ``p (3, ...)`` and twists
    ``eta (6, n, ...)``: ``(R w, p x R w + R v)``."""
    Rw = quat_rotate(q[:, None], eta[:3])
    return np.concatenate([Rw, cross(p[:, None], Rw, axis=0) + quat_rotate(q[:, None], eta[3:])])


def se3_prefix(q, p):
    """Inclusive prefix products of poses along the last axis by doubling (Hillis-Steele)."""
    d, n = 1, q.shape[-1]
    while d < n:
        q2, p2 = se3_compose(q[..., :-d], p[..., :-d], q[..., d:], p[..., d:])
        q = np.concatenate([q[..., :d], q2], -1)
        p = np.concatenate([p[..., :d], p2], -1)
        d *= 2
    return q, p


def _affine(basis, x, start: float = 0.0):
    """``start + sum_j basis[..., j] x[:, j]`` summed left to right, ``(..., K), (B, K) ->
    (B, ...)``: each row's own sequence of operations (a BLAS product may round a row
    differently in another batch size), the native kernel's order."""
    out = np.full((len(x),) + basis.shape[:-1], start)
    for j in range(basis.shape[-1]):
        out += basis[..., j] * x[:, j].reshape((-1,) + (1,) * (basis.ndim - 1))
    return out


def _magnus_slice(coef, ub, zs, h, rec, du, dz):
    """Poses (and tangents) of the rows ``coef (b, K)`` at the outputs ``rec``: ``r (b, nout,
    3)``, ``D (b, nout, 3, 3)``, ``eta_w``, ``eta_v (b, nout, 3, n)`` (None without ``du``)."""
    B = len(coef)
    S = len(h)
    # u_hat and zeta_hat are affine in the coefficients, at every Gauss node
    u = np.moveaxis(_affine(ub, coef), 3, 0)  # (3 components, B, S, 3 nodes)
    z = 1.0 + _affine(zs, coef)  # (B, S, 3)
    xi = np.zeros((6, B, S, 3))
    xi[:3] = u * z
    xi[5] = z
    dxi = None
    if du is not None:  # dxi = (dzeta u + zeta du, dzeta e3) along each direction
        dz_ = np.moveaxis(dz, -1, 0)[:, None]  # (n, 1, S, 3)
        du_ = np.moveaxis(du, (2, 3), (0, 1))[:, :, None]  # (3, n, 1, S, 3)
        n = du.shape[-1]
        dxi = np.zeros((6, n, B, S, 3))
        dxi[:3] = dz_ * u[:, None] + z * du_
        dxi[5] = dz_
    omega, domega = magnus_exponent(xi, h, dxi)  # (6, B, S), (6, n, B, S)
    q, p = se3_exp_quat(omega)
    q, p = se3_prefix(q, p)  # the pose after k + 1 steps
    ident_q = np.zeros((4, B, 1))
    ident_q[0] = 1.0
    q = np.concatenate([ident_q, q], -1)  # the pose after k steps, k = 0..S
    p = np.concatenate([np.zeros((3, B, 1)), p], -1)
    r = np.moveaxis(p[..., rec], 0, -1)
    D = quat_to_matrix(q[..., rec])
    if domega is None:
        return r, D, None, None
    # eta(P_K) = sum_(k <= K) Ad_(P_(k-1)) eta_k: each step's variation moved to the world
    eta = left_jacobian(omega, domega)  # (6, n, B, S)
    moved = se3_adjoint(q[..., :-1], p[..., :-1], eta)
    total = np.concatenate([np.zeros(moved.shape[:-1] + (1,)), np.cumsum(moved, axis=-1)], -1)
    eta = np.moveaxis(total[..., rec], (0, 1), (-2, -1))  # (B, nout, 6, n)
    return r, D, eta[..., :3, :], eta[..., 3:, :]


def magnus(coef, ub, zs, h, rec, r, D, du, dz, ew, ev, K, n, row0, row1, variant):
    """Rows ``[row0, row1)`` of the Magnus kernel (twin/model/kernels/_native.c's header states
    the arguments); ``variant`` is the native SIMD choice and means nothing here."""
    tangent = du is not None
    per = max(1, SLICE_ELEMENTS // max(1, len(h) * (1 + (n if tangent else 0))))
    for s in range(row0, row1, per):
        sl = slice(s, min(row1, s + per))
        out = _magnus_slice(coef[sl], ub, zs, h, rec, du if tangent else None, dz)
        r[sl], D[sl] = out[0], out[1]
        if tangent:
            ew[sl], ev[sl] = out[2], out[3]


# ---------------------------------------------------------------------------------------------
# the closed-form helix (twin/model/helix.py states it)


def helix_rows(x, U0, dzeta, k, Z, ck, sk, r, D, z, u0, co, Je3, u, row0, row1, frames,
               variant=0):
    """Rows ``[row0, row1)`` of the one-rate helix: the outputs of _native.c's ``helix_rows``
    (``co = (a, b, c, d, e)`` and ``Je3`` when ``u0`` is given, the strains when ``u`` is) and
    its count of rows with ``!(zeta > 0)``; ``variant`` is the native build's (ignored)."""
    sl = slice(row0, row1)
    x = x[sl]
    zi = _affine(dzeta, x, 1.0)  # the kernel's sums: 1 + dzeta . x, U0 x, left to right
    ui = _affine(U0, x)
    bad = int(np.count_nonzero(~(zi > 0)))
    if u is not None:  # the strains turn rigidly with the fiber phase k Z (_helix_core.h)
        u[sl, :, 0] = ck * ui[:, 0, None] - sk * ui[:, 1, None]
        u[sl, :, 1] = sk * ui[:, 0, None] + ck * ui[:, 1, None]
        u[sl, :, 2] = ui[:, 2, None]
    w = zi[:, None] * ui
    w[:, 2] += k
    t2 = (Z * Z) * (w * w).sum(axis=-1)[:, None]  # (b, nZ)
    a, b, c, d, e = jl_coefficients(t2)
    # W e3 = (w1, -w0, 0), W^2 = w w^T - |w|^2 I with the diagonal -(w_j^2 + w_k^2)
    s2 = w * w
    We3 = np.stack([w[:, 1], -w[:, 0], np.zeros(len(w))], axis=-1)
    V = w[:, :, None] * w[:, None, :]
    V[:, 0, 0] = -(s2[:, 1] + s2[:, 2])
    V[:, 1, 1] = -(s2[:, 0] + s2[:, 2])
    V[:, 2, 2] = -(s2[:, 0] + s2[:, 1])
    je3 = (b * Z)[..., None] * We3[:, None] + (c * Z * Z)[..., None] * V[:, None, :, 2]
    je3[..., 2] += 1.0
    r[sl] = (zi[:, None] * Z)[..., None] * je3
    z[sl] = zi
    if u0 is not None:
        u0[sl] = ui
        for i, v in enumerate((a, b, c, d, e)):
            co[i, sl] = v
        Je3[sl] = je3
    W = np.zeros((len(w), 3, 3))
    W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    W[:, 1, 0], W[:, 2, 0], W[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    RE = (a * Z)[..., None, None] * W[:, None] + (b * Z * Z)[..., None, None] * V[:, None]
    RE[..., [0, 1, 2], [0, 1, 2]] += 1.0
    if not frames:
        D[sl] = RE[..., 2]
        return bad
    D[sl, :, :, 0] = RE[..., 0] * ck[:, None] - RE[..., 1] * sk[:, None]
    D[sl, :, :, 1] = RE[..., 0] * sk[:, None] + RE[..., 1] * ck[:, None]
    D[sl, :, :, 2] = RE[..., 2]
    return bad


def affine_rows(x, basis, start, out, row0, row1):
    """Rows ``[row0, row1)`` of ``out = start + x basis^T`` in _native.c's order (``_affine``)."""
    sl = slice(row0, row1)
    out[sl] = _affine(basis, x[sl], start)


def exp_coefficients(t2: float):
    """``(cos(t/2), sin(t/2)/t, b, c, d, e)`` of ``t^2`` (the native kernel's series and closed
    forms; here :func:`twin.lie.jl_coefficients`'s)."""
    a, b, c, d, e = (float(v) for v in jl_coefficients(np.array(float(t2))))
    t = np.sqrt(t2)
    ch = float(np.cos(t / 2))
    s = float(np.sin(t / 2) / t) if t2 > 0 else 0.5
    return ch, s, b, c, d, e


# ---------------------------------------------------------------------------------------------
# the twin's rest geometry (twin/sim/rest.py states it): _native.c's sums, element by element


def _mat3_mul(A, B):
    """``A B`` of ``(..., 3, 3)`` stacks as ``(a0 b0 + a1 b1) + a2 b2``: the kernel's order."""
    return ((A[..., :, 0, None] * B[..., None, 0, :] + A[..., :, 1, None] * B[..., None, 1, :])
            + A[..., :, 2, None] * B[..., None, 2, :])


def _dot3(a, b):
    return (a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]) + a[..., 2] * b[..., 2]


def rest_frames(N, nodes, D, lengths, frames, w, s, c):
    """Chords, body frames and the joint logs' parts (_native.c ``rest_frames``); returns the
    smallest cosine between a mid-frame's ``d3`` and its chord."""
    Dm = D[1::2]
    t = nodes[1:] - nodes[:-1]
    lengths[:] = np.sqrt(_dot3(t, t))
    t = t / lengths[:, None]
    a = Dm[:, :, 2]
    v0 = a[:, 1] * t[:, 2] - a[:, 2] * t[:, 1]
    v1 = a[:, 2] * t[:, 0] - a[:, 0] * t[:, 2]
    v2 = a[:, 0] * t[:, 1] - a[:, 1] * t[:, 0]
    cc = _dot3(a, t)
    V = np.zeros((N, 3, 3))
    V[:, 0, 1], V[:, 0, 2], V[:, 1, 2] = -v2, v1, -v0
    V[:, 1, 0], V[:, 2, 0], V[:, 2, 1] = v2, -v1, v0
    # a reversed chord (cc = -1) divides by zero, silently as in the C: the caller refuses it
    # from the returned smallest cosine
    with np.errstate(divide="ignore", invalid="ignore"):
        R = (np.eye(3) + V) + _mat3_mul(V, V) / (1 + cc)[:, None, None]
    frames[:] = _mat3_mul(R, Dm)
    parents = np.concatenate([np.eye(3)[None], frames])
    children = np.concatenate([frames, D[-1:]])
    Q = _mat3_mul(np.swapaxes(parents, -1, -2), children)
    w[:, 0] = 0.5 * (Q[:, 2, 1] - Q[:, 1, 2])
    w[:, 1] = 0.5 * (Q[:, 0, 2] - Q[:, 2, 0])
    w[:, 2] = 0.5 * (Q[:, 1, 0] - Q[:, 0, 1])
    s[:] = np.sqrt(_dot3(w, w))
    c[:] = 0.5 * (((Q[:, 0, 0] + Q[:, 1, 1]) + Q[:, 2, 2]) - 1.0)
    return float(min(1.0, cc.min())) if N else 1.0


def rest_joints(n, w, s, th, phi, axes, slide, quat):
    """Joint rotation vectors, mid-frame axes, slides and quaternions (_native.c
    ``rest_joints``)."""
    small = s < 1e-6
    f = np.where(small, 1.0 + th * th / 6.0, th / np.where(small, 1.0, s))
    phi[:] = f[:, None] * w
    x = -0.5 * phi
    t2 = _dot3(x, x)
    nz = t2 != 0
    t = np.sqrt(t2)
    co = np.cos(t)
    a = np.sin(t) / np.where(nz, t, 1.0)
    b = (1.0 - co) / np.where(nz, t2, 1.0)
    R = (b[:, None] * x)[:, :, None] * x[:, None, :]
    ax = a[:, None] * x
    R[:, 0, 1] -= ax[:, 2]
    R[:, 1, 0] += ax[:, 2]
    R[:, 0, 2] += ax[:, 1]
    R[:, 2, 0] -= ax[:, 1]
    R[:, 1, 2] -= ax[:, 0]
    R[:, 2, 1] += ax[:, 0]
    for i in range(3):
        R[:, i, i] += co
    axes[:] = np.swapaxes(R, -1, -2)
    slide[:] = axes[:, 2]
    q2 = _dot3(phi, phi)
    qs = q2 < 1e-8
    ts = np.sqrt(np.where(qs, 1.0, q2))
    sh = np.where(qs, 0.5 - q2 / 48, np.sin(ts / 2) / ts)
    quat[:, 0] = np.cos(np.sqrt(q2) / 2)
    quat[:, 1:] = sh[:, None] * phi
