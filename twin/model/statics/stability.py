"""Stability of a loaded equilibrium: the Jacobi conjugate-point test (docs/physics.md
Sec. 8)."""

from __future__ import annotations

import numpy as np

from twin.lie import hat, prefix_products


def jacobi_frames(T: np.ndarray, D: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``(n+1, 6, 3)`` Jacobi frames ``[X_q; X_p]`` at the nodes in canonical coordinates.

    Columns: the linearised equilibria with ``xi(L) = e_j``, ``mu(L) = 0``, propagated from the
    tip by the inverse interval transfer matrices, then mapped to ``q = xi``,
    ``p = D^T mu + [m_b]_x xi / 2``. Only in these coordinates is the Jacobi system Hamiltonian,
    so that the frames are Lagrangian (``X^T J X = 0``) and ``W`` in :func:`unstable_modes` is
    unitary.
    """
    n = len(T)
    Tinv = np.linalg.inv(T)
    V = prefix_products(Tinv[::-1], left=True)[::-1]  # V_k = Tinv_k Tinv_{k+1} ... Tinv_{n-1}
    Y = np.empty((n + 1, 6, 3))
    Y[:n] = V[:, :, :3]
    Y[n] = 0.0
    Y[n, :3] = np.eye(3)
    mb = np.einsum("kji,kj->ki", D, m)
    X = np.empty_like(Y)
    X[:, :3] = Y[:, :3]
    X[:, 3:] = 0.5 * hat(mb) @ Y[:, :3] + np.swapaxes(D, -1, -2) @ Y[:, 3:]
    return X


def unstable_modes(T: np.ndarray, D: np.ndarray, m: np.ndarray) -> int:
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
    determinant test would miss). Equilibrium is stable iff the count is 0.

    The frames come from the interval transfer matrices ``T`` propagated back from the tip
    (suffix products by the parallel scan, no loop along ``Z``).
    """
    n = len(T)
    Q = np.linalg.qr(jacobi_frames(T, D, m))[0]
    U = Q[:, :3] + 1j * Q[:, 3:]
    phase = np.sort(np.angle(np.linalg.eigvals(U @ np.swapaxes(U, -1, -2))), axis=-1)
    old, new = phase[1:], phase[:-1]  # walking from the tip (node k+1) to the clamp (node k)
    # Match eigenvalues of neighbouring nodes: they move little per step and keep their cyclic
    # order, so the best of the 3 cyclic shifts (least total angular motion) pairs them.
    best_cost = np.full(n, np.inf)
    move = np.zeros_like(old)
    for shift in range(3):
        d = np.angle(np.exp(1j * (np.roll(new, shift, axis=-1) - old)))
        cost = np.abs(d).sum(axis=-1)
        better = cost < best_cost
        best_cost = np.where(better, cost, best_cost)
        move = np.where(better[:, None], d, move)
    crossings = np.sum(old + move > np.pi) - np.sum(old + move <= -np.pi)
    return max(int(crossings), 0)
