"""The sixth-order Magnus integrator of the intrinsic shape (docs/physics.md Sec. 4, paper
Eq. 1), with its exact tangent map: one integrator for the forward model and for the solvers'
Jacobians, one kernel (:func:`twin.model.kernels.magnus`, compiled in
twin/model/kernels/_native.c or numpy; this module prepares its inputs and splits large batches
across threads).

The pose ``g = [[D, r], [0, 1]]`` obeys ``g' = g xi(Z)`` on SE(3) with the body twist
``xi = (zeta_hat u_hat, zeta_hat e3)``. Each step of length ``h`` is ``exp(Omega)`` with the
sixth-order Magnus exponent on three Gauss nodes (Blanes, Casas & Ros 2000; the brackets are
reversed because ``g' = g xi`` is right-invariant)::

    a1 = h A2,  a2 = sqrt(15)/3 h (A3 - A1),  a3 = 10/3 h (A3 - 2 A2 + A1)
    c1 = [a1, a2],  c2 = -[a1, 2 a3 + c1] / 60
    Omega = a1 + a3/12 + [-20 a1 - a3 + c1, a2 + c2] / 240

so centerline and frames share one high-order step and the frames stay exactly orthonormal
(quaternions). ``exp(Omega)`` is a unit quaternion ``(cos(t/2), sin(t/2)/t w)`` and the
translation ``v + b w x v + c w x (w x v)`` (``t = |w|``); up to ``t = 1`` rad per step (a
default step rotates by at most ~0.15) its coefficients are truncated Taylor series whose
omitted terms are below half an ulp (the proof is in twin/model/kernels/_magnus_core.h), above it
the closed forms. Steps: every output interval is split into the same number ``m`` of equal
steps of at most ``max_step`` (default :data:`STEP_ROTATION` radians of body rotation per
step, from :func:`~twin.model.strains.rotation_rate_bound` of the whole batch), composed in
order; a tapered arm's profile nodes are output points too (the radii's second derivative may
jump there), which keeps the order six.

The strains are affine in the coefficients, so the kernel receives them as per-node bases
(:func:`_plan`): ``u_hat = U c`` and ``zeta_hat = 1 + z . c`` at every Gauss node, computed
once per grid by :mod:`twin.model.strains` (a solver's evaluations share one grid).

Tangent map (``directions``): along a direction ``dc`` (e.g. a unit activation)
``dxi = (dzeta u_hat + zeta_hat du, dzeta e3)`` exactly; ``dOmega`` is the product-rule
derivative of the exponent, each step's spatial variation is ``dS S^-1 = J_l(Omega) dOmega``
(SE(3) left Jacobian) and the pose after ``K`` steps varies by
``eta_K = sum_(k <= K) Ad_(P_(k-1)) eta_k`` (``P_k`` the poses the values already hold). The
tangent never feeds back into the values, so the shape returned with derivatives is the
shape returned without them, bit for bit, and the derivatives are those of this discrete map
(finite differences of :func:`magnus` agree to rounding). Every activation is its own
sequence of IEEE operations (built without fused multiply-adds), so the results do not depend
on the batch's split across threads either. The observed order is checked in
tests/model/test_kinematics.py, the kernel against the slow numpy reference in tests/.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from twin.model import kernels
from twin.model.strains import StrainField, rotation_rate_bound, u_hat, zeta_hat_slope

#: Gauss nodes of one step (fractions of the step).
GAUSS = np.array([0.5 - np.sqrt(15) / 10, 0.5, 0.5 + np.sqrt(15) / 10])
#: Default body rotation per step (rad): global error ~3e-10 L on the paper's arms.
STEP_ROTATION = 0.15
#: Rows x steps x (1 + directions) below which a batch runs on the calling thread alone.
PARALLEL_WORK = 1 << 16
#: Tasks per thread of a parallel batch (balances threads that other jobs slow down).
TASKS_PER_THREAD = 4
#: Rows per slice when row-wise numpy work of a large batch is split (:func:`map_rows`): a
#: fixed size, so the slices and hence the results do not depend on the thread count.
ROW_SLICE = 1 << 15
#: Kernel variant: 0 the fastest the CPU has, 1 the portable build (tests compare them).
_VARIANT = 0
_executors: dict[int, ThreadPoolExecutor] = {}
_lock = threading.Lock()


def default_threads() -> int:
    """Threads a large batch is split across: ``TWIN_THREADS`` if set (a positive integer),
    else the cores this process may run on."""
    env = os.environ.get("TWIN_THREADS", "").strip()
    if env.isdigit():
        return max(1, int(env))
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _executor(threads: int) -> ThreadPoolExecutor:
    with _lock:
        ex = _executors.get(threads)
        if ex is None:
            ex = _executors[threads] = ThreadPoolExecutor(threads, "twin-magnus")
        return ex


def _forget_executors() -> None:  # a forked child has none of its parent's threads
    _executors.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_executors)


def map_rows(fn, rows: int, threads: int | None = None) -> list:
    """``[fn(slice) for slice in slices of ROW_SLICE rows of range(rows)]``, in order; on the
    thread pool when there is more than one slice (numpy releases the GIL in its loops)."""
    slices = [slice(s, min(rows, s + ROW_SLICE)) for s in range(0, rows, ROW_SLICE)]
    threads = 1 if len(slices) < 2 else default_threads() if threads is None else threads
    if threads <= 1:
        return [fn(sl) for sl in slices] if slices else [fn(slice(0, 0))]
    return list(_executor(int(threads)).map(fn, slices))


def batch_rate_bound(field: StrainField, coef: np.ndarray, threads: int | None = None) -> float:
    """:func:`~twin.model.strains.rotation_rate_bound` of a batch ``coef (B, M, 3)``, as the
    maximum over slices of rows (the same number: a maximum of maxima)."""
    if len(coef) <= ROW_SLICE:  # one slice: the bound itself (a twin's rest update)
        return rotation_rate_bound(field, coef)
    return max(map_rows(lambda sl: rotation_rate_bound(field, coef[sl]), len(coef), threads))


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


@lru_cache(maxsize=16)
def _plan(field: StrainField, grid_bytes: bytes, m: int):
    """The kernel's per-grid inputs: step lengths ``h (S,)``, the Gauss nodes ``zg (S, 3)``,
    ``u_hat`` of the unit coefficients at them ``ub (S, 3, 3, K)`` and ``zeta_hat - 1`` of
    them ``zs (S, 3, K)`` (``S = n_int m`` steps, ``K = 3 M`` coefficients)."""
    grid = np.frombuffer(grid_bytes, dtype=float)
    dz = np.diff(grid)
    nodes = grid[:-1, None] + dz[:, None] * (np.arange(m)[None, :] / m)  # (n_int, m)
    h = np.broadcast_to((dz / m)[:, None], nodes.shape)
    zg = (nodes[..., None] + h[..., None] * GAUSS).reshape(-1, 3)
    K = 3 * len(field.arm.rings)
    unit = np.eye(K).reshape(K, -1, 3)
    ub = np.moveaxis(u_hat(field, unit, zg.reshape(-1)), 0, -1)  # (S 3, 3, K)
    zs = zeta_hat_slope(field, unit, zg.reshape(-1)).T  # (S 3, K)
    out = tuple(np.ascontiguousarray(a) for a in (
        h.reshape(-1), zg, ub.reshape(-1, 3, 3, K), zs.reshape(-1, 3, K)))
    for a in out:
        a.setflags(write=False)
    return out


@lru_cache(maxsize=16)
def _direction_plan(field: StrainField, grid_bytes: bytes, m: int, dir_bytes: bytes):
    """``du (S, 3, 3, n)`` and ``dzeta (S, 3, n)`` at the Gauss nodes along the directions
    (flattened ``(n, K)``): the strains are affine, so these do not depend on the
    coefficients."""
    _, _, ub, zs = _plan(field, grid_bytes, m)
    d = np.frombuffer(dir_bytes, dtype=float).reshape(-1, ub.shape[-1])
    du = np.ascontiguousarray(ub @ d.T)  # (S, 3, 3, n)
    dz = np.ascontiguousarray(zs @ d.T)  # (S, 3, n)
    for a in (du, dz):
        a.setflags(write=False)
    return du, dz


def magnus(field: StrainField, coef: np.ndarray, Z, *, max_step: float | None = None,
           directions: np.ndarray | None = None, threads: int | None = None):
    """Centerline ``r (B, nZ, 3)`` and frames ``D (B, nZ, 3, 3)`` (columns ``d1 d2 d3``) of
    coefficients ``coef (B, M, 3)`` at sorted ``Z (nZ,)``; with ``directions (n, M, 3)`` also the
    spatial tangents ``eta_w``, ``eta_v (B, nZ, 3, n)`` along them (``dr = eta_v + eta_w x r``,
    ``d d_i = eta_w x d_i``). ``max_step`` bounds the step (default :data:`STEP_ROTATION` over
    :func:`~twin.model.strains.rotation_rate_bound` of the whole batch). Large batches are
    split across ``threads`` (default :func:`default_threads`); the results do not depend on
    it. No checks."""
    Z = np.asarray(Z, dtype=float)
    coef = np.ascontiguousarray(coef, dtype=float)
    B, K = coef.shape[0], coef.shape[-2] * 3
    if max_step is None:
        h_max = STEP_ROTATION / batch_rate_bound(field, coef, threads)
    else:
        h_max = max_step
    plan = _setup(field, Z.tobytes(), float(h_max))
    key, m, rec, h, ub, zs = plan
    nZ = len(Z)
    r = np.empty((B, nZ, 3))
    D = np.empty((B, nZ, 3, 3))
    if directions is None:
        n, du, dz, ew, ev = 0, None, None, None, None
    else:
        d = np.ascontiguousarray(directions, dtype=float).reshape(-1, K)
        n = d.shape[0]
        du, dz = _direction_plan(field, key, m, d.tobytes())
        ew, ev = np.empty((B, nZ, 3, n)), np.empty((B, nZ, 3, n))
    args = (coef.reshape(B, K), ub, zs, h, rec, r, D, du, dz, ew, ev, K, n)
    _run(args, B, B * len(h) * (1 + n), threads)
    return r, D, ew, ev


@lru_cache(maxsize=16)
def _strain_basis(field: StrainField, Z_bytes: bytes) -> np.ndarray:
    """``u_hat`` of the unit coefficients at ``Z``, ``(nZ 3, K)``: the strains' affine map
    (Eqs. 4-6; the strains are linear in the coefficients)."""
    Z = np.frombuffer(Z_bytes, dtype=float)
    K = 3 * len(field.arm.rings)
    out = np.ascontiguousarray(np.moveaxis(u_hat(field, np.eye(K).reshape(K, -1, 3), Z),
                                           0, -1).reshape(-1, K))
    out.setflags(write=False)
    return out


def batch_strains(field: StrainField, coef: np.ndarray, Z, threads: int | None = None):
    """``u_hat (B, nZ, 3)`` of coefficients ``coef (B, M, 3)`` at ``Z``: the strains' affine map
    applied row by row in one kernel pass (``kernels.affine_rows``, on the kernels' threads for
    a large batch) instead of numpy temporaries of every ring's phase. The same function as
    :func:`~twin.model.strains.u_hat`, summed over the coefficients instead of the rings, so
    equal to rounding (tests/model/test_batch_strains.py); a row's bits depend on nothing
    else."""
    Z = np.ascontiguousarray(Z, dtype=float)
    basis = _strain_basis(field, Z.tobytes())
    x = np.ascontiguousarray(coef, dtype=float).reshape(len(coef), -1)
    out = np.empty((len(x), basis.shape[0]))
    start = np.zeros(basis.shape[0])
    map_rows(lambda sl: kernels.affine_rows(x, basis, start, out, sl.start, sl.stop), len(x),
             threads)
    return out.reshape(len(x), len(Z), 3)


class StepPlan(NamedTuple):
    """The kernel's inputs for one output grid and step bound (:func:`_setup`)."""

    key: bytes  # the step grid's bytes (the cache key of :func:`_plan`)
    m: int  # steps per output interval
    rec: np.ndarray  # (nout,) int64: steps before each output
    h: np.ndarray  # (S,) step lengths
    ub: np.ndarray  # (S, 3, 3, K) u_hat of the unit coefficients at the Gauss nodes
    zs: np.ndarray  # (S, 3, K) zeta_hat - 1 of them


