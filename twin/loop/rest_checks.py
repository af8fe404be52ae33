"""What every verdict checks about a rest the twin settled on, beyond "it stopped moving"
(issue 24; docs/twin.md "Trust at the edges").

* **Penetration** (:func:`penetration`): the settled capsules against every static obstacle
  with the spec's own exact signed distance (:mod:`twin.spec.obstacles`, the function the
  planner certifies clearance with, docs/physics.md Sec. 6.4). The twin's contacts are soft
  and discrete in time: a heavy arm can step through a thin prop and settle on the far side,
  or rest inside it. A surface deeper than :data:`PENETRATION_LIMIT` ``R0`` inside an obstacle
  is not a rest the contact model makes (its ``solimp`` width is ``0.01 R0``; resting contacts
  measure ``1e-4 .. 5e-3 R0``, docs/contact.md): the verdict is ``penetrated``.
* **Free objects** (:func:`object_penetration`): the same check against every free object
  (``[[objects]]``) at its pose after the settle (its shape moved to where the object rests):
  an arm settled inside a box it pushed is not a rest either. A free object is not checked for
  passing through during the settle (it moves with the arm; only the settled pose is judged).
* **Passing through** (:class:`PenetrationWatch`): during a settle the centreline itself
  entering an obstacle (``phi < 0``, a surface more than ``R0`` deep; each step's motion
  swept along straight lines, so a step that jumps a thin prop is seen) and the arm then
  settling clear of it: it went through, whatever the final pose looks like.
* **Stability** (:func:`rest_stability`): under loads the rest may be an unstable equilibrium
  (a straight column past buckling); the twin's stability test
  (:func:`twin.loop.dynamic.equilibrium_stability`) decides, and the loaded statics name the
  stable neighbour when they found one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.control.clearance import capsule_samples
from twin.loop.dynamic import Stability, equilibrium_stability
from twin.loop.verdicts import Verdict, message

#: Depth (a fraction of the arm's outer radius ``R0``) of the arm's surface inside an obstacle
#: beyond which a settled pose is ``penetrated``: 5 x the contact's ``solimp`` width (0.01 R0),
#: 10 x the deepest resting contact measured (5e-3 R0, a heavy SI arm on a thin prop).
PENETRATION_LIMIT = 0.05
# the capsule chain is sampled by twin.control.clearance.capsule_samples (CAPSULE_SAMPLES per
# capsule; the distance is 1-Lipschitz: between two samples dZ / (m - 1) apart it can be at
# most half that deeper)
#: At most this many poses between two steps where a step's sweep is checked.
MAX_SWEEP = 64


@dataclass(frozen=True)
class Penetration:
    """The deepest point of the arm inside one obstacle.

    Attributes:
        obstacle: its name (``[[obstacles]] name``, else ``obstacles[i]``).
        index: its index in the scenario's obstacles.
        depth: how far the arm's surface is inside it (length units; ``R0 - phi``).
        Z: the reference arc length of that point (``0 .. L``).
        step: the settle step it was seen at (``None``: the settled pose).
        passed_through: the centreline entered the obstacle during the settle and the arm
            settled clear of it.
        kind: ``"obstacle"`` (a static one; ``index`` into the scenario's obstacles) or
            ``"object"`` (a free object at its settled pose; ``index`` into its objects).
    """

    obstacle: str
    index: int
    depth: float
    Z: float
    step: int | None = None
    passed_through: bool = False
    kind: str = "obstacle"

    def to_dict(self) -> dict:
        return {"obstacle": self.obstacle, "index": self.index, "depth": self.depth,
                "Z": self.Z, "step": self.step, "passed_through": self.passed_through,
                "kind": self.kind}

    def describe(self, R0: float, L: float) -> str:
        if self.passed_through:
            return (f"the arm passed through obstacle {self.obstacle!r} during the settle (its "
                    f"centreline {self.depth - R0:.3g} inside at arc length Z = {self.Z:.4g} "
                    f"({self.Z / L:.3g} L), step {self.step}) and settled on the far side")
        what = "free object" if self.kind == "object" else "obstacle"
        return (f"the settled arm is {self.depth:.3g} ({self.depth / R0:.3g} R0) inside {what} "
                f"{self.obstacle!r} at arc length Z = {self.Z:.4g} ({self.Z / L:.3g} L), "
                f"beyond the contact model's {PENETRATION_LIMIT:g} R0")


def _name(ob, i: int) -> str:
    return ob.name or f"obstacles[{i}]"


def object_shapes(twin) -> tuple:
    """The free objects' shapes (:class:`~twin.spec.obstacles.FreeObject`) moved to their
    current poses (their geoms' ``geom_xpos``, ``geom_xmat``; in the frame of
    :meth:`~twin.sim.twin.Twin.scene_frame`), each a :mod:`twin.spec.obstacles` shape with its
    signed distance."""
    import dataclasses

    import mujoco

    from twin.spec.obstacles import Box, Cylinder

    c0, R0 = twin.scene_frame()
    prefix = twin.params.prefix if twin.hosted else ""
    out = []
    for i, ob in enumerate(twin.params.objects):
        gid = mujoco.mj_name2id(twin.model, mujoco.mjtObj.mjOBJ_GEOM, f"{prefix}object{i}")
        c = R0.T @ (twin.data.geom_xpos[gid] - c0)
        R = R0.T @ twin.data.geom_xmat[gid].reshape(3, 3)
        sh = ob.shape
        kw = {"center": tuple(float(v) for v in c)}
        if isinstance(sh, Box):  # the geom's frame is the box's (build: quat of rotation)
            kw["rotation"] = tuple(tuple(float(v) for v in row) for row in R)
        elif isinstance(sh, Cylinder):  # the geom's z is the cylinder's axis
            kw["axis"] = tuple(float(v) for v in R[:, 2])
        out.append(dataclasses.replace(sh, **kw))
    return tuple(out)


def object_penetration(twin) -> Penetration | None:
    """:func:`pose_penetration` of the twin's current pose into its free objects at their
    current poses (:func:`object_shapes`; ``kind = "object"``), or ``None``."""
    if not twin.params.objects:
        return None
    found = pose_penetration(twin.arm, twin.scene_nodes(), object_shapes(twin),
                             twin.rest.radii)
    if found is None:
        return None
    ob = twin.params.objects[found.index]
    return Penetration(ob.name or f"objects[{found.index}]", found.index, found.depth,
                       found.Z, kind="object")


def pose_depths(x, radii, L: float, obstacles) -> list[tuple[float, float, float]]:
    """Per obstacle ``(depth, Z, phi_min)`` of the capsule chain along ``x (N+1, 3)`` with
    radii ``radii (N,)``: the surface's deepest point inside it (``R0 - phi``, negative when
    clear), its arc length, and the centreline's smallest signed distance."""
    pts, Z = capsule_samples(np.asarray(x, dtype=float), L)
    radii = np.broadcast_to(np.asarray(radii, dtype=float), (len(pts),))
    out = []
    for ob in obstacles:
        phi, _ = ob.signed_distance(pts, gradient=False)
        depth = radii[:, None] - phi
        j = np.unravel_index(int(np.argmax(depth)), depth.shape)
        out.append((float(depth[j]), float(Z[j]), float(np.min(phi))))
    return out


