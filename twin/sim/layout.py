"""Where the twin's chain lives in a compiled model: its bodies, geoms, joints, DOFs, actuators
and state ranges, resolved once by name (the names of :mod:`twin.sim.build`).

:class:`Layout` is the public map every part of ``sim`` that writes or reads the chain uses
(:class:`twin.sim.twin.Twin` for the rest configuration, :mod:`twin.sim.springs` for the
spring drive, :mod:`twin.sim.balance` for the contact forces on the arm), so none of them needs
another's private state.
"""

from __future__ import annotations

import mujoco
import numpy as np


class Layout:
    """Model addresses of the chain of ``n`` segments, resolved once by name.

    Attributes:
        seg: body ids of the segments ``seg0 .. seg{n-1}`` (a slice); chain: the segments and
            the tip; tip: the tip body's id; parent: the body the chain hangs from (the world,
            or a host's mount).
        geom: the segments' capsule geoms (a slice); bvh: each segment body's bounding volume.
        joints: joint ids ``(n + 1,)`` per kind (``"slide"``, ``"twist"``, ``"ball"`` or
            ``"bend1"``, ``"bend2"``); dofs: their DOF addresses (``(n + 1, 3)`` for the ball);
            axis_field: which hinge axis of :class:`~twin.sim.rest.RestConfig` a kind takes.
        ctrl: the twin's actuators in ``data.ctrl``; qpos, qvel: its joints' state ranges.
    """

    def __init__(self, model: mujoco.MjModel, n: int, representation: str, prefix: str = ""):
        def ids(obj, names):
            out = np.array([mujoco.mj_name2id(model, obj, prefix + nm) for nm in names])
            if np.any(out < 0):
                raise RuntimeError(f"twin model is missing {names[int(np.argmin(out))]!r}")
            return out

        B, J, G = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_GEOM
        bodies = ids(B, [f"seg{k}" for k in range(n)] + ["tip"])
        if np.any(np.diff(bodies) != 1):
            raise RuntimeError("twin bodies are not contiguous")
        self.seg = slice(int(bodies[0]), int(bodies[0]) + n)  # segment bodies
        self.chain = slice(int(bodies[0]), int(bodies[0]) + n + 1)  # segments and tip
        self.tip = int(bodies[-1])
        geoms = ids(G, [f"seg{k}" for k in range(n)])
        self.geom = slice(int(geoms[0]), int(geoms[0]) + n)
        if np.any(np.diff(geoms) != 1):
            raise RuntimeError("twin geoms are not contiguous")
        if np.any(model.body_bvhnum[bodies[:-1]] != 1):
            raise RuntimeError("twin segments must have one bounding volume each")
        self.bvh = model.body_bvhadr[bodies[:-1]].copy()
        joints = range(n + 1)  # joint k in body k; joint n in the tip body
        self.joints: dict[str, np.ndarray] = {"slide": ids(J, [f"slide{k}" for k in joints])}
        if representation == "hinges":
            for kind in ("bend1_", "bend2_"):
                self.joints[kind[:-1]] = ids(J, [f"{kind}{k}" for k in joints])
        else:
            self.joints["ball"] = ids(J, [f"bend{k}" for k in joints])
        if representation != "ball":
            self.joints["twist"] = ids(J, [f"twist{k}" for k in joints])
        self.dofs = {}
        for kind, jid in self.joints.items():
            adr = model.jnt_dofadr[jid]
            self.dofs[kind] = (adr[:, None] + np.arange(3)) if kind == "ball" else adr
        self.axis_field = {"slide": None, "bend1": 0, "bend2": 1, "twist": 2}
        self.parent = int(model.body_parentid[self.seg.start])  # world, or a host's mount
        self._own_state(model, prefix)

    def _own_state(self, model: mujoco.MjModel, prefix: str) -> None:
        """The twin's own actuators and qpos/qvel ranges (all of them without a host)."""
        acts = [i for i in range(model.nu) if model.actuator(i).name.startswith(prefix + "gamma")]
        self.ctrl = slice(acts[0], acts[-1] + 1) if acts else slice(0, 0)
        jnt = np.concatenate(list(self.joints.values()))
        lo, hi = int(np.min(jnt)), int(np.max(jnt))
        self.qpos = slice(int(model.jnt_qposadr[lo]),
                          int(model.jnt_qposadr[hi]) + (4 if model.jnt_type[hi] == 1 else 1))
        self.qvel = slice(int(model.jnt_dofadr[lo]),
                          int(model.jnt_dofadr[hi]) + (3 if model.jnt_type[hi] == 1 else 1))

    def is_arm_geom(self, geom: int) -> bool:
        """Whether geom id ``geom`` is one of the arm's capsules."""
        return self.geom.start <= geom < self.geom.stop

    def write_damping(self, model: mujoco.MjModel, kind: str, stiffness: np.ndarray,
                      tau_d: float) -> None:
        """Joints of ``kind`` get ``stiffness (n + 1,)`` and the Kelvin-Voigt damping
        ``tau_d`` times it on each of their DOFs (docs/physics.md (9.6), (9.7))."""
        model.jnt_stiffness[self.joints[kind]] = stiffness
        dofs = self.dofs[kind]
        model.dof_damping[dofs] = tau_d * (stiffness[:, None] if dofs.ndim == 2 else stiffness)


__all__ = ["Layout"]
