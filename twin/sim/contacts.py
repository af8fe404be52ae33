"""Contacts between the arm and the obstacles, read from the twin's current ``data``: the one
definition that run results, recordings and verdicts share."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class Contact:
    """One active contact (world frame; MuJoCo's ``mj_contactForce``)."""

    position: np.ndarray  # (3,)
    normal: np.ndarray  # (3,) the contact frame's first axis
    penetration: float  # depth (length units, >= 0 when touching)
    normal_force: float
    geom1: int
    geom2: int
    #: (3,) world-frame force of the contact (normal and friction) acting on ``geom2``; the
    #: force on ``geom1`` is its negative (MuJoCo's contact frame: the normal points from
    #: ``geom1`` to ``geom2``).
    force: np.ndarray | None = None


@dataclass(frozen=True)
class ContactSummary:
    """Contacts between the arm and the obstacles at one state.

    Attributes:
        count: number of active contacts.
        max_penetration: largest penetration depth (length units; 0 without contact).
        max_normal_force: largest normal force of one contact.
        total_normal_force: sum of the normal forces (a contact near a joint touches two
            capsules and is shared between them).
    """

    count: int
    max_penetration: float
    max_normal_force: float
    total_normal_force: float = 0.0

    def as_dict(self) -> dict:
        return {"count": self.count, "max_penetration": self.max_penetration,
                "max_normal_force": self.max_normal_force,
                "total_normal_force": self.total_normal_force}


def active_contacts(model: mujoco.MjModel, data: mujoco.MjData) -> list[Contact]:
    """The contacts that carry a constraint (excluded and inactive ones are skipped)."""
    f = np.zeros(6)
    out = []
    for i in range(data.ncon):
        c = data.contact[i]
        if c.efc_address < 0 or c.exclude != 0:
            continue
        mujoco.mj_contactForce(model, data, i, f)
        out.append(Contact(position=c.pos.copy(), normal=c.frame[:3].copy(),
                           penetration=-float(c.dist), normal_force=float(f[0]),
                           geom1=int(c.geom1), geom2=int(c.geom2),
                           force=c.frame.reshape(3, 3).T @ f[:3]))
    return out


def summarize(contacts: list[Contact]) -> ContactSummary:
    """Count, deepest penetration, largest and total normal force of ``contacts``."""
    return ContactSummary(
        count=len(contacts),
        max_penetration=max((c.penetration for c in contacts), default=0.0),
        max_normal_force=max((c.normal_force for c in contacts), default=0.0),
        total_normal_force=float(sum(c.normal_force for c in contacts)))


__all__ = ["Contact", "ContactSummary", "active_contacts", "summarize"]
