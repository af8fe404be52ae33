"""Force balance of a twin in contact: are the contact forces it reports the forces that hold it?

A settled twin touching obstacles reports contact forces (:mod:`twin.sim.contacts`). Two checks
that they are right, both independent of MuJoCo's constraint solver (docs/contact.md):

* *reloaded twin*: the same twin without obstacles, loaded by the reported forces as dead loads
  on the arm bodies, settles to the same centerline (agreement to the settle and solver
  tolerances: the forces are exactly those acting);
* *statics*: when every contact is on the last segment, the loaded Kirchhoff rod
  (:func:`twin.model.rod.equilibrium`, docs/physics.md Sec. 8) with the reported forces' sum as a
  tip force and their moment about the tip as a tip moment reproduces the twin's centerline to
  the twin's discretisation error (second order in ``N``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np

from twin.model.rod import equilibrium
from twin.sim.contacts import active_contacts
from twin.sim.run import settle
from twin.sim.twin import Twin


@dataclass(frozen=True)
class ArmContactLoads:
    """The contact forces on the arm at one state (world frame).

    Attributes:
        body: ``(n,)`` arm segment index (0..N-1) or ``N`` for the tip body, per contact.
        point: ``(n, 3)`` contact points.
        force: ``(n, 3)`` force on the arm.
    """

    body: np.ndarray
    point: np.ndarray
    force: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.force.sum(axis=0) if len(self.force) else np.zeros(3)


def arm_contact_loads(twin: Twin) -> ArmContactLoads:
    """Every active contact that involves an arm capsule, as a force on the arm (after
    :meth:`Twin.forward`)."""
    m = twin.model
    lay = twin.layout
    body, point, force = [], [], []
    for c in active_contacts(m, twin.data):
        for geom, sign in ((c.geom1, -1.0), (c.geom2, 1.0)):
            if lay.is_arm_geom(geom):
                body.append(geom - lay.geom.start)
                point.append(c.position)
                force.append(sign * c.force)
    return ArmContactLoads(np.array(body, dtype=int), np.array(point).reshape(-1, 3),
                           np.array(force).reshape(-1, 3))


@dataclass(frozen=True)
class ForceBalance:
    """Whether a settled twin's contact forces balance it (module docstring).

    Attributes:
        total_force: ``(3,)`` sum of the contact forces on the arm.
        count: contacts on the arm.
        reloaded_error: largest node distance between the twin and the obstacle-free twin
            loaded by the contact forces, over ``L``.
        reloaded_settled: whether the reloaded twin settled.
        statics_error: largest node distance to the loaded statics with the contacts as a tip
            load, over ``L`` (``None`` unless every contact is on the last segment).
    """

    total_force: np.ndarray
    count: int
    reloaded_error: float
    reloaded_settled: bool
    statics_error: float | None


def _body_wrenches(twin: Twin, loads: ArmContactLoads) -> np.ndarray:
    """``(N + 1, 6)`` force and torque about each arm body's centre of mass."""
    out = np.zeros((twin.n_segments + 1, 6))
    xipos = twin.data.xipos[twin.layout.chain]
    for b, p, f in zip(loads.body, loads.point, loads.force, strict=True):
        out[b, :3] += f
        out[b, 3:] += np.cross(p - xipos[b], f)
    return out


def force_balance(twin: Twin, *, tol: float = 1e-9, max_steps: int = 20000,
                  statics_steps: int = 400) -> ForceBalance:
    """Check a settled twin's contact forces (module docstring). ``twin`` is not changed.

    Args:
        twin: a twin at rest in contact (e.g. after :func:`twin.sim.run.settle`).
        tol: settle tolerance of the reloaded twin (fraction of ``L``).
        max_steps: its step budget.
        statics_steps: RKMK4 intervals of the statics (its own error ~1e-12 L at 400).
    """
    if twin.hosted:
        raise ValueError("force_balance checks a standalone twin (no host model)")
    twin.forward()
    loads = arm_contact_loads(twin)
    L = twin.arm.length
    x_twin = twin.node_positions()
    g = twin.rest_gamma
    free = Twin(twin.arm, dataclasses.replace(twin.params, obstacles=(), objects=()), g)
    free.data.xfrc_applied[free.layout.chain] += _body_wrenches(twin, loads)
    # start from the contact state: the same shape, at rest
    free.data.qpos[:] = twin.data.qpos[: free.model.nq]
    mujoco.mj_forward(free.model, free.data)
    res = settle(free, g, reset=False, tol=tol, max_steps=max_steps)
    reloaded = float(np.max(np.linalg.norm(res.centerline - x_twin, axis=1))) / L
    statics = None
    if len(loads.body) and np.all(loads.body >= twin.n_segments - 1):
        tip = x_twin[-1]
        moment = np.sum(np.cross(loads.point - tip, loads.force), axis=0)
        p_loads = twin.params.loads
        tip_loads = dataclasses.replace(
            p_loads, tip_force=tuple(np.asarray(p_loads.tip_force) + loads.total),
            tip_moment=tuple(np.asarray(p_loads.tip_moment) + moment))
        eq = equilibrium(twin.arm, g, tip_loads, n_steps=statics_steps)
        idx = np.rint(np.linspace(0, statics_steps, twin.n_segments + 1)).astype(int)
        statics = float(np.max(np.linalg.norm(eq.r[idx] - x_twin, axis=1))) / L
    return ForceBalance(total_force=loads.total, count=len(loads.body),
                        reloaded_error=reloaded, reloaded_settled=bool(res.settled),
                        statics_error=statics)


__all__ = ["ArmContactLoads", "ForceBalance", "arm_contact_loads", "force_balance"]
