"""The loaded statics of the numpy backend (docs/physics.md Sec. 8.3-8.6): the RKMK4
multiple-shooting residual, its transfer matrices (Eq. 8.10), the condensed Newton step, Newton
with backtracking, the Jacobi conjugate-point count, the load continuation and the exact
tangents of the map: the entries of twin/model/kernels/_native.c (``statics_*``; the method in
twin/model/kernels/_statics_core.h) with the same arguments, on the same packed grid
``stage (n, 3, 11)`` (twin/model/statics/grid.py ``pack_stages``).

Every step is vectorised along the grid (no Python loop over the intervals); the tangents are
the complex step of the numpy map (exact to rounding: the step 1e-20 leaves an O(1e-40) term).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from twin.lie import cross, exp_so3, hat, log_so3, prefix_products, vee

# the kernel's status codes (_statics_core.h ST_OK ...)
ST_OK, ST_HALVINGS, ST_ATTEMPTS, ST_SINGULAR = 0, 1, 2, 3
#: twin/model/statics/stability.py _NEUTRAL (ST_NEUTRAL in the kernel)
NEUTRAL = 1.0


def _quiet(fn):
    """Far from equilibrium the trial states overflow; Newton rejects them and the caller
    reports the failure (as the native kernel, which raises no floating-point warnings)."""

    @functools.wraps(fn)
    def run(*args):
        with np.errstate(all="ignore"):
            return fn(*args)

    return run


class _Stages(NamedTuple):
    zh: np.ndarray  # (3, n)
    uh: np.ndarray  # (3, n, 3)
    ik: np.ndarray  # (3, n, 3)
    ik0: np.ndarray  # (3, n)
    nw: np.ndarray  # (3, n, 3)


class _Grid(NamedTuple):
    n: int
    h: float
    m_ref: float
    L: float
    m_tip: np.ndarray
    extensible: bool
    st: _Stages


def _grid(stage, params) -> _Grid:
    n, h, m_ref, L, m_tip, ext = params
    p = np.swapaxes(stage, 0, 1)
    st = _Stages(p[..., 0], p[..., 1:4], p[..., 4:7], p[..., 7], p[..., 8:])
    return _Grid(int(n), float(h), float(m_ref), float(L), np.array(m_tip, dtype=float),
                 bool(ext), st)


def _dexpinv(x, w):
    """``w + x cross w / 2 + x cross (x cross w) / 12`` (truncated inverse dexp, Eq. 8.9)."""
    xw = cross(x, w)
    return w + 0.5 * xw + cross(x, xw) / 12.0


def _rhs(D, m, zh, uh, ik, ik0, nw, extensible):
    """Body rate ``zeta_hat u``, ``r'``, ``m'`` and the energy density at one stage."""
    mb = np.einsum("...ji,...j->...i", D, m)  # D^T m: body components of the moment
    omega = zh[..., None] * (uh + mb * ik)
    d3 = D[..., :, 2]
    psi2 = np.einsum("...i,...i->...", mb * ik, mb)
    if extensible:
        tension = np.einsum("...i,...i->...", nw, d3)
        zeta = zh * (1.0 + tension * ik0)
        psi2 = psi2 + tension * tension * ik0
    else:
        zeta = zh
    rp = zeta[..., None] * d3
    return omega, rp, cross(nw, rp), 0.5 * zh * psi2


def rkmk_step(D, m, st: _Stages, lam, h: float, extensible: bool):
    """One RKMK4 step on every interval at once (Eqs. 8.3-8.9): ``D (..., n, 3, 3)``, ``m (...,
    n, 3)`` at the interval starts -> end ``D``, ``m``, the RK4 increments of ``r`` and of the
    elastic energy, and the midpoint (second-stage) state."""
    nw = st.nw * lam
    stage = [(st.zh[j], st.uh[j], st.ik[j], st.ik0[j], nw[j], extensible) for j in range(3)]
    w1, rp1, mp1, e1 = _rhs(D, m, *stage[0])
    k1 = h * w1
    D2, m2 = D @ exp_so3(0.5 * k1), m + (0.5 * h) * mp1
    w2, rp2, mp2, e2 = _rhs(D2, m2, *stage[1])
    k2 = h * _dexpinv(0.5 * k1, w2)
    w3, rp3, mp3, e3 = _rhs(D @ exp_so3(0.5 * k2), m + (0.5 * h) * mp2, *stage[1])
    k3 = h * _dexpinv(0.5 * k2, w3)
    w4, rp4, mp4, e4 = _rhs(D @ exp_so3(k3), m + h * mp3, *stage[2])
    k4 = h * _dexpinv(k3, w4)
    D_new = D @ exp_so3((k1 + 2.0 * (k2 + k3) + k4) / 6.0)
    m_new = m + (h / 6.0) * (mp1 + 2.0 * (mp2 + mp3) + mp4)
    dr = (h / 6.0) * (rp1 + 2.0 * (rp2 + rp3) + rp4)
    de = (h / 6.0) * (e1 + 2.0 * (e2 + e3) + e4)
    return D_new, m_new, dr, de, D2, m2


def _transfer(g: _Grid, D, m, lam) -> np.ndarray:
    """Interval transfer matrices ``exp(h A)`` (cubic Taylor) at the midpoint states (Eq. 8.10;
    _statics_core.h ``st_transfer``)."""
    st = g.st
    zh, ik, ik0, nw = st.zh[1], st.ik[1], st.ik0[1], st.nw[1] * lam
    mb = np.einsum("...ji,...j->...i", D, m)
    omega = zh[..., None] * (st.uh[1] + mb * ik)
    d1, d2, d3 = D[..., 0], D[..., 1], D[..., 2]
    n = len(D)
    A = np.zeros((n, 6, 6))
    zk = (zh[:, None] * ik)[:, :, None]
    A[:, :3, :3] = zk * hat(mb) - hat(omega)
    A[:, :3, 3:] = zk * np.swapaxes(D, -1, -2)
    B = np.zeros((n, 3, 3))  # columns of -D [e3]_x: how d3 moves under rotations about d1, d2
    if g.extensible:
        tension = np.einsum("ki,ki->k", nw, d3)
        zeta = zh * (1.0 + tension * ik0)
        c = (zh * ik0)[:, None]
        B[:, :, 0] = -zeta[:, None] * d2 - (c * np.einsum("ki,ki->k", nw, d2)[:, None]) * d3
        B[:, :, 1] = zeta[:, None] * d1 + (c * np.einsum("ki,ki->k", nw, d1)[:, None]) * d3
    else:
        B[:, :, 0] = -zh[:, None] * d2
        B[:, :, 1] = zh[:, None] * d1
    A[:, 3:, :3] = hat(nw) @ B
    hA = g.h * A
    hA2 = hA @ hA
    T = hA + 0.5 * hA2 + hA2 @ hA / 6.0
    T[:, np.arange(6), np.arange(6)] += 1.0
    return T


class _Eval(NamedTuple):
    c: np.ndarray
    tip: np.ndarray
    dr: np.ndarray
    de: np.ndarray
    mid: tuple
    residual: float
    merit: float


def _evaluate(g: _Grid, lam, D, m) -> _Eval:
    """Defects, tip error, scaled residual and merit of the state ``(D, m)`` (st_evaluate)."""
    D_end, m_end, dr, de, D2, m2 = rkmk_step(D[:-1], m[:-1], g.st, lam, g.h, g.extensible)
    c = np.concatenate([log_so3(np.swapaxes(D[1:], -1, -2) @ D_end), m_end - m[1:]], axis=-1)
    tip = lam * g.m_tip - m[-1]
    scaled = c.copy()
    scaled[:, 3:] /= g.m_ref
    stip = tip / g.m_ref
    # defects add up along the rod: their sum (an L1 norm over the grid) bounds the distance
    residual = float(max(np.max(np.sum(np.abs(scaled), axis=0)), np.max(np.abs(stip))))
    merit = float(np.sum(scaled**2) + np.sum(stip**2))
    if not np.isfinite(merit):
        residual = merit = np.inf
    return _Eval(c, tip, dr, de, (D2, m2), residual, merit)


def _condense(T, c, tip):
    """Corrections ``(n+1, 6, q)`` of the linearised multiple-shooting system (st_condense_q):
    prefix products of the augmented ``(6+q)``-square maps give every node as an affine
    function of ``mu_0``; raises ArithmeticError when the shooting Jacobian is singular."""
    n, q = len(T), c.shape[-1]
    M = np.zeros((n, 6 + q, 6 + q))
    M[:, :6, :6] = T
    M[:, :6, 6:] = c
    M[:, 6:, 6:] = np.eye(q)
    S = prefix_products(M, left=True)[:, :6, 3:]  # columns for mu_0 and the affine parts
    G = S[-1, 3:, :3]
    rhs = tip - S[-1, 3:, 3:]
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(rhs))):
        raise ArithmeticError("statics_condense: the shooting Jacobian is singular (or not "
                              "finite)")
    try:
        mu0 = np.linalg.solve(G, rhs)
    except np.linalg.LinAlgError:
        raise ArithmeticError("statics_condense: the shooting Jacobian is singular (or not "
                              "finite)") from None
    x = np.empty((n + 1, 6, q))
    x[0, :3] = 0.0
    x[0, 3:] = mu0
    x[1:] = S[:, :, :3] @ mu0 + S[:, :, 3:]
    return x


@_quiet
def statics_condense(T, c, tip, x, q):
    x[...] = _condense(T, c, tip)


class _Newton(NamedTuple):
    ok: bool
    D: np.ndarray
    m: np.ndarray
    ev: _Eval
    T: np.ndarray | None
    iterations: int
    best: float


def _newton(g: _Grid, lam, D, m, tol, max_iter) -> _Newton:
    """Newton with backtracking on the multiple-shooting residual (st_newton)."""
    ev = _evaluate(g, lam, D, m)
    history = [ev.residual]
    best = ev.residual
    it = 0
    for it in range(max_iter + 1):  # noqa: B007 - the count is returned
        if ev.residual <= tol:
            return _Newton(True, D, m, ev, _transfer(g, *ev.mid, lam), it, ev.residual)
        # healthy iterations contract by >= 100x; no 10x gain over 4 means outside the basin
        stalled = it >= 4 and history[-1] > 0.1 * history[-5]
        if it == max_iter or stalled or not np.isfinite(ev.merit):
            break
        T = _transfer(g, *ev.mid, lam)
        try:
            x = _condense(T, ev.c[:, :, None], ev.tip[:, None])[:, :, 0]
        except ArithmeticError:
            break
        alpha, found = 1.0, False
        for _ in range(6):  # backtracking on the squared residual
            D_try = D @ exp_so3(alpha * x[:, :3])
            m_try = m + alpha * x[:, 3:]
            ev_try = _evaluate(g, lam, D_try, m_try)
            if ev_try.merit < ev.merit:
                found = True
                break
            alpha *= 0.5
        if not found:
            break
        D, m, ev = D_try, m_try, ev_try
        history.append(ev.residual)
        best = min(best, ev.residual)
    T = _transfer(g, *ev.mid, lam) if np.isfinite(ev.merit) else None
    return _Newton(False, D, m, ev, T, min(it, max_iter), best)


def _write(out, D, m, ev: _Eval, T):
    Do, mo, To, co, dro, deo = out
    Do[...] = D
    mo[...] = m
    To[...] = np.nan if T is None else T
    co[...] = ev.c
    dro[...] = ev.dr
    deo[...] = ev.de


@_quiet
def statics_newton(stage, params, lam, tol, max_iter, D, m, T, c, dr, de):
    g = _grid(stage, params)
    r = _newton(g, float(lam), D.copy(), m.copy(), float(tol), int(max_iter))
    _write((D, m, T, c, dr, de), r.D, r.m, r.ev, r.T)
    return (r.ok, r.iterations, r.best, r.ev.residual, r.ev.merit, tuple(map(float, r.ev.tip)))


def _modes(T, D, m, K, L):
    """The Jacobi conjugate-point test (st_modes; twin/model/statics/stability.py states it):
    ``(count, neutral, X (n+1, 6, 3) scaled frames, forward (n, 3))``; ArithmeticError when a
    transfer matrix or a frame is singular."""
    n = len(T)
    try:
        Tinv = np.linalg.inv(T)
    except np.linalg.LinAlgError:
        raise ArithmeticError("statics_modes: a transfer matrix or a Jacobi frame is "
                              "singular") from None
    V = prefix_products(Tinv[::-1], left=True)[::-1]  # V_k = Tinv_k Tinv_{k+1} ... Tinv_{n-1}
    Y = np.empty((n + 1, 6, 3))
    Y[:n] = V[:, :, :3]
    Y[n] = 0.0
    Y[n, :3] = np.eye(3)
    mb = np.einsum("kji,kj->ki", D, m)
    X = np.empty_like(Y)
    X[:, :3] = Y[:, :3]
    X[:, 3:] = 0.5 * hat(mb) @ Y[:, :3] + np.swapaxes(D, -1, -2) @ Y[:, 3:]
    root = np.sqrt(K)[:, :, None]
    X[:, :3] *= root
    X[:, 3:] *= L / root
    if not np.all(np.isfinite(X)):
        raise ArithmeticError("statics_modes: a transfer matrix or a Jacobi frame is singular")
    Q = np.linalg.qr(X)[0]
    U = Q[:, :3] + 1j * Q[:, 3:]
    phase = np.sort(np.angle(np.linalg.eigvals(U @ np.swapaxes(U, -1, -2))), axis=-1)
    old, new = phase[1:], phase[:-1]  # walking from the tip (node k+1) to the clamp (node k)
    # neighbouring nodes' eigenvalues move little and keep their cyclic order: the best of the
    # 3 cyclic shifts (least total angular motion) pairs them
    best_cost = np.full(n, np.inf)
    move = np.zeros_like(old)
    for shift in range(3):
        d = np.angle(np.exp(1j * (np.roll(new, shift, axis=-1) - old)))
        cost = np.abs(d).sum(axis=-1)
        better = cost < best_cost
        best_cost = np.where(better, cost, best_cost)
        move = np.where(better[:, None], d, move)
    end = old + move
    forward = end > np.pi
    backward = end <= -np.pi
    # a crossing in the last interval that ends barely past -1 at the clamp is a neutral mode
    at_clamp = forward[0] & (end[0] - np.pi < (NEUTRAL / n) * np.abs(move[0]))
    forward[0] &= ~at_clamp
    count = int(np.sum(forward)) - int(np.sum(backward))
    return max(count, 0), int(np.sum(at_clamp)), X, forward


@_quiet
def statics_modes(T, D, m, K, L, X, forward):
    count, neutral, Xs, fw = _modes(T, D, m, K, float(L))
    if X is not None:
        X[...] = Xs
    if forward is not None:
        forward[...] = fw
    return count, neutral


def _node_stiffness(st: _Stages) -> np.ndarray:
    return 1.0 / np.concatenate([st.ik[0], st.ik[2][-1:]])


def _intrinsic(g: _Grid, F):
    """The unloaded RKMK4 solution from the clamp frame ``F`` (st_intrinsic): with ``m = 0`` the
    body rate does not depend on ``D``, so the frames are a prefix product of the per-interval
    rotations."""
    st, h = g.st, g.h
    w = st.zh[..., None] * st.uh  # (3, n, 3)
    k1 = h * w[0]
    k2 = h * _dexpinv(0.5 * k1, w[1])
    k3 = h * _dexpinv(0.5 * k2, w[1])
    k4 = h * _dexpinv(k3, w[2])
    steps = exp_so3((k1 + 2.0 * (k2 + k3) + k4) / 6.0)
    # D_{k+1} = D_k E_k  ->  D_k^T = E_{k-1}^T ... E_0^T D_0^T (a left-accumulated product)
    ST = prefix_products(np.swapaxes(steps, -1, -2), left=True)
    D = np.empty((g.n + 1, 3, 3))
    D[0] = F
    D[1:] = F[None] @ np.swapaxes(ST, -1, -2)
    return D, np.zeros((g.n + 1, 3))


def _continuation(g: _Grid, F, opts):
    """The load continuation (st_continuation): ``(status, unstable, neutral, iterations,
    accepted, lost, lam, lam_new, best, last_it, newton)`` with ``newton`` the accepted end
    state (a :class:`_Newton`), None on failure."""
    load_steps, tol, max_iter, max_halvings, max_load_steps, cuts, conservative = opts
    K = _node_stiffness(g.st) if conservative else None
    DB, mB = _intrinsic(g, F)
    history = [(0.0, DB, mB)]
    unstable = neutral = 0
    dlam = 1.0 / load_steps
    dlam_min = dlam / 2.0**cuts
    halvings = attempts = accepted = iterations = 0
    lost = False
    lam = 0.0
    acc = None
    while lam < 1.0:
        attempts += 1
        lam_new = min(1.0, lam + dlam)
        if len(history) < 2:  # the first Newton step from the unloaded state: the tangent
            D0, m0 = history[-1][1], history[-1][2]
        else:  # secant predictor on SO(3) x R^3 from the last two accepted states
            (lam_a, D_a, m_a), (lam_b, D_b, m_b) = history
            s = (lam_new - lam_b) / (lam_b - lam_a)
            D0 = D_b @ exp_so3(s * log_so3(np.swapaxes(D_a, -1, -2) @ D_b))
            m0 = m_b + s * (m_b - m_a)
        r = _newton(g, lam_new, D0, m0, tol, max_iter)
        iterations += r.iterations
        if r.ok:
            un, ne = -1, 0
            if conservative:
                try:
                    un, ne, _, _ = _modes(r.T, r.D, r.m, K, g.L)
                except ArithmeticError:
                    return (ST_SINGULAR, 0, 0, iterations, accepted, lost, lam, lam_new,
                            r.best, r.iterations, None)
            if un > 0 and unstable == 0:
                if dlam > dlam_min:  # from a stable to an unstable state: follow the stable
                    dlam *= 0.5
                    continue
                lost = True
            lam, unstable, neutral = lam_new, un, ne
            history = [*history[-1:], (lam, r.D, r.m)]
            acc = r
            accepted += 1
            halvings = 0
            if r.iterations <= 4:  # easy step: let the increment grow again
                dlam = min(2.0 * dlam, 1.0)
            continue
        halvings += 1
        if halvings > max_halvings or attempts >= max_load_steps:
            why = ST_HALVINGS if halvings > max_halvings else ST_ATTEMPTS
            return (why, 0, 0, iterations, accepted, lost, lam, lam_new, r.best, r.iterations,
                    None)
        dlam *= 0.5
    return (ST_OK, unstable, neutral, iterations, accepted, lost, 1.0, 0.0, 0.0, 0, acc)


@_quiet
def statics_continuation(stage, params, frame, opts, D, m, T, c, dr, de):
    g = _grid(stage, params)
    out = _continuation(g, frame, opts)
    acc = out[-1]
    if acc is None:
        return (*out[:-1], np.inf, np.inf, (np.nan, np.nan, np.nan))
    _write((D, m, T, c, dr, de), acc.D, acc.m, acc.ev, acc.T)
    return (*out[:-1], acc.ev.residual, acc.ev.merit, tuple(map(float, acc.ev.tip)))


@_quiet
def statics_batch(stage, params, frame, opts, origin, tip_r, tip_d3, info, row0, row1):
    for b in range(row0, row1):
        g = _grid(stage[b], params)
        out = _continuation(g, frame, opts)
        status, unstable, _, iterations, accepted, lost = out[:6]
        info[b] = (status, unstable, iterations, accepted, int(lost))
        if status != ST_OK:
            tip_r[b] = tip_d3[b] = np.nan
            continue
        acc = out[-1]
        tip_r[b] = np.asarray(origin, dtype=float) + np.cumsum(acc.ev.dr, axis=0)[-1]
        tip_d3[b] = acc.D[-1][:, 2]


# Complex-step size: Im(f(x + i h v)) / h has no subtractive cancellation, so h can be tiny;
# 1e-20 keeps the O(h^2) terms (1e-40) far below double precision, far above underflow.
_CS = 1e-20
# Skew matrices of e1, e2, e3: the generators of right perturbations D exp([xi]_x).
_GENERATORS = hat(np.eye(3))


@_quiet
def statics_tangents(stage, dstage, params, lam, D, m, J, R):
    """The derivatives of the RKMK4 map of every interval along the 6 node directions (right
    rotations, moments) and the ``P`` stage perturbations ``dstage (P, n, 3, 11)`` (only
    ``zeta_hat``, ``u_hat`` and ``n_w`` vary): ``J (n, 6, 6 + P)`` in the rows ``(eta, dm_end)``
    with ``eta = vee(D_end^T dD_end)``, ``R (n, 3, 6 + P)`` of the ``r`` increment
    (st_tangents), by the complex step."""
    g = _grid(stage, params)
    n, P = g.n, len(dstage)
    Bn = 6 + P
    st = g.st
    dst = np.swapaxes(dstage, 1, 2)  # (P, 3, n, 11)
    zh = np.empty((3, Bn, n), dtype=complex)
    uh = np.empty((3, Bn, n, 3), dtype=complex)
    nw = np.empty((3, Bn, n, 3), dtype=complex)
    zh[:] = st.zh[:, None]
    uh[:] = st.uh[:, None]
    nw[:] = st.nw[:, None]
    zh[:, 6:] += (1j * _CS) * np.swapaxes(dst[..., 0], 0, 1)
    uh[:, 6:] += (1j * _CS) * np.swapaxes(dst[..., 1:4], 0, 1)
    nw[:, 6:] += (1j * _CS) * np.swapaxes(dst[..., 8:], 0, 1)
    stages = _Stages(zh, uh, st.ik[:, None], st.ik0[:, None], nw)
    Dk, mk = D[:-1], m[:-1]
    DB = np.empty((Bn, n, 3, 3), dtype=complex)
    mB = np.empty((Bn, n, 3), dtype=complex)
    DB[:] = Dk[None]
    mB[:] = mk[None]
    DB[:3] += (1j * _CS) * (Dk[None] @ _GENERATORS[:, None])
    mB[3:6] += (1j * _CS) * np.eye(3)[:, None, :]
    Dn, mn, dr = rkmk_step(DB, mB, stages, float(lam), g.h, g.extensible)[:3]
    D_end = Dn[0].real
    eta = vee(np.swapaxes(D_end, -1, -2)[None] @ Dn.imag) / _CS  # (Bn, n, 3)
    J[...] = np.concatenate([eta, mn.imag / _CS], axis=-1).transpose(1, 2, 0)
    R[...] = (dr.imag / _CS).transpose(1, 2, 0)
