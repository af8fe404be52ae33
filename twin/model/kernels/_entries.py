"""The kernels' entries: every argument checked, then the backend in use computes
(:mod:`twin.model.kernels`, whose docstring says what is checked and how the backend is
chosen). numpy lives here, not in the package's ``__init__``, so that naming the kernels in
use (``twin --version``) imports neither numpy nor the model."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from twin.model import kernels as _kernels  # its thresholds are read at each call
from twin.model.kernels import KernelArgumentError, backend, say_slow

# ---------------------------------------------------------------------------------------------
# argument checks

_F8 = np.dtype(np.float64)
_I8 = np.dtype(np.int64)


def _check(entry: str, name: str, a, shape: tuple, *, out: bool = False, dtype=_F8):
    if type(a) is not np.ndarray:
        raise KernelArgumentError(
            f"kernels.{entry}: {name} must be a numpy array, got {type(a).__name__}")
    if a.dtype != dtype:
        raise KernelArgumentError(
            f"kernels.{entry}: {name} must be {dtype.name}, got {a.dtype.name}")
    if a.shape != shape:
        raise KernelArgumentError(
            f"kernels.{entry}: {name} must have shape {shape}, got {a.shape}")
    if not a.flags.c_contiguous:
        raise KernelArgumentError(f"kernels.{entry}: {name} must be C-contiguous")
    if out and not a.flags.writeable:
        raise KernelArgumentError(f"kernels.{entry}: {name} (an output) must be writable")


def _dims(entry: str, name: str, a, ndim: int) -> tuple:
    """The shape of ``a``, which must be a numpy array of ``ndim`` dimensions."""
    if type(a) is not np.ndarray or a.ndim != ndim:
        got = f"{a.ndim} dimensions" if type(a) is np.ndarray else type(a).__name__
        raise KernelArgumentError(
            f"kernels.{entry}: {name} must be a {ndim}-dimensional array, got {got}")
    return a.shape


def _rows(entry: str, row0: int, row1: int, B: int) -> None:
    if not 0 <= row0 <= row1 <= B:
        raise KernelArgumentError(f"kernels.{entry}: rows [{row0}, {row1}) outside [0, {B})")


# ---------------------------------------------------------------------------------------------
# the Magnus integrator and the closed-form helix (twin/model/magnus.py, helix.py)


def magnus(coef, ub, zs, h, rec, r, D, du, dz, ew, ev, K: int, n: int, row0: int, row1: int,
           variant: int = 0) -> None:
    """Rows ``[row0, row1)`` of the sixth-order Magnus kernel (twin/model/magnus.py states the
    scheme; _native.c's header the arguments): ``coef (B, K)``, ``ub (S, 3, 3, K)``,
    ``zs (S, 3, K)``, ``h (S,)``, ``rec (nout,)`` int64 (non-decreasing steps in ``[0, S]``)
    -> ``r (B, nout, 3)``, ``D (B, nout, 3, 3)``; with ``du (S, 3, 3, n)``, ``dz (S, 3, n)``
    also ``ew``, ``ev (B, nout, 3, n)``. ``variant`` 1: the portable native build."""
    e = "magnus"
    B = _dims(e, "coef", coef, 2)[0]
    S = _dims(e, "h", h, 1)[0]
    nout = _dims(e, "rec", rec, 1)[0]
    K, n = int(K), int(n)
    _check(e, "coef", coef, (B, K))
    _check(e, "ub", ub, (S, 3, 3, K))
    _check(e, "zs", zs, (S, 3, K))
    _check(e, "h", h, (S,))
    _check(e, "rec", rec, (nout,), dtype=_I8)
    _check(e, "r", r, (B, nout, 3), out=True)
    _check(e, "D", D, (B, nout, 3, 3), out=True)
    if du is not None:
        _check(e, "du", du, (S, 3, 3, n))
        _check(e, "dz", dz, (S, 3, n))
        _check(e, "ew", ew, (B, nout, 3, n), out=True)
        _check(e, "ev", ev, (B, nout, 3, n), out=True)
    elif dz is not None or ew is not None or ev is not None:
        raise KernelArgumentError("kernels.magnus: du, dz, ew, ev: all None or all given")
    if nout and (rec.min() < 0 or rec.max() > S or np.any(np.diff(rec) < 0)):
        raise KernelArgumentError("kernels.magnus: rec must be non-decreasing steps in [0, S]")
    _rows(e, row0, row1, B)
    mod = backend()
    if B * S * (1 + n) >= _kernels.SLOW_MAGNUS_WORK:
        say_slow(f"a batch of {B} shapes")
    mod.magnus(coef, ub, zs, h, rec, r, D, du, dz, ew, ev, K, n, row0, row1, variant)


def helix_rows(x, U0, dzeta, k: float, Z, ck, sk, r, D, z, u0=None, co=None, Je3=None,
               row0: int = 0, row1: int | None = None, *, u=None, variant: int = 0) -> int:
    """Rows ``[row0, row1)`` of the closed-form one-rate helix (twin/model/helix.py):
    ``x (B, n)``, ``U0 (3, n)``, ``dzeta (n,)``, ``Z``, ``ck``, ``sk (nZ,)`` -> ``r (B, nZ,
    3)``, ``D (B, nZ, 3, 3)`` (or ``d3 (B, nZ, 3)``), ``z (B,)``, when ``u0`` is given
    ``u0 (B, 3)``, ``co (5, B, nZ)`` = ``a .. e``, ``Je3 (B, nZ, 3)``, and when ``u`` is given
    the strains ``u_hat (B, nZ, 3)`` (``ck u0_1 - sk u0_2, sk u0_1 + ck u0_2, u0_3``; ``ck, sk``
    the cosine and sine of the fiber phase ``k Z``). Returns how many of the rows have
    ``zeta_hat <= 0`` (or NaN). ``variant`` 1: the portable native build (the same bits)."""
    e = "helix_rows"
    B, n = _dims(e, "x", x, 2)
    nZ = _dims(e, "Z", Z, 1)[0]
    _check(e, "x", x, (B, n))
    _check(e, "U0", U0, (3, n))
    _check(e, "dzeta", dzeta, (n,))
    for name, a in (("Z", Z), ("ck", ck), ("sk", sk)):
        _check(e, name, a, (nZ,))
    _check(e, "r", r, (B, nZ, 3), out=True)
    frames = type(D) is np.ndarray and D.ndim == 4
    _check(e, "D", D, (B, nZ, 3, 3) if frames else (B, nZ, 3), out=True)
    _check(e, "z", z, (B,), out=True)
    if (u0 is None) != (co is None) or (u0 is None) != (Je3 is None):
        raise KernelArgumentError("kernels.helix_rows: u0, co and Je3: all None or all given")
    if u0 is not None:
        _check(e, "u0", u0, (B, 3), out=True)
        _check(e, "co", co, (5, B, nZ), out=True)
        _check(e, "Je3", Je3, (B, nZ, 3), out=True)
    if u is not None:
        _check(e, "u", u, (B, nZ, 3), out=True)
    row1 = B if row1 is None else row1
    if n < 1:
        raise KernelArgumentError("kernels.helix_rows: n >= 1 inputs required")
    if variant not in (0, 1):
        raise KernelArgumentError(f"kernels.helix_rows: variant must be 0 or 1, got {variant!r}")
    _rows(e, row0, row1, B)
    return backend().helix_rows(x, U0, dzeta, float(k), Z, ck, sk, r, D, z, u0, co, Je3, u,
                                row0, row1, frames, variant)


def helix_tip_row(x, plan: tuple, r, d3, z) -> None:
    """:func:`helix_rows` of one row ``x (1, n)`` into ``r``, ``d3 (1, 1, 3)``, ``z (1,)``
    with ``plan = (U0, dzeta, k, Z, ck, sk)`` for one output point: the full checks cost four
    times the kernel, so a controller's inner loop (:func:`twin.model.helix.helix_tip`) checks
    its cached plan once with :func:`helix_rows` and its fresh outputs by construction, and
    this checks ``x`` only (the native code checks every shape again itself)."""
    if type(x) is not np.ndarray or x.dtype is not _F8 or x.shape != (1, len(plan[1])):
        _check("helix_tip_row", "x", x, (1, len(plan[1])))
    backend().helix_rows(x, *plan, r, d3, z, None, None, None, None, 0, 1, False, 0)


def affine_rows(x, basis, start, out, row0: int = 0, row1: int | None = None) -> None:
    """Rows ``[row0, row1)`` of ``out (B, P) = start (P,) + x (B, K) basis (P, K)^T``, each
    entry summed ``start + basis[p, 0] x[i, 0] + basis[p, 1] x[i, 1] + ...`` left to right on
    both backends (so a row's bits depend on nothing else): a batch's strains from their
    affine maps (:func:`twin.model.magnus.batch_strains`)."""
    e = "affine_rows"
    B, K = _dims(e, "x", x, 2)
    P = _dims(e, "basis", basis, 2)[0]
    _check(e, "x", x, (B, K))
    _check(e, "basis", basis, (P, K))
    _check(e, "start", start, (P,))
    _check(e, "out", out, (B, P), out=True)
    row1 = B if row1 is None else row1
    _rows(e, row0, row1, B)
    backend().affine_rows(x, basis, start, out, row0, row1)


def exp_coefficients(t2: float) -> tuple:
    """``(cos(t/2), sin(t/2)/t, b, c, d, e)`` of ``t^2 >= 0`` as the backend evaluates them."""
    t2 = float(t2)
    if not t2 >= 0:
        raise KernelArgumentError("kernels.exp_coefficients: t^2 >= 0 required")
    return tuple(backend().exp_coefficients(t2))


# ---------------------------------------------------------------------------------------------
# the twin's rest geometry (twin/sim/rest.py)


def rest_frames(N: int, nodes, D, lengths, frames, w, s, c) -> float:
    """Chord lengths ``(N,)``, body frames ``(N, 3, 3)`` and of each joint's rest rotation the
    log's skew vector ``w (N+1, 3)``, ``|w|`` and ``cos`` ``(N+1,)`` from the nodes ``(N+1, 3)``
    and the frames ``D (2N+1, 3, 3)``; returns the smallest ``cos(D_mid e3, chord)``."""
    e, N = "rest_frames", int(N)
    if N < 1:
        raise KernelArgumentError("kernels.rest_frames: N >= 1 required")
    _check(e, "nodes", nodes, (N + 1, 3))
    _check(e, "D", D, (2 * N + 1, 3, 3))
    _check(e, "lengths", lengths, (N,), out=True)
    _check(e, "frames", frames, (N, 3, 3), out=True)
    _check(e, "w", w, (N + 1, 3), out=True)
    _check(e, "s", s, (N + 1,), out=True)
    _check(e, "c", c, (N + 1,), out=True)
    return float(backend().rest_frames(N, nodes, D, lengths, frames, w, s, c))


def rest_joints(n: int, w, s, th, phi, axes, slide, quat) -> None:
    """Of ``n`` joints: ``phi = log Q (n, 3)``, the mid-frame axes ``(n, 3, 3)``, the slides
    ``(n, 3)`` and the quaternions ``(n, 4)`` from ``w``, ``s`` and ``th = atan2(s, c)``."""
    e, n = "rest_joints", int(n)
    _check(e, "w", w, (n, 3))
    _check(e, "s", s, (n,))
    _check(e, "th", th, (n,))
    _check(e, "phi", phi, (n, 3), out=True)
    _check(e, "axes", axes, (n, 3, 3), out=True)
    _check(e, "slide", slide, (n, 3), out=True)
    _check(e, "quat", quat, (n, 4), out=True)
    backend().rest_joints(n, w, s, th, phi, axes, slide, quat)


# ---------------------------------------------------------------------------------------------
# the loaded statics (twin/model/statics; params and opts: twin/model/statics/grid.py Grid)

ST_W = 11  # fields per stage of the packed grid (grid.py pack_stages)


class NewtonOut(NamedTuple):
    """What :func:`statics_newton` returns besides the state it wrote."""

    ok: bool
    iterations: int
    best: float
    residual: float
    merit: float
    tip: tuple


class ModesOut(NamedTuple):
    """The Jacobi count (:func:`statics_modes`)."""

    count: int
    neutral: int


class ContinuationOut(NamedTuple):
    """What :func:`statics_continuation` returns besides the state it wrote (on ``status``
    0): why it stopped (0 done, 1 increment halved too often, 2 too many increments, 3 a
    singular transfer matrix), the end state's Jacobi count (-1: not judged) and neutral
    modes, the Newton iterations, accepted increments, whether stability was lost, the last
    load factors (reached, tried), the best residual of the failed Newton and its iterations,
    and the end state's residual, merit and tip moment error."""

    status: int
    unstable: int
    neutral: int
    iterations: int
    accepted: int
    lost: int
    lam: float
    lam_new: float
    best: float
    last_it: int
    residual: float
    merit: float
    tip: tuple


def _params(entry: str, params) -> int:
    n = params[0]
    if not (isinstance(n, int | np.integer) and n >= 1) or len(params) != 6:
        raise KernelArgumentError(f"kernels.{entry}: params must be (n >= 1, h, m_ref, L, "
                                  "m_tip, extensible)")
    return int(n)


def _state_args(entry, stage, params, D, m, T, c, dr, de) -> int:
    n = _params(entry, params)
    _check(entry, "stage", stage, (n, 3, ST_W))
    _check(entry, "D", D, (n + 1, 3, 3), out=True)
    _check(entry, "m", m, (n + 1, 3), out=True)
    _check(entry, "T", T, (n, 6, 6), out=True)
    _check(entry, "c", c, (n, 6), out=True)
    _check(entry, "dr", dr, (n, 3), out=True)
    _check(entry, "de", de, (n,), out=True)
    return n


def statics_newton(stage, params, lam: float, tol: float, max_iter: int, D, m, T, c, dr,
                   de) -> NewtonOut:
    """Newton with backtracking from ``(D, m)`` (overwritten with the final state; ``T``,
    ``c``, ``dr``, ``de`` of it written) on the grid ``stage (n, 3, 11)``."""
    _state_args("statics_newton", stage, params, D, m, T, c, dr, de)
    if int(max_iter) < 0:
        raise KernelArgumentError("kernels.statics_newton: max_iter >= 0 required")
    return NewtonOut(*backend().statics_newton(stage, params, float(lam), float(tol),
                                               int(max_iter), D, m, T, c, dr, de))


def statics_modes(T, D, m, K, L: float, X=None, forward=None) -> ModesOut:
    """The Jacobi conjugate-point count of ``(D, m)`` with transfer matrices ``T (n, 6, 6)``
    and node stiffness ``K (n+1, 3)``; the scaled frames into ``X (n+1, 6, 3)`` and the counted
    crossings into ``forward (n, 3)`` int64 when given. ArithmeticError: a singular transfer
    matrix or frame."""
    e = "statics_modes"
    n = _dims(e, "T", T, 3)[0]
    _check(e, "T", T, (n, 6, 6))
    _check(e, "D", D, (n + 1, 3, 3))
    _check(e, "m", m, (n + 1, 3))
    _check(e, "K", K, (n + 1, 3))
    if X is not None:
        _check(e, "X", X, (n + 1, 6, 3), out=True)
    if forward is not None:
        _check(e, "forward", forward, (n, 3), out=True, dtype=_I8)
    if n < 1 or not float(L) > 0:
        raise KernelArgumentError("kernels.statics_modes: n >= 1 intervals and L > 0 required")
    if not (np.all(K > 0) and np.all(np.isfinite(K))):
        raise KernelArgumentError("kernels.statics_modes: K must be positive and finite")
    return ModesOut(*backend().statics_modes(T, D, m, K, float(L), X, forward))


def _opts(entry: str, opts) -> tuple:
    if len(opts) != 7:
        raise KernelArgumentError(f"kernels.{entry}: opts must be (load_steps, tol, max_iter, "
                                  "max_halvings, max_load_steps, cuts, conservative)")
    load_steps, tol, max_iter, halvings, max_load, cuts, conservative = opts
    if load_steps < 1 or max_iter < 0 or not 0 <= cuts <= 60 or not tol > 0:
        raise KernelArgumentError(f"kernels.{entry}: invalid continuation options {opts}")
    return (int(load_steps), float(tol), int(max_iter), int(halvings), int(max_load),
            int(cuts), bool(conservative))


def statics_continuation(stage, params, frame, opts, D, m, T, c, dr, de) -> ContinuationOut:
    """The load continuation of one grid from the clamp frame ``frame (3, 3)``; on success the
    accepted end state is written into ``D, m, T, c, dr, de``."""
    e = "statics_continuation"
    _state_args(e, stage, params, D, m, T, c, dr, de)
    _check(e, "frame", frame, (3, 3))
    return ContinuationOut(*backend().statics_continuation(stage, params, frame, _opts(e, opts),
                                                           D, m, T, c, dr, de))


def statics_batch(stage, params, frame, opts, origin, tip_r, tip_d3, info, row0: int,
                  row1: int) -> None:
    """Load continuations of rows ``[row0, row1)`` of ``stage (B, n, 3, 11)``: tips ``tip_r``,
    ``tip_d3 (B, 3)`` (NaN where failed) and ``info (B, 5)`` int64 = status, unstable modes,
    iterations, accepted increments, lost stability."""
    e = "statics_batch"
    n = _params(e, params)
    B = _dims(e, "stage", stage, 4)[0]
    _check(e, "stage", stage, (B, n, 3, ST_W))
    _check(e, "frame", frame, (3, 3))
    _check(e, "tip_r", tip_r, (B, 3), out=True)
    _check(e, "tip_d3", tip_d3, (B, 3), out=True)
    _check(e, "info", info, (B, 5), out=True, dtype=_I8)
    if len(origin) != 3:
        raise KernelArgumentError("kernels.statics_batch: origin must be 3 numbers")
    _rows(e, row0, row1, B)
    mod = backend()
    if B >= _kernels.SLOW_STATICS_ROWS:
        say_slow(f"a batch of {B} loaded equilibria")
    mod.statics_batch(stage, params, frame, _opts(e, opts), tuple(map(float, origin)),
                            tip_r, tip_d3, info, row0, row1)


def statics_condense(T, c, tip, x, q: int) -> None:
    """The condensed multiple-shooting system for ``q`` right-hand sides: ``T (n, 6, 6)``,
    ``c (n, 6, q)``, ``tip (3, q)`` -> ``x (n+1, 6, q)``. ArithmeticError when singular."""
    e = "statics_condense"
    n = _dims(e, "T", T, 3)[0]
    q = int(q)
    if not 1 <= q <= 16:
        raise KernelArgumentError("kernels.statics_condense: 1 <= q <= 16 right-hand sides")
    _check(e, "T", T, (n, 6, 6))
    _check(e, "c", c, (n, 6, q))
    _check(e, "tip", tip, (3, q))
    _check(e, "x", x, (n + 1, 6, q), out=True)
    backend().statics_condense(T, c, tip, x, q)


def statics_tangents(stage, dstage, params, lam: float, D, m, J, R) -> None:
    """The exact interval Jacobians of the RKMK4 map at ``(D, m)``: ``J (n, 6, 6 + P)``,
    ``R (n, 3, 6 + P)`` along the node directions and ``dstage (P, n, 3, 11)``."""
    e = "statics_tangents"
    n = _params(e, params)
    P = _dims(e, "dstage", dstage, 4)[0]
    _check(e, "stage", stage, (n, 3, ST_W))
    _check(e, "dstage", dstage, (P, n, 3, ST_W))
    _check(e, "D", D, (n + 1, 3, 3))
    _check(e, "m", m, (n + 1, 3))
    _check(e, "J", J, (n, 6, 6 + P), out=True)
    _check(e, "R", R, (n, 3, 6 + P), out=True)
    backend().statics_tangents(stage, dstage, params, float(lam), D, m, J, R)


__all__ = ["ContinuationOut", "ModesOut", "NewtonOut", "ST_W", "affine_rows", "exp_coefficients",
           "helix_rows", "helix_tip_row", "magnus", "rest_frames", "rest_joints", "statics_batch",
           "statics_condense", "statics_continuation", "statics_modes", "statics_newton",
           "statics_tangents"]
