"""The sixth-order Magnus integrator of the intrinsic shape (docs/physics.md Sec. 4, paper
Eq. 1), with its exact tangent map: one integrator for the forward model and for the solvers'
Jacobians.

The pose ``g = [[D, r], [0, 1]]`` obeys ``g' = g xi(Z)`` on SE(3) with the body twist
``xi = (zeta_hat u_hat, zeta_hat e3)``. Each step of length ``h`` is ``exp(Omega)`` with the
sixth-order Magnus exponent on three Gauss nodes (Blanes, Casas & Ros 2000; the brackets are
reversed because ``g' = g xi`` is right-invariant)::

    a1 = h A2,  a2 = sqrt(15)/3 h (A3 - A1),  a3 = 10/3 h (A3 - 2 A2 + A1)
    c1 = [a1, a2],  c2 = -[a1, 2 a3 + c1] / 60
    Omega = a1 + a3/12 + [-20 a1 - a3 + c1, a2 + c2] / 240

so centerline and frames share one high-order step and the frames stay exactly orthonormal
(quaternions). Steps: every output interval is split into the same number ``m`` of equal steps
of at most ``max_step`` (default :data:`STEP_ROTATION` radians of body rotation per step, from
:func:`~twin.model.strains.rotation_rate_bound`), so one array holds them all; a tapered arm's
profile nodes are output points too (the radii's second derivative may jump there), which keeps
the order six. The steps of an interval are multiplied pairwise (``log2 m`` array operations),
the intervals by a doubling scan (``log2`` of their number).

Tangent map (``directions``): the strains are affine in the coefficients, so along a direction
``dc`` (e.g. a unit activation) ``dxi = (dzeta u_hat + zeta_hat du, dzeta e3)`` exactly;
``dOmega`` is the product-rule derivative of the exponent, each step's spatial variation is
``dS S^-1 = J_l(Omega) dOmega`` (SE(3) left Jacobian), a product ``A B`` varies by
``eta_A + Ad_A eta_B`` (within an interval, along the pairwise products), and the pose at the
``K``-th output point by ``sum_(k <= K) Ad_(P_(k-1)) eta_k`` (``P_k`` the poses the values
already hold). The tangent never feeds back into the values, so the shape returned with
derivatives is the shape returned without them, bit for bit, and the derivatives are those of
this discrete map (finite differences of :func:`magnus` agree to rounding). The
observed order is checked in tests/model/test_kinematics.py.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from twin.lie import cross, jl_coefficients, quat_rotate, quat_to_matrix, se3_compose, se3_exp_quat
from twin.model.strains import (
    StrainField,
    rotation_rate_bound,
    u_hat,
    zeta_hat,
    zeta_hat_slope,
)

#: Gauss nodes of one step (fractions of the step).
GAUSS = np.array([0.5 - np.sqrt(15) / 10, 0.5, 0.5 + np.sqrt(15) / 10])
#: Default body rotation per step (rad): global error ~3e-10 L on the paper's arms.
STEP_ROTATION = 0.15
#: Gauss nodes per chunk of the batch: temporaries stay in cache (measured best).
CHUNK_ELEMENTS = 1 << 15
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _bracket(p, q):
    """Lie bracket for the right-invariant form ``g' = g xi``: ``[q, p]`` of component-first
    se(3) twists ``(6, ...)`` (rotation first)."""
    return np.concatenate([cross(q[:3], p[:3], axis=0),
                           cross(q[:3], p[3:], axis=0) - cross(p[:3], q[3:], axis=0)])


def _parts(xi, h):
    """``a1, a2, a3`` of twists at the three Gauss nodes ``xi (6, ..., 3)``."""
    A1, A2, A3 = xi[..., 0], xi[..., 1], xi[..., 2]
    return h * A2, (np.sqrt(15) / 3) * h * (A3 - A1), (10 / 3) * h * (A3 - 2 * A2 + A1)


def _exponent(xi, h, dxi=None):
    """``Omega (6, ...)`` and, with ``dxi (6, n, ..., 3)``, its derivatives ``(6, n, ...)``."""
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


def _left_jacobian(omega, d):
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


def _compose(a, b):
    """``(q, p, eta)`` of the product ``A B`` (``eta`` None without directions)."""
    qa, pa, ea = a
    qb, pb, eb = b
    q, p = se3_compose(qa, pa, qb, pb)
    return q, p, None if ea is None else ea + _adjoint(qa, pa, eb)


def _identity_like(q, p, eta):
    qi = np.zeros(q.shape[:-1] + (1,))
    qi[0] = 1.0
    pi = np.zeros(p.shape[:-1] + (1,))
    ei = None if eta is None else np.zeros(eta.shape[:-1] + (1,))
    return qi, pi, ei


def _take(x, sl):
    return None if x is None else x[..., sl]


def _pairwise(q, p, eta):
    """Multiply the ``m`` steps along the last axis pairwise, in order: ``log2 m`` passes."""
    while q.shape[-1] > 1:
        if q.shape[-1] % 2:  # an identity step keeps the pairs aligned
            qi, pi, ei = _identity_like(q, p, eta)
            q, p = np.concatenate([q, qi], -1), np.concatenate([p, pi], -1)
            eta = None if eta is None else np.concatenate([eta, ei], -1)
        q, p, eta = _compose((q[..., 0::2], p[..., 0::2], _take(eta, slice(0, None, 2))),
                             (q[..., 1::2], p[..., 1::2], _take(eta, slice(1, None, 2))))
    return q[..., 0], p[..., 0], None if eta is None else eta[..., 0]


def _prefix(q, p):
    """Inclusive prefix products along the last axis by doubling (Hillis-Steele)."""
    d, n = 1, q.shape[-1]
    while d < n:
        q2, p2 = se3_compose(q[..., :-d], p[..., :-d], q[..., d:], p[..., d:])
        q = np.concatenate([q[..., :d], q2], -1)
        p = np.concatenate([p[..., :d], p2], -1)
        d *= 2
    return q, p


def _adjoint(q, p, eta):
    """``Ad_(q, p) eta`` for component-first poses ``q (4, ...)``, ``p (3, ...)`` and twists
    ``eta (6, n, ...)``: ``(R w, p x R w + R v)``."""
    Rw = quat_rotate(q[:, None], eta[:3])
    return np.concatenate([Rw, cross(p[:, None], Rw, axis=0) + quat_rotate(q[:, None], eta[3:])])


def step_grid(field: StrainField, Z: np.ndarray, h_max: float):
    """Output intervals and their steps: ``(grid (n_int+1,), keep, m)``. ``grid`` holds 0, the
    output points and (tapered arms) the profile nodes below ``Z[-1]``; ``keep`` indexes the
    outputs in it; every interval gets ``m`` equal steps of at most ``h_max``."""
    knots = [k for k in field.knots if 0 < k < Z[-1]]
    grid = np.union1d(np.concatenate([[0.0], knots]), Z)
    keep = np.searchsorted(grid, Z)
    dz = np.diff(grid)
    m = max(1, int(np.ceil(dz.max() / h_max - 1e-9))) if dz.size else 1
    return grid, keep, m


def magnus(field: StrainField, coef: np.ndarray, Z, *, max_step: float | None = None,
           directions: np.ndarray | None = None):
    """Centerline ``r (B, nZ, 3)`` and frames ``D (B, nZ, 3, 3)`` (columns ``d1 d2 d3``) of
    coefficients ``coef (B, M, 3)`` at sorted ``Z (nZ,)``; with ``directions (n, M, 3)`` also the
    spatial tangents ``eta_w``, ``eta_v (B, nZ, 3, n)`` along them (``dr = eta_v + eta_w x r``,
    ``d d_i = eta_w x d_i``). ``max_step`` bounds the step (default :data:`STEP_ROTATION` over
    :func:`~twin.model.strains.rotation_rate_bound` of the whole batch). No checks."""
    Z = np.asarray(Z, dtype=float)
    h_max = max_step if max_step is not None else STEP_ROTATION / rotation_rate_bound(field, coef)
    grid, keep, m = step_grid(field, Z, h_max)
    dz = np.diff(grid)
    nodes = grid[:-1, None] + dz[:, None] * (np.arange(m)[None, :] / m)  # (n_int, m)
    h = np.broadcast_to((dz / m)[:, None], nodes.shape)
    zg = (nodes[..., None] + h[..., None] * GAUSS).reshape(-1)  # (n_int * m * 3,)
    per = zg.size * (1 if directions is None else 1 + len(directions))
    chunk = max(1, CHUNK_ELEMENTS // max(1, per))
    basis = _node_basis(field, zg.tobytes())
    dirs = None
    if directions is not None:  # u_hat is linear, zeta_hat affine in the coefficients
        M3 = basis.shape[0]
        du = (directions.reshape(-1, M3) @ basis.reshape(M3, -1)).reshape(-1, zg.size, 3)
        dzeta = zeta_hat_slope(field, directions, zg)  # (n, nodes)
        dirs = (du, dzeta)
    out = [_chunk(field, coef[s:s + chunk], zg, h, basis, dirs)
           for s in range(0, coef.shape[0], chunk)]
    q = np.concatenate([o[0] for o in out], axis=1)[..., keep]  # (4, B, nZ)
    p = np.concatenate([o[1] for o in out], axis=1)[..., keep]
    r = np.moveaxis(p, 0, -1)
    D = quat_to_matrix(q)
    if directions is None:
        return r, D, None, None
    eta = np.concatenate([o[2] for o in out], axis=2)[..., keep]  # (6, n, B, nZ)
    eta = np.moveaxis(eta, (0, 1), (-2, -1))  # (B, nZ, 6, n)
    return r, D, eta[..., :3, :], eta[..., 3:, :]


@lru_cache(maxsize=8)
def _node_basis(field: StrainField, zg_bytes: bytes) -> np.ndarray:
    """``u_hat`` of the unit coefficients at the Gauss nodes ``(3 M, nodes, 3)``: a solver's
    evaluations all share one grid, so this is computed once per grid."""
    M = len(field.arm.rings)
    out = u_hat(field, np.eye(3 * M).reshape(-1, M, 3), np.frombuffer(zg_bytes, dtype=float))
    out.setflags(write=False)
    return out


def _chunk(field, coef, zg, h, basis, dirs):
    """Poses ``(q (4, B, n_int+1), p (3, B, n_int+1))`` at the grid points (the clamp first) and
    the tangents ``(6, n, B, n_int+1)`` for one chunk of the batch."""
    B = coef.shape[0]
    n_int, m = h.shape
    # u_hat is linear in the coefficients: one matrix product gives it at every Gauss node
    u = coef.reshape(B, -1) @ np.moveaxis(basis, -1, 1).reshape(basis.shape[0], -1)
    u = u.reshape(B, 3, n_int, m, 3).swapaxes(0, 1)  # (3, B, n_int, m, 3 Gauss nodes)
    zs = zeta_hat(field, coef, zg)
    # a uniform arm's zeta_hat is one number per activation: keep it that way (no copies)
    zs = zs[:, :1, None, None] if field.uniform else zs.reshape(B, n_int, m, 3)
    xi = np.concatenate([u * zs, np.zeros_like(u)])
    xi[5] = zs
    dxi = None
    if dirs is not None:  # dxi = (dzeta u + zeta du, dzeta e3) along each direction
        du, dzeta = dirs
        shape = (du.shape[0], n_int, m, 3)
        dz_ = dzeta.reshape(shape)[:, None]  # (n, 1, n_int, m, 3)
        du_ = np.moveaxis(du.reshape(shape + (3,)), -1, 0)[:, :, None]  # (3, n, 1, ...)
        dw = dz_ * u[:, None] + zs * du_  # (3, n, B, n_int, m, 3)
        dv = np.zeros_like(dw)
        dv[2] = dz_
        dxi = np.concatenate([dw, dv])
    omega, domega = _exponent(xi, h, dxi)  # (6, B, n_int, m), (6, n, B, n_int, m)
    q, p = se3_exp_quat(omega)
    eta = None if domega is None else _left_jacobian(omega, domega)
    q, p, eta = _pairwise(q, p, eta)  # each interval's transform, (4|3|6 n, B, n_int)
    qi, pi, ei = _identity_like(q, p, eta)  # the clamp
    q, p = _prefix(q, p)
    q, p = np.concatenate([qi, q], -1), np.concatenate([pi, p], -1)  # the poses at the grid
    if eta is None:
        return q, p, None
    # eta(P_K) = sum_(k <= K) Ad_(P_(k-1)) eta_k: each interval's variation moved to the world
    moved = _adjoint(q[..., :-1], p[..., :-1], eta)
    return q, p, np.concatenate([ei, np.cumsum(moved, axis=-1)], -1)


__all__ = ["GAUSS", "STEP_ROTATION", "magnus", "step_grid"]
