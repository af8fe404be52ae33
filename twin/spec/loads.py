"""External loads on the arm (docs/physics.md Sec. 8): the one ``Loads`` every stage uses.

The scenario's ``[loads]`` table, the loaded statics (:mod:`twin.model.statics`), the MuJoCo
twin and loaded reachability clouds all take this dataclass. Loads are dead loads in the world
frame (the clamp's ``d3`` is ``+z``), in the arm's units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from twin.errors import SpecError
from twin.spec.arm import Arm

Vec3 = tuple[float, float, float]
_ZERO: Vec3 = (0.0, 0.0, 0.0)


def _vec3(value, name: str) -> Vec3:
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise SpecError(f"loads.{name}", f"got {value!r}, expected a finite 3-vector")
    return tuple(float(x) for x in a)


@dataclass(frozen=True)
class Loads:
    """Dead loads (world frame).

    Attributes:
        gravity: gravitational acceleration; the distributed load is ``rho A(Z) gravity`` per
            unit reference length.
        density: mass per unit reference volume ``rho``; ``None`` takes the arm's
            ``density`` (an error under gravity if the arm has none either, see
            :func:`density_of`).
        tip_mass: point mass at ``Z = L``; adds ``tip_mass * gravity`` to the tip force.
        tip_volume: volume of the payload ``tip_mass`` (0: none): in a fluid it is buoyed by
            ``fluid_density * tip_volume * gravity`` (its weight becomes
            :attr:`tip_net_mass` ``* gravity``; its inertia stays ``tip_mass``).
        tip_force: dead force at ``Z = L``.
        tip_moment: dead moment at ``Z = L``.
        fluid_density: density of a surrounding fluid (0: none, in air to the model's
            accuracy): buoyancy makes the weight per length ``(rho - fluid_density) A(Z) g``
            (:func:`net_density`), in the statics and in the twin alike. The tip mass is a
            point mass and displaces nothing.
        fluid_viscosity: dynamic viscosity of the surrounding fluid (the arm's units: Pa s in
            SI; fresh water 1.0e-3 at 20 C). With ``fluid_density`` it sets the twin's fluid
            drag (MuJoCo's ellipsoid fluid model, docs/physics.md Sec. 10 (10.1)-(10.3)); the
            statics are quasi-static and do not see it. 0: no viscous (linear) drag.
    """

    gravity: Vec3 = _ZERO
    density: float | None = None
    tip_mass: float = 0.0
    tip_force: Vec3 = _ZERO
    tip_moment: Vec3 = _ZERO
    fluid_density: float = 0.0
    fluid_viscosity: float = 0.0
    tip_volume: float = 0.0

    def __post_init__(self):
        for name in ("gravity", "tip_force", "tip_moment"):
            object.__setattr__(self, name, _vec3(getattr(self, name), name))
        if self.density is not None:
            if not (math.isfinite(self.density) and self.density > 0):
                raise SpecError("loads.density", f"got {self.density!r}, expected 0 < density")
            object.__setattr__(self, "density", float(self.density))
        if not (math.isfinite(self.tip_mass) and self.tip_mass >= 0):
            raise SpecError("loads.tip_mass", f"got {self.tip_mass!r}, expected tip_mass >= 0")
        object.__setattr__(self, "tip_mass", float(self.tip_mass))
        if not (math.isfinite(self.fluid_density) and self.fluid_density >= 0):
            raise SpecError("loads.fluid_density",
                            f"got {self.fluid_density!r}, expected fluid_density >= 0")
        object.__setattr__(self, "fluid_density", float(self.fluid_density))
        if not (math.isfinite(self.fluid_viscosity) and self.fluid_viscosity >= 0):
            raise SpecError("loads.fluid_viscosity",
                            f"got {self.fluid_viscosity!r}, expected fluid_viscosity >= 0")
        object.__setattr__(self, "fluid_viscosity", float(self.fluid_viscosity))
        if not (math.isfinite(self.tip_volume) and self.tip_volume >= 0):
            raise SpecError("loads.tip_volume",
                            f"got {self.tip_volume!r}, expected tip_volume >= 0")
        object.__setattr__(self, "tip_volume", float(self.tip_volume))

    @property
    def tip_net_mass(self) -> float:
        """The payload's mass less the fluid it displaces, ``tip_mass - fluid_density *
        tip_volume`` (negative: it floats): what its weight acts with (docs/physics.md Sec. 8)."""
        return self.tip_mass - self.fluid_density * self.tip_volume

    @property
    def tip_load(self) -> np.ndarray:
        """Total dead force at the tip, ``n(L) = tip_force + tip_net_mass * gravity``."""
        return np.asarray(self.tip_force) + self.tip_net_mass * np.asarray(self.gravity)

    @property
    def fluid(self) -> bool:
        """Whether a surrounding fluid drags the twin (``fluid_density`` or ``fluid_viscosity``
        nonzero; docs/physics.md Sec. 10)."""
        return self.fluid_density > 0 or self.fluid_viscosity > 0

    @property
    def any(self) -> bool:
        """Whether any load acts (gravity, tip force or moment, or a weighed tip mass)."""
        return bool(np.any(self.gravity) or np.any(self.tip_force) or np.any(self.tip_moment))

    def scaled(self, factor: float) -> Loads:
        """Every load times ``factor`` (the masses stay; gravity scales): load continuation."""
        return Loads(gravity=tuple(factor * g for g in self.gravity), density=self.density,
                     tip_mass=self.tip_mass, tip_force=tuple(factor * f for f in self.tip_force),
                     tip_moment=tuple(factor * m for m in self.tip_moment),
                     fluid_density=self.fluid_density, fluid_viscosity=self.fluid_viscosity,
                     tip_volume=self.tip_volume)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: How each field of :class:`Loads` is read from a ``[loads]`` table (``twin.spec.scenario``): a
#: 3-vector (``size``) or a number with its bound; the one list a new load is added to there.
FIELDS: dict[str, dict] = {
    "gravity": {"size": 3}, "density": {"gt": 0.0}, "tip_mass": {"ge": 0.0},
    "tip_force": {"size": 3}, "tip_moment": {"size": 3}, "fluid_density": {"ge": 0.0},
    "fluid_viscosity": {"ge": 0.0}, "tip_volume": {"ge": 0.0},
}


def density_of(arm: Arm, loads: Loads) -> float:
    """The density the loads act on: ``loads.density``, else ``arm.density``; without either
    the weight would be arbitrary, which is an error under gravity (else 1, where it only sets
    the time scale of the twin)."""
    if loads.density is not None:
        return loads.density
    if arm.density is not None:
        return arm.density
    if any(loads.gravity):
        raise SpecError("loads.density", "no density given (neither [loads] density nor "
                        "arm.density) but gravity is nonzero: the weight would be arbitrary")
    return 1.0


def net_density(arm: Arm, loads: Loads) -> float:
    """``rho - fluid_density``: the density the weight acts with once buoyancy is counted
    (negative: the arm floats up). The mass, for the twin's dynamics, is ``rho`` itself."""
    return density_of(arm, loads) - loads.fluid_density


__all__ = ["FIELDS", "Loads", "density_of", "net_density"]
