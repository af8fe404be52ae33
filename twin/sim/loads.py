"""The loads of :class:`~twin.spec.loads.Loads` in the twin, each applied in one place
(docs/physics.md Sec. 8, 10).

=====================  ====================================================================
load                   how the twin carries it (:class:`TwinLoads`)
=====================  ====================================================================
``gravity``            ``opt.gravity`` (:meth:`TwinLoads.set_options`), rotated into a host's world
``density``            the bodies' masses (:func:`twin.sim.params.mass_section`)
``tip_mass``           the tip body's mass (:func:`twin.sim.build.build_spec`)
``tip_volume``,        buoyancy: ``xfrc_applied`` on every arm body at its centre of mass
``fluid_density``      (:meth:`TwinLoads.wrenches`); and ``opt.density`` for the drag
``fluid_viscosity``    ``opt.viscosity`` (MuJoCo's ellipsoid fluid model on the capsules)
(free objects)         buoyancy ``-fluid_density V g`` (:meth:`TwinLoads.object_buoyancy`),
                       drag: the ellipsoid model (``build.object_fluid_coefficients``)
``tip_force``,         ``xfrc_applied`` on the tip body, rotated into a host's world
``tip_moment``
=====================  ====================================================================

MuJoCo adds no buoyancy of its own (its fluid model is drag only), so it is counted once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.spec.arm import Arm
from twin.spec.loads import Loads, density_of


@dataclass(frozen=True)
class TwinLoads:
    """The scenario's loads as the twin applies them, in the model's world.

    Attributes:
        loads: the scenario's loads (in the arm's frame).
        rotation: ``(3, 3)`` the arm's frame in the world (a host's mount at ``qpos0``), or
            ``None`` for the standalone twin (the world is the arm's frame).
    """

    loads: Loads
    rotation: np.ndarray | None = None

    def _world(self, v) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        return v if self.rotation is None else self.rotation @ v

    @property
    def gravity(self) -> np.ndarray:
        return self._world(self.loads.gravity)

    @property
    def tip_force(self) -> np.ndarray:
        """The dead tip force in the world (the payload's weight is gravity on its mass)."""
        return self._world(self.loads.tip_force)

    @property
    def tip_moment(self) -> np.ndarray:
        return self._world(self.loads.tip_moment)

    def set_options(self, opt) -> None:
        """Gravity and the surrounding fluid into ``mjOption`` ``opt`` (docs/physics.md
        Sec. 10: MuJoCo's fluid drag on the segments, :func:`twin.sim.build.fluid_coefficients`)."""
        opt.gravity = self.gravity
        if self.loads.fluid:
            opt.density = self.loads.fluid_density
            opt.viscosity = self.loads.fluid_viscosity

    def buoyancy(self, arm: Arm, body_mass: np.ndarray, gravity: np.ndarray) -> np.ndarray:
        """Buoyancy of each arm body ``(N + 1, 3)``: ``-fluid_density / rho`` times its arm mass
        times gravity, applied at its centre of mass (the centroid of a uniform segment; the
        payload displaces ``tip_volume``), so the weight per length is ``(rho - fluid_density)
        A g`` as in the statics (docs/physics.md Sec. 8). ``body_mass``: the chain's bodies'
        masses, the tip's with the payload; ``gravity``: the model's."""
        loads = self.loads
        if loads.fluid_density == 0.0:
            return np.zeros((len(body_mass), 3))
        mass = np.array(body_mass)
        mass[-1] -= loads.tip_mass
        ratio = loads.fluid_density / density_of(arm, loads)
        displaced = ratio * mass  # the arm's; the payload's own volume at the tip
        displaced[-1] += loads.fluid_density * loads.tip_volume
        return -displaced[:, None] * np.asarray(gravity)[None, :]

    def object_buoyancy(self, volumes, gravity: np.ndarray) -> np.ndarray:
        """``(K, 6)`` ``xfrc_applied`` rows of the free objects (:class:`~twin.spec.obstacles.
        FreeObject`, volumes ``V (K,)``): ``-fluid_density V g`` at each centre of mass, the
        centroid of a uniform object (docs/physics.md Sec. 10.1); zero in air."""
        V = np.asarray(volumes, dtype=float)
        out = np.zeros((len(V), 6))
        out[:, :3] = -self.loads.fluid_density * V[:, None] * np.asarray(gravity)[None, :]
        return out

    def wrenches(self, arm: Arm, body_mass: np.ndarray, gravity: np.ndarray) -> np.ndarray:
        """``(N + 1, 6)`` the forces and torques the twin applies to its chain's bodies
        (``xfrc_applied`` rows, at the centres of mass): buoyancy on every body, the tip force
        and moment on the tip body."""
        out = np.zeros((len(body_mass), 6))
        out[:, :3] = self.buoyancy(arm, body_mass, gravity)
        out[-1, :3] += self.tip_force
        out[-1, 3:] = self.tip_moment
        return out


__all__ = ["TwinLoads"]
