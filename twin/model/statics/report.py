"""What the statics say about their loads and their failures (docs/physics.md Sec. 8.4): the
load number of the loads on a grid and the message of a :class:`~twin.model.statics.StaticsError`
that names the cause."""

from __future__ import annotations

import numpy as np

from twin.model.statics.grid import Grid

# Round-off floor of the scaled residual: moments of size (load number) x m_ref carry a relative
# error ~1e-16 per interval, summed over the grid (measured: Newton stalls at 1.95e-10 at load
# number 1e4 and 400 intervals, 0.5 x 1e-16 x 1e4 x 400).
_ROUNDOFF = 1e-16


def load_number(grid: Grid) -> tuple[float, float]:
    """``(load number, bending length / L)`` of the full loads on ``grid``.

    The load number is ``max |n| L^2 / K`` (plus ``|m_tip| L / K``), ``K`` the smallest
    bending stiffness on the grid: for self-weight alone it is the gravity number
    (docs/physics.md (8.12)). A weight ``w`` per length bends the rod on the length
    ``(K / w)^(1/3) = L G^(-1/3)``, a tip force ``F`` on ``sqrt(K / F)``; the shorter one is
    returned.
    """
    L = float(grid.Z[-1])
    K = 1.0 / float(np.max(grid.stages.ik[..., :2]))  # bending: K1, K2
    n_max = float(np.max(np.linalg.norm(grid.n_nodes, axis=-1)))
    number = n_max * L**2 / K + float(np.linalg.norm(grid.m_tip)) * L / K
    weight = float(np.linalg.norm(grid.n_nodes[0] - grid.n_nodes[-1])) * L**2 / K
    tip = float(np.linalg.norm(grid.n_nodes[-1])) * L**2 / K
    length = min(weight ** (-1 / 3) if weight > 0 else np.inf,
                 tip ** (-1 / 2) if tip > 0 else np.inf)
    return number, length


def failure_message(grid, lam, lam_new, best, it, why, tol) -> str:
    """What :class:`~twin.model.statics.StaticsError` says (docs/physics.md Sec. 8.4): where
    the continuation stopped (``lam`` reached, ``lam_new`` failing with residual ``best`` after
    ``it`` iterations, ``why`` it gave up) and the likely cause: the residual stalled at the
    round-off of large loads, loads too large for the continuation (or for the grid), or a
    generic failure (a limit or buckling load)."""
    number, length = load_number(grid)
    n = grid.n_nodes.shape[0] - 1
    floor = _ROUNDOFF * max(number, 1.0) * n
    where = (f"equilibrium found up to load factor {lam:.6g} of the full loads; at load factor "
             f"{lam_new:.6g} Newton reached residual {best:.3e} > tol {tol:.1e} after {it} "
             f"iterations ({why})")
    scale = (f"the loads are {number:.3g} x K/L^2 (load number |n| L^2 / K; for self-weight the "
             f"gravity number) and bend the rod on a length of about {length:.2g} L, against a "
             f"grid interval of {1.0 / n:.2g} L")
    roundoff = best <= 1e3 * tol and floor >= 0.1 * tol
    stalled = (f"the residual stalls at the round-off level of these loads (about 1e-16 x load "
               f"number {number:.3g} x {n} intervals = {floor:.1e})")
    if lam < 0.5 and (roundoff or not best < 1e-3):  # stuck early: the loads are the problem
        fix = "reduce the loads"
        if roundoff:
            fix += f", or use tol >= {10 * floor:.0e} ({stalled})"
        elif length < 8.0 / n:  # fewer than 8 intervals per bending length: RKMK4 cannot follow
            need = int(np.ceil(8.0 / length))
            floor_need = _ROUNDOFF * number * need
            fix += (f" or resolve the bend: n_steps >= {need}" if floor_need < 0.1 * tol else
                    f" (resolving the bend would take n_steps >= {need} and tol >= "
                    f"{10 * floor_need:.0e})")
        return (f"loaded statics did not converge: loads too large for the continuation: "
                f"{where}; {scale}: {fix}")
    if roundoff:
        return (f"loaded statics did not converge: {stalled}: {where}. Use tol >= "
                f"{10 * floor:.0e}, or smaller loads")
    return (f"loaded statics did not converge: {where}. Try more load_steps or n_steps, or check "
            f"the loads (past a limit or buckling load?)")
