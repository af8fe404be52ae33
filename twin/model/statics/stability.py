"""Stability of a loaded equilibrium: the Jacobi conjugate-point test (docs/physics.md
Sec. 8.5), and the shape of the unstable mode that the solver follows off an unstable branch."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from twin.model.kernels import statics_modes

# A conjugate point closer to the clamp than _NEUTRAL h^2 / L is a neutral (zero) mode, not an
# unstable one: the equilibrium belongs to a continuous family, e.g. a buckled round column,
# which can turn about the load axis (the clamp frame is unchanged because the section is
# isotropic). In exact arithmetic that conjugate point sits exactly on the clamp; the transfer
# matrices, O(h^3) per interval, put it O(h^2) away, on either side (measured on the buckled
# heavy column, Z* L / h^2 at 50-800 intervals: +0.13 at G = 7.9, +0.012 at 9, -0.39 at 20,
# -0.62 at 40; only the + side, past the clamp, is ever counted). 1.0 keeps a margin of 7; the
# price is that a genuine conjugate point within h^2 / L of the clamp (a load within ~20 h^2 of
# the critical one: 6e-4 at 200 intervals for Greenhill's 7.837) counts as neutral, the same
# order as the test's own O(h^2) error (8e-5 there).
_NEUTRAL = 1.0


def jacobi_frames(T: np.ndarray, D: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``(n+1, 6, 3)`` Jacobi frames ``[X_q; X_p]`` at the nodes in canonical coordinates.

    Columns: the linearised equilibria with ``xi(L) = e_j``, ``mu(L) = 0``, propagated from the
    tip by the inverse interval transfer matrices, then mapped to ``q = xi``,
    ``p = D^T mu + [m_b]_x xi / 2``. Only in these coordinates is the Jacobi system Hamiltonian,
    so that the frames are Lagrangian (``X^T J X = 0``) and ``W`` in :func:`unstable_modes` is
    unitary. (The unscaled frames of :func:`conjugate_points`.)
    """
    return conjugate_points(T, D, m).frames


class Conjugate(NamedTuple):
    """What the conjugate-point test found (see :func:`conjugate_points`)."""

    count: int  # unstable modes (conjugate points in (0, L], with multiplicity)
    neutral: int  # conjugate points at the clamp itself: zero modes (a family of equilibria)
    nodes: np.ndarray  # interval index k (between nodes k and k+1) of every counted crossing
    frames: np.ndarray  # (n+1, 6, 3) the Jacobi frames (scaled, see conjugate_points)


def conjugate_points(T: np.ndarray, D: np.ndarray, m: np.ndarray,
                     stiffness: np.ndarray | None = None, length: float = 1.0) -> Conjugate:
    """The Jacobi conjugate-point test (docs/physics.md Sec. 8.5); see :func:`unstable_modes`.

    ``stiffness`` ``(n+1, 3)``: ``K1, K2, K3`` at the nodes, ``length``: ``L``. With them the
    frames are written in ``q^ = K^(1/2) q``, ``p^ = L K^(-1/2) p`` (per body axis, node by
    node): a symplectic change of coordinates (times the constant ``L``), so the frames stay
    Lagrangian and ``X_q`` keeps its singular points, and the count does not change in exact
    arithmetic. It makes ``dq^/dZ = p^ / L`` isotropic and dimensionless; in raw units ``U = X_q
    + i X_p`` of a soft arm is nearly real (moments ``K / L ~ 2e-3`` against angles ~1 for the
    paper's arms) or one axis dominates (a deep section, ``K1 = 1000 K2``), the eigenvalues of
    ``W`` then sweep through ``-1`` within a fraction of an interval, and the node-to-node
    tracking misses crossings (measured: the upright fig2b column at gravity number 20 counted
    0 unstable modes at 200 intervals, 2 at 400; in these coordinates 2 from 50 to 400).
    """
    n = len(T)
    T = np.ascontiguousarray(T, dtype=float)
    D = np.ascontiguousarray(D, dtype=float)
    m = np.ascontiguousarray(m, dtype=float)
    if stiffness is None:  # raw units: the scaling by 1 is exact
        K, length = np.ones((n + 1, 3)), 1.0
    else:
        K = np.ascontiguousarray(np.broadcast_to(stiffness, (n + 1, 3)), dtype=float)
    X = np.empty((n + 1, 6, 3))
    forward = np.empty((n, 3), dtype=np.int64)
    # One kernel (twin.model.kernels.statics_modes; native: _statics_core.h st_modes): frames
    # propagated from the tip by T_k^-1, orthonormalised, U = Q_q + i Q_p, the phases of the
    # eigenvalues of W = U U^T node by node, matched between neighbouring nodes by the best of
    # the 3 cyclic shifts (least total angular motion), crossings of -1 counted; a forward
    # crossing in the last interval that ends within _NEUTRAL / n of the interval past -1 is
    # neutral (the clamp; ST_NEUTRAL in the kernel).
    count, neutral = statics_modes(T, D, m, K, float(length), X, forward)
    return Conjugate(count, neutral, np.nonzero(forward)[0], X)