def depths(twin, obstacles) -> list[tuple[float, float, float]]:
    """:func:`pose_depths` of the twin's current pose (its capsules' radii)."""
    return pose_depths(twin.scene_nodes(), twin.rest.radii, twin.arm.length, obstacles)


def pose_penetration(arm, x, obstacles, radii=None) -> Penetration | None:
    """The deepest penetration beyond :data:`PENETRATION_LIMIT` ``R0`` of the capsule chain
    along ``x (N+1, 3)`` (radii: the arm's outer radius at each segment's midpoint, as the
    twin's capsules) into any of ``obstacles``, or ``None``."""
    if not obstacles:
        return None
    if radii is None:
        from twin.model.section import section

        N = len(x) - 1
        radii = section(arm, (np.arange(N) + 0.5) * (arm.length / N)).outer
    limit = PENETRATION_LIMIT * arm.outer_radius
    worst = None
    found = pose_depths(x, radii, arm.length, obstacles)
    for i, (ob, (d, Z, _)) in enumerate(zip(obstacles, found, strict=True)):
        if d > limit and (worst is None or d > worst.depth):
            worst = Penetration(_name(ob, i), i, d, Z)
    return worst


def penetration(twin, obstacles=None) -> Penetration | None:
    """:func:`pose_penetration` of the twin's current pose into its static obstacles (or
    ``obstacles``)."""
    obstacles = twin.params.obstacles if obstacles is None else obstacles
    if not obstacles:
        return None
    return pose_penetration(twin.arm, twin.scene_nodes(), obstacles, twin.rest.radii)


