"""Slow, obvious references the fast code of twin is checked against (used by the tests and
by the scripts in scripts/). Nothing here is fast or clever on purpose.

* :func:`shape_ivp`: the intrinsic shape, paper Eq. 1 (docs/physics.md Sec. 4), integrated by a
  tight general-purpose ODE solver on the strains of :func:`twin.intrinsic_strains`.
* :func:`helix_blocks`: the closed-form helix of :mod:`twin.model.helix` and its spatial
  tangent ``eta_j = Z J_l(Z Xi) dXi_j``, written with the 6x6 SE(3) blocks at every ``Z``.
* :func:`helix_numpy`: the closed-form helix values as numpy computed them before
  :mod:`twin.model.helix` compiled them (the benchmark's baseline).
* :func:`magnus_numpy`: the sixth-order Magnus integrator and its tangent map of
  :mod:`twin.model.magnus` in plain numpy, organised differently from both backends (each
  interval's steps multiplied pairwise, the intervals by a doubling scan; the exponent and left
  Jacobian are the numpy backend's): the package's implementation before the kernel, kept as
  a reference (scripts/bench_forward.py).
* ``statics_*_numpy``: the loaded statics' residual, transfer matrices, Newton, load
  continuation, Jacobi test and condensed system (docs/physics.md Sec. 8) of the kernels'
  numpy backend (twin/model/kernels/_numpy_statics.py, where the numpy solver that preceded
  the compiled kernel now lives), adapted to the package's grids; the complex-step
  sensitivity.
* :func:`rest_geometry_reference`: the twin's rest geometry (:func:`twin.sim.rest.rest_geometry`,
  compiled there) composed of :mod:`twin.lie` as twin/sim/rest.py had it before the kernel.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp

from twin.lie import (
    exp_se3,
    exp_so3,
    hat,
    jl_coefficients,
    log_so3,
    quat_to_matrix,
    rot_z,
    se3_compose,
    se3_exp_quat,
    se3_left_jacobian,
    vee,
)
from twin.model.kernels import _numpy_statics as _np_statics
from twin.model.kernels._numpy import left_jacobian, magnus_exponent, se3_adjoint, se3_prefix
from twin.model.magnus import GAUSS, STEP_ROTATION, step_grid
from twin.model.statics import Perturbation, RodFields, Sensitivity, StaticsResult
from twin.model.statics.grid import Grid, Stages, build_grid, eval_field, fine_abscissae
from twin.model.statics.report import failure_message
from twin.model.statics.sensitivity import sensitivity_from_jacobians
from twin.model.statics.solve import Evaluation, StaticsError
from twin.model.statics.stability import Conjugate
from twin.model.strains import (
    intrinsic_strains,
    rotation_rate_bound,
    strain_field,
    u_hat,
    unit_coefficients,
    zeta_hat,
    zeta_hat_slope,
)
from twin.spec.loads import Loads

_E3 = np.array([0.0, 0.0, 1.0])
#: Gauss nodes per chunk of :func:`magnus_numpy`'s batch: temporaries stay in cache.
CHUNK_ELEMENTS = 1 << 15



def shape_ivp(arm, gamma, Z, *, rtol: float = 1e-13, atol: float = 1e-14):
    """Centerline ``(nZ, 3)`` and frames ``(nZ, 3, 3)`` of one activation at sorted ``Z``:
    ``r' = zeta_hat d3``, ``D' = zeta_hat D [u_hat]_x`` by DOP853."""
    gamma = np.asarray(gamma, dtype=float)
    Z = np.asarray(Z, dtype=float)

    def rhs(z, y):
        st = intrinsic_strains(arm, gamma, [z])
        zh = st.zeta_hat[0]
        D = y[3:].reshape(3, 3)
        return np.concatenate([zh * D[:, 2], (zh * D @ hat(st.u_hat[0])).ravel()])

    y0 = np.concatenate([np.zeros(3), np.eye(3).ravel()])
    sol = solve_ivp(rhs, (0.0, Z[-1]), y0, t_eval=Z, method="DOP853", rtol=rtol, atol=atol)
    return sol.y[:3].T, sol.y[3:].T.reshape(-1, 3, 3)


def helix_blocks(arm, gamma, Z):
    """The closed-form helix of one activation and its derivatives with respect to ``Gamma``:
    ``r (nZ, 3)``, ``D (nZ, 3, 3)``, ``eta_w``, ``eta_v (nZ, 3, n)`` (spatial tangent;
    ``dr = eta_v + eta_w x r``)."""
    field = strain_field(arm)
    k = float(field.k[0])
    gamma = np.asarray(gamma, dtype=float)
    F = unit_coefficients(arm)  # (n, M, 3)
    coef = np.tensordot(gamma, F, axes=1)  # (M, 3)
    z = 1.0 + float(zeta_hat_slope(field, coef, [0.0])[0])
    dzeta = zeta_hat_slope(field, F, [0.0])[:, 0]  # (n,)
    u0 = u_hat(field, coef, np.zeros(1))[0]  # (3,)
    dU0 = u_hat(field, F, np.zeros(1))[:, 0, :]  # (n, 3)
    w = z * u0 + k * _E3
    dw = dzeta[:, None] * u0 + z * dU0  # (n, 3)
    phi = Z[:, None] * w  # (nZ, 3)
    rho = (z * Z)[:, None] * _E3
    g = exp_se3(phi, rho)
    r = g[:, :3, 3]
    D = g[:, :3, :3] @ rot_z(-k * Z)
    J, Q = se3_left_jacobian(phi, rho)
    eta_w = Z[:, None, None] * (J @ dw.T)
    eta_v = Z[:, None, None] * (J[:, :, 2:3] * dzeta + Q @ dw.T)
    return r, D, eta_w, eta_v

# ---------------------------------------------------------------------------------------------
# the Magnus integrator in numpy (twin/model/magnus.py states the scheme)


# the scheme's pieces are the numpy backend's (one piece of code per idea); what this file adds
# is the pairwise product of each interval's steps and the doubling scan over intervals
_exponent = magnus_exponent
_left_jacobian = left_jacobian
_adjoint = se3_adjoint
_prefix = se3_prefix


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


def magnus_numpy(field, coef, Z, *, max_step=None, directions=None):
    """:func:`twin.model.magnus.magnus` in numpy (same arguments, same outputs, the same
    discrete map up to rounding): the steps of an interval multiplied pairwise (``log2 m``
    array operations), the intervals by a doubling scan, the exponential and the left
    Jacobian by :mod:`twin.lie`."""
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
def _node_basis(field, zg_bytes: bytes) -> np.ndarray:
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


# ---------------------------------------------------------------------------------------------
# the closed-form helix values in numpy (twin/model/helix.py; compiled there)


def helix_numpy(constants, x, Z, *, frames: bool = True):
    """``r (B, nZ, 3)`` and ``D (B, nZ, 3, 3)`` (``frames=False``: ``d3``) of
    :func:`twin.model.helix.helix` for inputs ``x (B, n)``, as the package computed them before
    the kernel: 3x3 matrices ``W``, ``W^2`` per activation, over slices of 8192 elements."""
    U0, dzeta, k = constants
    x = np.asarray(x, dtype=float)
    Z = np.asarray(Z, dtype=float)
    chunk = max(1, (1 << 13) // len(Z))
    parts = [_helix_slice(U0, dzeta, k, x[s:s + chunk], Z, frames)
             for s in range(0, len(x), chunk)]
    return tuple(np.concatenate(p) for p in zip(*parts, strict=True))


def _helix_slice(U0, dzeta, k, x, Z, frames):
    z = 1.0 + x @ dzeta
    w = z[:, None] * (x @ U0.T)
    w[:, 2] += k
    W = hat(w)
    WW = W @ W
    a, b, c = jl_coefficients((Z * Z) * np.sum(w * w, axis=-1)[:, None])[:3]
    We3, WWe3 = W[:, None, :, 2], WW[:, None, :, 2]
    Je3 = (b * Z)[..., None] * We3 + (c * Z * Z)[..., None] * WWe3
    Je3[..., 2] += 1.0
    r = (z[:, None] * Z)[..., None] * Je3
    if not frames:
        D = (a * Z)[..., None] * We3 + (b * Z * Z)[..., None] * WWe3
        D[..., 2] += 1.0
        return r, D
    RE = (a * Z)[..., None, None] * W[:, None] + (b * Z * Z)[..., None, None] * WW[:, None]
    RE[..., [0, 1, 2], [0, 1, 2]] += 1.0
    ck, sk = np.cos(k * Z)[:, None], np.sin(k * Z)[:, None]
    D = np.stack([RE[..., 0] * ck - RE[..., 1] * sk, RE[..., 0] * sk + RE[..., 1] * ck,
                  RE[..., 2]], axis=-1)
    return r, D




# ---------------------------------------------------------------------------------------------
# the loaded statics in numpy: the numpy backend of the kernels (twin/model/kernels/
# _numpy_statics.py, where the formulation the compiled kernel was checked against now lives),
# adapted to the package's Grid, so tests/model/test_statics_kernel.py and
# scripts/bench_statics.py can set it against the native kernel on the same grids.

_NEUTRAL = _np_statics.NEUTRAL


def _np_grid(grid: Grid):
    return _np_statics._grid(grid.packed, grid.params)


def _evaluation(g, lam, D, m) -> Evaluation:
    ev = _np_statics._evaluate(g, lam, D, m)
    T = (_np_statics._transfer(g, *ev.mid, lam) if np.isfinite(ev.merit)
         else np.full((g.n, 6, 6), np.nan))
    return Evaluation(T, ev.c, ev.tip, ev.dr, ev.de, ev.residual, ev.merit)


def statics_intrinsic_numpy(grid: Grid, base_frame: np.ndarray):
    """Unloaded RKMK4 solution (the numpy backend's prefix product of interval rotations)."""
    return _np_statics._intrinsic(_np_grid(grid), np.asarray(base_frame, dtype=float))


def statics_transfer_approx_numpy(D, m, st: Stages, lam, h: float, extensible: bool) -> np.ndarray:
    """Interval transfer matrices ``exp(h A)`` (cubic Taylor) at the midpoint states ``(D, m)``
    (Eq. 8.10)."""
    g = _np_statics._Grid(len(D), float(h), 1.0, 1.0, np.zeros(3), bool(extensible),
                          _np_statics._Stages(st.zh, st.uh, st.ik, st.ik0, st.nw))
    return _np_statics._transfer(g, D, m, lam)


def statics_evaluate_numpy(grid: Grid, lam: float, D: np.ndarray, m: np.ndarray) -> Evaluation:
    with np.errstate(all="ignore"):
        return _evaluation(_np_grid(grid), lam, D, m)


def statics_newton_numpy(grid: Grid, lam: float, D: np.ndarray, m: np.ndarray, tol: float,
                         max_iter: int):
    """Newton with backtracking: ``(ok, D, m, ev, iterations, best_residual)``."""
    g = _np_grid(grid)
    with np.errstate(all="ignore"):
        r = _np_statics._newton(g, lam, D, m, tol, max_iter)
        return r.ok, r.D, r.m, _evaluation(g, lam, r.D, r.m), r.iterations, r.best


def statics_continuation_numpy(grid, frame, conservative, load_steps, tol, max_iter,
                               max_halvings, max_load_steps, cuts: int = 5):
    """Load continuation from the unloaded rod to the full loads (the numpy backend's, with
    its Jacobi test when ``conservative``): ``(D, m, ev, unstable_modes, iterations,
    accepted_steps, lost_stability)``; StaticsError when it gives up."""
    g = _np_grid(grid)
    opts = (load_steps, tol, max_iter, max_halvings, max_load_steps, cuts, bool(conservative))
    with np.errstate(all="ignore"):
        out = _np_statics._continuation(g, np.asarray(frame, dtype=float), opts)
    status, unstable, _, iterations, accepted, lost, lam, lam_new, best, last_it, acc = out
    if status:
        why = {1: f"increment halved {max_halvings} times",
               2: f"{max_load_steps} load increments attempted",
               3: "a transfer matrix became singular"}[status]
        raise StaticsError(failure_message(grid, lam, lam_new, best, last_it, why, tol),
                           load_factor=lam, residual=best)
    ev = _evaluation(g, 1.0, acc.D, acc.m)
    return (acc.D, acc.m, ev, unstable if conservative else None, iterations, accepted,
            bool(lost))


def statics_jacobi_frames_numpy(T: np.ndarray, D: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``(n+1, 6, 3)`` Jacobi frames ``[X_q; X_p]`` at the nodes in canonical coordinates
    (unscaled: see twin/model/statics/stability.py)."""
    return _np_statics._modes(T, D, m, np.ones((len(T) + 1, 3)), 1.0)[2]


def statics_conjugate_points_numpy(T: np.ndarray, D: np.ndarray, m: np.ndarray,
                                   stiffness: np.ndarray | None = None,
                                   length: float = 1.0) -> Conjugate:
    """The Jacobi conjugate-point test of the numpy backend (docs/physics.md Sec. 8.5)."""
    n = len(T)
    K = (np.ones((n + 1, 3)) if stiffness is None
         else np.broadcast_to(np.asarray(stiffness, dtype=float), (n + 1, 3)))
    count, neutral, X, forward = _np_statics._modes(T, D, m, K, 1.0 if stiffness is None
                                                    else float(length))
    return Conjugate(count, neutral, np.nonzero(forward)[0], X)


# the RKMK4 map in numpy (real or complex: the complex step of statics_sensitivity_numpy)

def statics_stage_view_numpy(fine: np.ndarray) -> np.ndarray:
    """(2n+1, ...) values at nodes/midpoints -> (3, n, ...) (start, mid, end) per interval."""
    return np.stack([fine[0:-1:2], fine[1::2], fine[2::2]])


# the RKMK4 map's pieces are the numpy backend's (twin/model/kernels/_numpy_statics.py)
statics_dexpinv_numpy = _np_statics._dexpinv
statics_rhs_numpy = _np_statics._rhs
statics_rkmk_step_numpy = _np_statics.rkmk_step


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


def statics_perturbed_batch_numpy(D: np.ndarray, m: np.ndarray):
    """Inputs for the complex step in the 6 node directions: right rotations, then moments."""
    n = len(D)
    DB = np.empty((6, n, 3, 3), dtype=complex)
    DB[:3] = D[None] + (1j * _CS) * (D[None] @ _GENERATORS[:, None])
    DB[3:] = D[None]
    mB = np.empty((6, n, 3), dtype=complex)
    mB[:] = m[None]
    mB[3:] += (1j * _CS) * np.eye(3)[:, None, :]
    return DB, mB


def statics_sensitivity_numpy(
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
            zh[:, 6 + j] += (1j * _CS) * statics_stage_view_numpy(dz)
        if pert.u_hat is not None:
            du = eval_field(pert.u_hat, fine, (3,), "u_hat (perturbation)")
            uh[:, 6 + j] += (1j * _CS) * statics_stage_view_numpy(du)
        # n(Z) = tip_force + tip_net_mass g + g W(Z) is linear in the loads.
        dn_fine = (pert.tip_force + loads.tip_net_mass * pert.gravity)[None] + (
            grid.W_fine[:, None] * pert.gravity[None]
        )
        nw[:, 6 + j] += (1j * _CS) * statics_stage_view_numpy(dn_fine)
        dn_nodes[j] = dn_fine[::2]
        dm_tip[:, j] = pert.tip_moment
    stages = Stages(zh=zh, uh=uh, ik=st.ik, ik0=st.ik0, nw=nw)

    DB = np.empty((B, n_steps, 3, 3), dtype=complex)
    mB = np.empty((B, n_steps, 3), dtype=complex)
    DB[:6], mB[:6] = statics_perturbed_batch_numpy(D[:-1], m[:-1])
    DB[6:] = D[None, :-1]
    mB[6:] = m[None, :-1]
    Dn, mn, dr = statics_rkmk_step_numpy(DB, mB, stages, 1.0, grid.h, grid.extensible)[:3]
    D_end = Dn[0].real
    eta = vee(np.swapaxes(D_end, -1, -2)[None] @ Dn.imag) / _CS  # (B, n, 3)
    J = np.concatenate([eta, mn.imag / _CS], axis=-1).transpose(1, 2, 0)  # (n, 6, B)
    Rj = (dr.imag / _CS).transpose(1, 2, 0)  # (n, 3, B)

    # the Jacobians are this reference's (complex step); what is made of them is the package's
    return sensitivity_from_jacobians(J, Rj, D, dm_tip, dn_nodes,
                                      condense=statics_condense_numpy)


def statics_condense_numpy(T: np.ndarray, c: np.ndarray, tip_target: np.ndarray) -> np.ndarray:
    """The condensed multiple-shooting system for ``q`` right-hand sides (the numpy backend's
    prefix products of the augmented maps); LinAlgError when singular."""
    try:
        return _np_statics._condense(T, c, tip_target)
    except ArithmeticError as exc:
        raise np.linalg.LinAlgError(str(exc)) from None


def rest_geometry_reference(r, D):
    """:func:`twin.sim.rest.rest_geometry` in numpy on :mod:`twin.lie`: lengths, frames,
    body quaternions, hinge axes, slide axes of the chain through ``r, D (2N+1, ...)``."""
    from twin.lie import align_rotation, quat_from_rotvec

    nodes, D_mid, tip_frame = r[0::2], D[1::2], D[-1]
    chord = np.diff(nodes, axis=0)
    lengths = np.linalg.norm(chord, axis=-1)
    t = chord / lengths[:, None]
    frames = align_rotation(D_mid[..., 2], t) @ D_mid
    parents = np.concatenate([np.eye(3)[None], frames], axis=0)
    children = np.concatenate([frames, tip_frame[None]], axis=0)
    phi = log_so3(np.swapaxes(parents, -1, -2) @ children)
    hinge_axes = np.swapaxes(exp_so3(-0.5 * phi), -1, -2)
    return lengths, frames, quat_from_rotvec(phi), hinge_axes, hinge_axes[:, 2].copy()


__all__ = ["helix_blocks", "helix_numpy", "magnus_numpy", "rest_geometry_reference", "shape_ivp",
           "statics_condense_numpy", "statics_conjugate_points_numpy",
           "statics_continuation_numpy", "statics_evaluate_numpy", "statics_intrinsic_numpy",
           "statics_jacobi_frames_numpy", "statics_newton_numpy", "statics_rkmk_step_numpy",
           "statics_sensitivity_numpy", "statics_transfer_approx_numpy"]
