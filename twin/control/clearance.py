"""Clearance of the arm's body from the obstacles (docs/physics.md Sec. 6): a certificate, not a
sample test.

The arm's body is the tube of radius ``R0`` around its centerline; it clears an obstacle when
``phi(r(Z)) >= R0`` for every ``Z`` (every ball of radius ``R0`` on the centerline is outside, so
every cross-section disk is). The obstacles' exact signed distances ``phi``
(:mod:`twin.spec.obstacles`) are 1-Lipschitz and the centerline has speed ``|zeta_hat|``
(paper Eq. 1), so samples on a grid bound the clearance everywhere in between
(:func:`body_clearance`).
"""

from __future__ import annotations

import numpy as np

#: Points per capsule of a chain (node ``k`` to node ``k+1``, both ends included) where a
#: pose's distance to the obstacles is sampled (the twin's rest checks and timed plays).
CAPSULE_SAMPLES = 9


def capsule_samples(x: np.ndarray, L: float,
                    per_capsule: int = CAPSULE_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """``(points (N, m, 3), Z (N, m))``: ``m = per_capsule`` samples along every capsule axis
    of the chain through ``x (N+1, 3)`` (node ``k`` to node ``k+1``) and their reference arc
    lengths on an arm of length ``L`` (uniform nodes)."""
    t = np.linspace(0.0, 1.0, per_capsule)
    pts = x[:-1, None, :] + t[None, :, None] * (x[1:] - x[:-1])[:, None, :]
    N = len(x) - 1
    return pts, (np.arange(N)[:, None] + t[None, :]) * (L / N)


def clearance(obstacles, x: np.ndarray, body_radius: float = 0.0):
    """Smallest ``phi(x) - body_radius`` over ``obstacles`` for points ``x (..., 3)``, with the
    index of the nearest obstacle; ``+inf`` and ``-1`` when there are none."""
    x = np.asarray(x, dtype=float)
    best = np.full(x.shape[:-1], np.inf)
    which = np.full(x.shape[:-1], -1)
    for i, ob in enumerate(obstacles):
        phi, _ = ob.signed_distance(x, gradient=False)
        closer = phi - body_radius < best
        best = np.where(closer, phi - body_radius, best)
        which = np.where(closer, i, which)
    return best, which


def lipschitz_margin(zeta_hat, spacing: float):
    """How far the centerline can stray from its nearest sample: ``|zeta_hat| * spacing / 2``.

    The centerline has constant speed ``|r'(Z)| = |zeta_hat|`` (Eq. 1), so every point is within
    arclength ``|zeta_hat| h / 2`` of a sample on a grid of spacing ``h``; with 1-Lipschitz
    signed distances, ``min_Z phi(r(Z)) >= min_j phi(r(Z_j)) - |zeta_hat| h / 2``.
    """
    return np.abs(zeta_hat) * spacing / 2


def body_clearance(obstacles, r: np.ndarray, zeta_hat, body_radius: float, spacing: float):
    """Clearance of the whole body for centerlines ``r (..., nZ, 3)`` sampled on a uniform grid
    of spacing ``spacing`` over ``[0, L]``.

    ``zeta_hat`` is ``(..., nZ)`` on the same samples (the margin uses ``max_Z |zeta_hat|``: the
    fastest the centerline moves) or one value per centerline ``(...)``.

    Returns ``(sampled, certified)``, each ``(...)``: the smallest ``phi - R0`` over the samples,
    and a lower bound on it over every ``Z`` in ``[0, L]`` (``sampled`` minus the Lipschitz
    margin). ``certified >= 0`` proves the body clears every obstacle; ``sampled < 0`` proves it
    does not.
    """
    c, _ = clearance(obstacles, r, body_radius)
    sampled = np.min(c, axis=-1)
    zeta_hat = np.asarray(zeta_hat)
    if zeta_hat.ndim == r.ndim - 1:  # zeta_hat along the arm: its fastest speed
        zeta_hat = np.max(np.abs(zeta_hat), axis=-1)
    return sampled, sampled - lipschitz_margin(zeta_hat, spacing)


__all__ = ["CAPSULE_SAMPLES", "body_clearance", "capsule_samples", "clearance",
           "lipschitz_margin"]
