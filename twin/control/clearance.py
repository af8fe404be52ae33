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


__all__ = ["body_clearance", "clearance", "lipschitz_margin"]