class PenetrationWatch:
    """An ``on_step`` hook (:func:`twin.sim.run.settle`, :func:`~twin.sim.run.play_path`) that
    records, per obstacle, the deepest the centreline went inside it during the run (the
    wrapped hook ``inner`` is called first). :meth:`verdict` then judges the settled pose."""

    def __init__(self, twin, inner=None):
        self.twin, self.inner = twin, inner
        self.obstacles = tuple(twin.params.obstacles)
        self.entered: dict[int, tuple[float, float, int]] = {}  # i -> (phi_min, Z, step)
        self.step = 0
        self.waypoints: list[Penetration | None] = []  # one per settle closed (a path's)

    @property
    def watching(self) -> bool:
        """Whether there is anything to check: static obstacles or free objects."""
        return bool(self.obstacles) or bool(self.twin.params.objects)

    def __call__(self, tw, k):
        if self.inner is not None:
            self.inner(tw, k)
        if not self.watching:
            return
        if k == 0 and self.step > 0:  # the next waypoint starts from the last one's rest
            self.close()
        self.step = k
        if not self.obstacles:  # free objects only: their check is the settled pose's
            return
        pts, Z = capsule_samples(tw.scene_nodes(), tw.arm.length)
        prev, self._prev = getattr(self, "_prev", None), pts
        if k == 0 or prev is None:
            swept = pts[None]
        else:
            # the step's motion, swept: a thin obstacle can lie between two poses. Straight
            # lines between them, sampled at most R0 / 2 apart (phi is 1-Lipschitz)
            move = float(np.max(np.linalg.norm(pts - prev, axis=-1)))
            m = min(MAX_SWEEP, 1 + math.ceil(move / (0.5 * self.twin.arm.outer_radius)))
            t = np.linspace(0.0, 1.0, m + 1)[1:]
            swept = prev[None] + t[:, None, None, None] * (pts - prev)[None]
        for i, ob in enumerate(self.obstacles):
            phi, _ = ob.signed_distance(swept, gradient=False)
            phi = np.min(phi, axis=0)
            j = np.unravel_index(int(np.argmin(phi)), phi.shape)
            if phi[j] < 0 and phi[j] < self.entered.get(i, (0.0,))[0]:
                self.entered[i] = (float(phi[j]), float(Z[j]), self.step)

    def close(self) -> Penetration | None:
        """Judge the settle that just ended (:meth:`verdict`), keep it in :attr:`waypoints` and
        start watching the next one (a path's next waypoint starts from this rest)."""
        v = self.verdict()
        self.waypoints.append(v)
        self.entered.clear()
        self.step = 0
        self._prev = None
        return v

    def verdict(self) -> Penetration | None:
        """The settled pose's :func:`penetration`, else an obstacle the centreline entered
        during the run while the arm settled clear of it (out of contact: surface more than
        the penetration limit away), else the settled pose inside a free object
        (:func:`object_penetration`)."""
        now = penetration(self.twin, self.obstacles)
        if now is not None:
            return now
        if not self.entered:
            return object_penetration(self.twin)
        R0 = self.twin.arm.outer_radius
        final = depths(self.twin, self.obstacles)
        for i, (phi, Z, step) in sorted(self.entered.items()):
            if final[i][0] < -PENETRATION_LIMIT * R0:  # clear of it now: it went through
                return Penetration(_name(self.obstacles[i], i), i, R0 - phi, Z, step, True)
        return object_penetration(self.twin)


def rest_stability(twin, loads) -> Stability | None:
    """The stability of the twin's settled rest under ``loads``, or ``None`` without loads
    (the elastic energy alone is positive definite: the rest is stable).

    :func:`~twin.loop.dynamic.equilibrium_stability` takes its cheap stiffness test (``nv``
    inverse-dynamics calls) unless the twin carries an applied force or a contact; then the
    transition test (``2 nv`` steps and a ``2 nv`` eigenproblem: seconds at ``N = 40`` in
    water). The arm's buoyancy is the one applied force it need not see as such: on the arm's
    own bodies it is ``-(rho_f / rho)`` times their weight, the same generalized forces as
    gravity scaled by ``1 - rho_f / rho``, so without contacts, tip loads, payload, free
    objects or a host the stiffness test runs on the model with that gravity and no applied
    force and no fluid (at rest it exerts nothing; the same equilibrium, the same stiffness),
    then everything is restored."""
    if not loads.any:
        return None
    m, d = twin.model, twin.data
    plain = (loads.fluid_density > 0 and d.ncon == 0 and not twin.hosted
             and not twin.params.objects and loads.tip_mass == 0 and loads.tip_volume == 0
             and not np.any(loads.tip_force) and not np.any(loads.tip_moment))
    if not plain:
        return equilibrium_stability(twin)
    import mujoco

    from twin.spec.loads import density_of

    gravity, applied = m.opt.gravity.copy(), d.xfrc_applied.copy()
    fluid = float(m.opt.density), float(m.opt.viscosity)
    try:
        m.opt.gravity[:] = gravity * (1.0 - loads.fluid_density / density_of(twin.arm, loads))
        d.xfrc_applied[:] = 0.0
        # at rest the fluid's forces and their derivatives in q vanish: not computed
        m.opt.density, m.opt.viscosity = 0.0, 0.0
        mujoco.mj_forward(m, d)
        return equilibrium_stability(twin, "stiffness")
    finally:
        m.opt.gravity[:] = gravity
        m.opt.density, m.opt.viscosity = fluid
        d.xfrc_applied[:] = applied
        mujoco.mj_forward(m, d)


def unstable_rest_cause(stab: Stability, where: str, neighbour: str = "") -> str:
    """The cause of an ``unstable_equilibrium`` verdict (docs/physics.md Sec. 8.5, 11)."""
    return message(Verdict.UNSTABLE_EQUILIBRIUM, where=f" {where}" if where else "",
                   modes=stab.growing_modes, growth=stab.growth,
                   neighbour=f"; {neighbour}" if neighbour else "")


__all__ = ["PENETRATION_LIMIT", "Penetration", "PenetrationWatch", "depths",
           "object_penetration", "object_shapes", "penetration", "pose_depths",
           "pose_penetration", "rest_stability", "unstable_rest_cause"]