def unstable_modes(T: np.ndarray, D: np.ndarray, m: np.ndarray,
                   stiffness: np.ndarray | None = None, length: float = 1.0) -> int:
    """Number of conjugate points (the Morse index: unstable modes) of the equilibrium.

    Jacobi test for a clamped-free rod under conservative (dead-force) loads. In the canonical
    coordinates ``q = xi``, ``p = D^T mu + [m_b]_x xi / 2`` the linearised equilibrium equations
    are Hamiltonian with ``dq/dZ = ... + zeta_hat K^-1 p`` (Legendre condition: ``K > 0``), so
    the solutions that satisfy the free-end condition ``mu(L) = 0`` span a Lagrangian frame
    ``X = [X_q; X_p]``. A conjugate point is a ``Z`` where ``X_q`` is singular: the clamped
    sub-rod ``[Z, L]`` buckles there. With ``U = X_q + i X_p`` for an orthonormalised frame,
    ``W = U U^T`` is unitary and ``X_q`` is singular exactly when ``W`` has eigenvalue ``-1``;
    eigenvalues cross ``-1`` in one direction only, so counting crossings between nodes
    counts conjugate points with multiplicity (symmetric sections have double ones, which a
    determinant test would miss). Equilibrium is stable iff the count is 0. A conjugate point at
    the clamp itself (within ``h^2 / L``, the test's own accuracy) is a neutral mode and not
    counted: the
    equilibrium is one of a continuous family (a buckled round column turned about the load
    axis), stable in the sense that no neighbour has lower energy.

    The frames come from the interval transfer matrices ``T`` propagated back from the tip
    (suffix products by the parallel scan, no loop along ``Z``); ``stiffness``, ``length``:
    the coordinates of the count, see :func:`conjugate_points` (the solver passes them).
    """
    return conjugate_points(T, D, m, stiffness, length).count


def unstable_mode_shape(T: np.ndarray, D: np.ndarray, m: np.ndarray,
                        stiffness: np.ndarray | None = None,
                        length: float = 1.0) -> np.ndarray | None:
    """``(n+1, 3)`` body rotation field ``xi(Z)`` of the most unstable mode, ``max |xi| = 1``
    (``None`` if the equilibrium is stable).

    The Jacobi field that vanishes at the conjugate point nearest the clamp: the buckling mode
    of the longest sub-rod that buckles (for a column just past its critical load, the mode
    of the whole column). It is the direction in which the solver perturbs an unstable
    equilibrium to find a stable neighbour (docs/physics.md Sec. 8.5).
    """
    cp = conjugate_points(T, D, m, stiffness, length)
    if cp.count == 0:
        return None
    k = int(np.max(cp.nodes))  # crossing between nodes k and k+1: nearest the tip
    Xq = cp.frames[:, :3]
    if stiffness is not None:  # back to q = xi (rad)
        Xq = Xq / np.sqrt(np.asarray(stiffness, dtype=float))[:, :, None]
    # The combination that is (nearly) clamped at the conjugate point.
    c = np.linalg.svd(Xq[k])[2][-1]
    xi = Xq @ c
    scale = float(np.max(np.linalg.norm(xi, axis=-1)))
    return xi / scale if scale > 0 and np.isfinite(scale) else None
