"""Many independent loaded equilibria at once (docs/physics.md Sec. 8): the compiled load
continuations of a batch of rods on the kernel's thread pool, e.g. a loaded reachability cloud
(twin/analysis/reach.py)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from twin.model.statics.grid import Grid, RodFields, build_grid
from twin.model.statics.solve import _STABILITY_CUTS, StaticsError, solve_statics
from twin.model.strains import NonPhysicalActivation
from twin.spec.loads import Loads


@dataclass(frozen=True)
class BatchResult:
    """Tips of many independent loaded equilibria (:func:`solve_statics_batch`).

    Attributes:
        tip: ``(B, 3)`` ``r(L)``; ``nan`` where the solve failed.
        tip_direction: ``(B, 3)`` ``d3(L)``; ``nan`` where the solve failed.
        converged: ``(B,)`` whether an equilibrium was found (``False``: the solve raised
            :class:`StaticsError`, reported here per solve instead).
        unstable_modes: ``(B,)`` Jacobi count of the returned equilibrium (-1: not judged, a
            tip moment; or failed).
        full_solver: ``(B,)`` the solves that lost stability along the load path (or ended
            unstable) and were redone by :func:`solve_statics` (its finer retry, the stable
            neighbour).
        iterations: ``(B,)`` Newton iterations.
    """

    tip: np.ndarray
    tip_direction: np.ndarray
    converged: np.ndarray
    unstable_modes: np.ndarray
    full_solver: np.ndarray
    iterations: np.ndarray


def solve_statics_batch(template: RodFields, loads: Loads, zeta_hat: np.ndarray,
                        u_hat: np.ndarray, fields_of: Callable[[int], RodFields], *,
                        inextensible: bool = False, n_steps: int = 200,
                        threads: int | None = None, grid: Grid | None = None) -> BatchResult:
    """:func:`solve_statics` (clamp at the origin, identity frame, default options) of ``B``
    rods that differ only in their intrinsic strains, under the same loads: e.g. the
    activations of a loaded reachability cloud.

    Args:
        template: the rods' stiffness and weight (its strains are not used).
        zeta_hat: ``(B, 2 n_steps + 1)``, u_hat: ``(B, 2 n_steps + 1, 3)``: rod ``b``'s
            strains at :func:`~twin.model.statics.grid.fine_abscissae` (nodes and midpoints).
        fields_of: ``b -> RodFields`` of rod ``b`` (the same strains as callables), for the
            few solves handed to :func:`solve_statics`.
        grid: the template's :func:`~twin.model.statics.grid.build_grid` (same loads,
            ``n_steps``, ``inextensible``), when the caller keeps it across batches (its strain
            columns are replaced by each rod's).

    The load continuations run compiled, in parallel on ``threads`` threads (default
    :func:`twin.model.magnus.default_threads`, the GIL released), each solve on its own
    workspace; a solve's result does not depend on the batch or the thread count, and is
    :func:`solve_statics`'s on the same fields: the solves that lose stability on the way
    (the rare ones that need its finer retry or the stable neighbour) are handed to
    :func:`solve_statics` itself. Non-convergence is reported per solve (``converged``),
    never as a value.
    """
    from twin.model.kernels import statics_batch
    from twin.model.magnus import _executor, default_threads

    if int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
    n = int(n_steps)
    zh = np.asarray(zeta_hat, dtype=float)
    uh = np.asarray(u_hat, dtype=float)
    B = zh.shape[0]
    if zh.shape != (B, 2 * n + 1) or uh.shape != (B, 2 * n + 1, 3):
        raise ValueError(f"zeta_hat, u_hat must have shapes (B, {2 * n + 1}) and "
                         f"(B, {2 * n + 1}, 3), got {zh.shape}, {uh.shape}")
    if not (np.all(np.isfinite(zh)) and np.all(np.isfinite(uh))):
        raise ValueError("zeta_hat and u_hat must be finite")
    if B and not np.all(zh > 0):
        raise NonPhysicalActivation(
            f"zeta_hat = {float(np.min(zh)):.6g} <= 0 on the statics grid: the arm would "
            "contract to zero length (docs/physics.md Sec. 3)")
    if grid is None:
        grid = build_grid(template, loads, n, inextensible)
    tip, d3 = np.full((B, 3), np.nan), np.full((B, 3), np.nan)
    info = np.zeros((B, 5), dtype=np.int64)
    # the rods' grids: the template's with the strains of each (stage_view per rod)
    idx = 2 * np.arange(n)[:, None] + np.arange(3)[None, :]
    packed = np.repeat(grid.packed[None], B, axis=0)
    packed[..., 0] = zh[:, idx]
    packed[..., 1:4] = uh[:, idx]
    opts = (1, 1e-10, 20, 10, 64, _STABILITY_CUTS, not np.any(loads.tip_moment))
    args = (packed, grid.params, np.eye(3), opts, (0.0, 0.0, 0.0), tip, d3, info)
    threads = default_threads() if threads is None else max(1, int(threads))
    if threads == 1 or B < 2:
        statics_batch(*args, 0, B)
    else:
        per = -(-B // (4 * threads))
        ex = _executor(threads)
        for f in [ex.submit(statics_batch, *args, s, min(B, s + per)) for s in range(0, B, per)]:
            f.result()
    status, unstable, iterations, _, lost = (np.ascontiguousarray(c) for c in info.T)
    converged = status == 0
    full = converged & ((lost != 0) | (unstable > 0))
    unstable[~converged] = -1
    for i in np.flatnonzero(full):
        try:
            res = solve_statics(fields_of(int(i)), loads, inextensible=inextensible, n_steps=n)
        except StaticsError:
            converged[i] = False
            tip[i] = d3[i] = np.nan
            unstable[i] = -1
            continue
        tip[i], d3[i] = res.r[-1], res.D[-1][:, 2]
        unstable[i] = -1 if res.unstable_modes is None else res.unstable_modes
        iterations[i] = res.iterations
    return BatchResult(tip, d3, converged, unstable, full, iterations)
