"""twin's kernels, one layer with two backends: the compiled extension (``native``,
twin/model/kernels/_native.c) and numpy (``numpy``, :mod:`twin.model.kernels._numpy`).

Every caller in the package imports this module, never a backend. The backend is chosen once,
at the first kernel call (so ``import twin`` never needs the extension):

* ``TWIN_KERNELS=native``: the extension; where it is not built, :class:`KernelsUnavailable`
  (a :class:`~twin.errors.TwinError`: the CLI prints it as one line and exits 2);
* ``TWIN_KERNELS=numpy``: numpy, silently;
* unset (or empty): native when the extension imports, else numpy with one warning line on
  stderr.

The wrappers here check every argument before a backend runs (the way MuJoCo's
``rollout.py`` does): shapes (sizes follow from the leading arrays' shapes, so a transposed
array of the right size is refused), ``float64`` (``int64`` for step and count arrays),
C-contiguity and writable outputs; a mistake raises :class:`KernelArgumentError` naming the
entry, the argument, what was expected and what arrived. The backends only compute. Entries
that return several numbers return named tuples (:class:`NewtonOut`, :class:`ModesOut`,
:class:`ContinuationOut`), so positional unpacking keeps working.

Where the two backends agree bit for bit and where only within a bound:
docs/benchmarks.md, "Kernel backends" (checked in tests/model/test_kernels.py).
"""

from __future__ import annotations

import importlib
import os
import sys
import threading
from typing import NamedTuple

import numpy as np

from twin.errors import TwinError

#: The environment variable that picks the backend.
ENV = "TWIN_KERNELS"
BACKENDS = ("native", "numpy")


class KernelsUnavailable(TwinError):
    """The kernels asked for (``TWIN_KERNELS``) cannot be had here. A :class:`TwinError` (one
    line, exit 2) but not a :class:`~twin.errors.ModelError`: solvers that catch "no answer
    for these inputs" (a calibration's trial step) must not take it for one."""


class KernelArgumentError(ValueError):
    """A kernel was called with an argument of the wrong shape, dtype, layout or writability
    (a bug in the caller: the message names the entry and the argument)."""


_state: dict = {}
_resolving = threading.Lock()  # the first calls of several threads: one choice, one line


def _load_native():
    return importlib.import_module("twin.model.kernels._native")


def backend():
    """The backend module in use (resolved on first use, then fixed for the process)."""
    mod = _state.get("module")
    if mod is not None:
        return mod
    with _resolving:
        return _state.get("module") or _resolve()


def _resolve():
    want = os.environ.get(ENV, "").strip().lower()
    if want not in ("",) + BACKENDS:
        raise KernelsUnavailable(
            f"{ENV}={os.environ[ENV]!r}: expected one of {', '.join(BACKENDS)} (or unset: "
            "native when built, else numpy)")
    if want == "numpy":
        from twin.model.kernels import _numpy as mod
        name = "numpy"
    else:
        try:
            mod = _load_native()
            name = "native"
        except ImportError as exc:
            if want == "native":
                raise KernelsUnavailable(
                    f"{ENV}=native but twin's compiled kernels are not built here ({exc}); "
                    "install twin with a C compiler (pip install twin --no-binary twin, or "
                    f"pip install -e .), or set {ENV}=numpy") from None
            from twin.model.kernels import _numpy as mod
            name = "numpy"
            print("twin: the compiled kernels are not built; using the numpy kernels (about "
                  "as fast for one arm, several times slower for large batches and clouds; "
                  f"{ENV}=numpy silences this line)", file=sys.stderr)
            _state["said_slow"] = True  # that line said it
    _state.update(module=mod, name=name)
    return mod


#: Work (rows x steps x (1 + directions)) of one Magnus call, and rows of one statics batch,
#: from which the numpy backend is many times slower than the native one (docs/benchmarks.md,
#: "Kernel backends": 20-75x for Magnus batches, 25x for loaded solves) and says so once.
SLOW_MAGNUS_WORK = 1 << 21
SLOW_STATICS_ROWS = 32


def _slow(what: str) -> None:
    """On numpy, one stderr line per process when a call is large enough that the native
    kernels would be many times faster (a cloud, a sweep, a two-ring plan)."""
    if _state.get("name") == "numpy" and not _state.get("said_slow"):
        _state["said_slow"] = True
        print(f"twin: {what} on the numpy kernels; the compiled ones (a C compiler and a "
              "reinstall, or a wheel) would be 10-100x faster here", file=sys.stderr)


def backend_name() -> str:
    """``"native"`` or ``"numpy"`` (resolving the backend if needed)."""
    backend()
    return _state["name"]


def describe() -> str:
    """``native (avx2)``, ``native`` (the portable build) or ``numpy``: ``twin --version``'s
    kernels line."""
    mod = backend()
    if _state["name"] == "numpy":
        return "numpy"
    return f"native ({mod.ISA})" if mod.ISA != "generic" else "native"


def native_available() -> bool:
    """Whether the compiled extension imports here (whatever the choice)."""
    try:
        _load_native()
    except ImportError:
        return False
    return True


def _use(name: str | None) -> None:
    """Switch the backend (``None``: choose again from the environment); for the tests and
    the cross-backend benchmarks."""
    _state.clear()
    if name is not None:
        if name not in BACKENDS:
            raise KernelsUnavailable(f"unknown kernels backend {name!r}")
        mod = _load_native() if name == "native" else importlib.import_module(
            "twin.model.kernels._numpy")
        _state.update(module=mod, name=name)


def lanes() -> int:
    """Rows per lane block of the Magnus kernel (a threaded batch splits on whole blocks)."""
    return backend().LANES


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
    if B * S * (1 + n) >= SLOW_MAGNUS_WORK:
        _slow(f"a batch of {B} shapes")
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
    _state.get("module", None) or backend()
    _state["module"].helix_rows(x, *plan, r, d3, z, None, None, None, None, 0, 1, False, 0)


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
    if B >= SLOW_STATICS_ROWS:
        _slow(f"a batch of {B} loaded equilibria")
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


__all__ = ["BACKENDS", "ENV", "ContinuationOut", "KernelArgumentError", "KernelsUnavailable",
           "ModesOut", "NewtonOut", "affine_rows", "backend", "backend_name", "describe",
           "exp_coefficients",
           "helix_tip_row",
           "helix_rows", "lanes", "magnus", "native_available",
           "rest_frames", "rest_joints", "statics_batch", "statics_condense",
           "statics_continuation", "statics_modes", "statics_newton", "statics_tangents"]