@lru_cache(maxsize=64)
def _setup(field: StrainField, Z_bytes: bytes, h_max: float) -> StepPlan:
    """:func:`step_grid` and :func:`_plan` of outputs ``Z`` and a step bound (a solver asks for
    the same ones at every evaluation): a :class:`StepPlan` with ``rec`` the number of steps
    before each output."""
    grid, keep, m = step_grid(field, np.frombuffer(Z_bytes, dtype=float), h_max)
    key = grid.tobytes()
    rec = np.ascontiguousarray(keep * m, dtype=np.int64)
    rec.setflags(write=False)
    h, _, ub, zs = _plan(field, key, m)
    return StepPlan(key, m, rec, h, ub, zs)


def _run(args, B: int, work: int, threads: int | None) -> None:
    """The kernel on rows ``[0, B)``: on this thread, or in contiguous slices of whole lane
    blocks on a pool of ``threads`` threads (the kernel releases the GIL)."""
    lanes = kernels.lanes()
    if work < PARALLEL_WORK or B <= lanes:
        kernels.magnus(*args, 0, B, _VARIANT)
        return
    threads = default_threads() if threads is None else max(1, int(threads))
    if threads == 1:
        kernels.magnus(*args, 0, B, _VARIANT)
        return
    blocks = -(-B // lanes)
    per = max(1, -(-blocks // (threads * TASKS_PER_THREAD))) * lanes
    ex = _executor(threads)
    futures = [ex.submit(kernels.magnus, *args, s, min(B, s + per), _VARIANT)
               for s in range(0, B, per)]
    for f in futures:
        f.result()


__all__ = ["GAUSS", "STEP_ROTATION", "StepPlan", "batch_rate_bound", "batch_strains",
           "default_threads", "magnus", "map_rows", "step_grid"]
