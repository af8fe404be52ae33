"""Section integrals of the load-bearing cross-section at any ``Z`` (docs/physics.md Sec. 3).

    K0 = int E dA,   K1 = K2 = int E X^2 dA,   K3 = int G R^2 dA  (G = E / (2 (1 + nu))),
    A  = int dA,     J = int R^2 dA,           R0 = the outer radius

over the rings and, for a filled arm, the passive material that fills the core and every gap
between rings up to ``R0`` (the core takes ``core_young``/``core_poisson``, by default the
innermost ring's). Tapered arms (Sec. 5) take the local radii ``R1(Z)``, ``R2(Z)``. Every caller
(strains, the statics, the twin's joints and masses, gravity numbers) reads these numbers here.

The Mathematica reference code adds ``E pi R0^4/4`` once per ring for filled arms, counting the
section ``M`` times; twin follows the integrals (docs/model.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from twin.spec.arm import Arm


@dataclass(frozen=True)
class Section:
    """Section integrals, each shaped like the ``Z`` they were taken at (scalars at one ``Z``).

    Attributes:
        K: ``(..., 4)`` stiffnesses ``K0`` (axial ``EA``), ``K1 = K2`` (bending ``EI``), ``K3``
            (torsion ``GJ``).
        area: load-bearing area ``A`` (mass per reference length = density * area).
        polar: polar moment of area ``J = int R^2 dA`` (rotary inertia per length / density).
        outer: outer radius ``R0``.
    """

    K: np.ndarray
    area: np.ndarray
    polar: np.ndarray
    outer: np.ndarray


def _parts(arm: Arm, Z: np.ndarray):
    """``(R1, R2, E, nu)`` of every load-bearing annulus at ``Z (nZ,)``: the rings innermost
    first, then (filled arms) the core and the gaps between rings (zero-width gaps add 0)."""
    R1, R2 = arm.radii(Z)
    for i, ring in enumerate(arm.rings):
        yield R1[i], R2[i], ring.young, ring.poisson
    if arm.filled:
        E = arm.core_young if arm.core_young is not None else arm.rings[0].young
        nu = arm.core_poisson if arm.core_poisson is not None else arm.rings[0].poisson
        inner = np.concatenate([np.zeros((1, len(Z))), R2[:-1]])
        for lo, hi in zip(inner, R1, strict=True):
            yield lo, hi, E, nu


def _integrals(arm: Arm, Z: np.ndarray) -> Section:
    K = np.zeros((len(Z), 4))
    area = np.zeros(len(Z))
    polar = np.zeros(len(Z))
    for r1, r2, E, nu in _parts(arm, Z):
        I = np.pi * (r2**4 - r1**4) / 4
        K[:, 0] += E * np.pi * (r2**2 - r1**2)
        K[:, 1] += E * I
        K[:, 3] += E * I / (1 + nu)
        area += np.pi * (r2**2 - r1**2)
        polar += np.pi * (r2**4 - r1**4) / 2
    K[:, 2] = K[:, 1]
    return Section(K=K, area=area, polar=polar, outer=np.max(arm.radii(Z)[1], axis=0))


@lru_cache(maxsize=256)
def _at_point(arm: Arm, Z: float) -> Section:
    s = _integrals(arm, np.array([Z]))
    out = Section(K=s.K[0], area=float(s.area[0]), polar=float(s.polar[0]),
                  outer=float(s.outer[0]))
    out.K.setflags(write=False)
    return out


def section(arm: Arm, Z=0.0) -> Section:
    """The section integrals at ``Z`` (a number, default the clamp ``Z = 0``: cached, scalar
    fields and ``K (4,)``; or an array ``(nZ,)``: fields ``(nZ,)`` and ``K (nZ, 4)``)."""
    if np.ndim(Z) == 0:
        return _at_point(arm, float(Z))
    return _integrals(arm, np.asarray(Z, dtype=float))


__all__ = ["Section", "section"]
