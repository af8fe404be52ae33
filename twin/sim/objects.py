"""Free objects in the running twin (``[[objects]]``, :class:`~twin.spec.obstacles.FreeObject`):
their pose, the contact force on each, and whether each ended where intended.

Positions in results and verdicts are in the arm's frame (the scenario's: the world of the
standalone twin, the mount's in a host, :meth:`twin.sim.twin.Twin.to_arm_frame`); the
recordings draw them in the world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.sim.contacts import active_contacts
from twin.sim.twin import Twin


def object_bodies(twin: Twin) -> np.ndarray:
    """Body ids ``(K,)`` of the twin's free objects, in ``params.objects`` order."""
    prefix = twin.params.prefix if twin.hosted else ""
    return np.array([twin.model.body(f"{prefix}object{i}").id
                     for i in range(len(twin.params.objects))], dtype=int)


@dataclass(frozen=True)
class ObjectState:
    """The free objects now (world frame).

    Attributes:
        names: the objects' names (``object{i}`` when unnamed).
        position: ``(K, 3)`` centres; quat: ``(K, 4)`` orientations ``(w, x, y, z)``.
        contact_force: ``(K, 3)`` sum of the contact forces on each object.
    """

    names: tuple[str, ...]
    position: np.ndarray
    quat: np.ndarray
    contact_force: np.ndarray


def object_state(twin: Twin) -> ObjectState:
    """Poses and contact forces of the free objects from the current ``data`` (after
    :meth:`Twin.forward` for contacts consistent with the state)."""
    ids = object_bodies(twin)
    m, d = twin.model, twin.data
    force = np.zeros((len(ids), 3))
    if len(ids):
        row = {int(b): k for k, b in enumerate(ids)}
        for c in active_contacts(m, d):
            for geom, sign in ((c.geom1, -1.0), (c.geom2, 1.0)):
                k = row.get(int(m.geom_bodyid[geom]))
                if k is not None:
                    force[k] += sign * c.force
    names = tuple(ob.name or f"object{i}" for i, ob in enumerate(twin.params.objects))
    return ObjectState(names=names, position=d.xpos[ids].copy(), quat=d.xquat[ids].copy(),
                       contact_force=force)


@dataclass(frozen=True)
class ObjectOutcome:
    """Where one free object ended, against its target (arm frame, length units).

    ``reached`` is ``None`` when the object has no target (nothing was checked)."""

    name: str
    position: np.ndarray
    start: np.ndarray
    target: np.ndarray | None
    error: float | None
    tolerance: float | None
    reached: bool | None

    def as_dict(self) -> dict:
        return {"name": self.name, "position": self.position.tolist(),
                "start": self.start.tolist(),
                "target": None if self.target is None else self.target.tolist(),
                "error": self.error, "tolerance": self.tolerance, "reached": self.reached}


def object_outcomes(twin: Twin) -> tuple[ObjectOutcome, ...]:
    """Each free object's final position (arm frame) against its scenario target."""
    st = object_state(twin)
    out = []
    for name, x, ob in zip(st.names, twin.to_arm_frame(st.position), twin.params.objects,
                           strict=True):
        if ob.target is None:
            out.append(ObjectOutcome(name, x, ob.center, None, None, None, None))
            continue
        target = np.asarray(ob.target, dtype=float)
        err = float(np.linalg.norm(x - target))
        out.append(ObjectOutcome(name, x, ob.center, target, err, float(ob.target_tolerance),
                                 err <= ob.target_tolerance))
    return tuple(out)


__all__ = ["ObjectOutcome", "ObjectState", "object_bodies", "object_outcomes", "object_state"]
