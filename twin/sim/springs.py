"""Physical actuation of the twin (docs/physics.md Sec. 11 (11.5)): the activation drives the
joints' spring rest positions instead of the bodies' rest poses, so a played path has the arm's
inertia and damping (twin.loop.dynamic).

:class:`SpringDrive` is the collaborator :meth:`twin.sim.twin.Twin.drive_by_springs` creates:
it holds the pose rest it drives from (the rest configuration, ``qpos_spring`` and
``body_quat`` of that moment) and writes the model fields of a new spring rest through the
chain's public :class:`~twin.sim.layout.Layout`. It knows nothing of the twin object.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin.lie import quat_to_matrix
from twin.sim.build import segment_inertials
from twin.sim.layout import Layout
from twin.sim.params import MassSection
from twin.sim.rest import RestConfig, joint_springs


class SpringDrive:
    """The spring drive of one model, from the pose rest ``base`` it was started at.

    Args:
        model: the running model (its ``qpos_spring`` and ``body_quat`` are saved now).
        layout: the chain's addresses.
        representation: the joints' representation (not ``"hinges"``: no ball joint).
        mass: the mass section; dZ: the reference segment length; tau_d: the Kelvin-Voigt
            damping time (the damping is ``tau_d`` times the stiffness).
        base: the rest configuration written in the model now; gamma: its activation.
    """

    def __init__(self, model: mujoco.MjModel, layout: Layout, representation: str,
                 mass: MassSection, dZ: float, tau_d: float, base: RestConfig, gamma):
        self.layout, self.representation = layout, representation
        self._mass, self._dZ, self._tau_d = mass, dZ, tau_d
        self.base = base
        self.base_gamma = np.array(gamma, dtype=float)
        self._qpos_spring = model.qpos_spring.copy()
        self._body_quat = model.body_quat[layout.chain].copy()

    def state(self, rest: RestConfig) -> dict[str, np.ndarray]:
        """The model arrays that make ``rest`` the springs' rest (docs/physics.md (11.5)):
        joint ``k``'s ball spring rests at ``Q_k^-1 Q'_k`` (the rotation from the pose rest
        ``Q_k`` to the new ``Q'_k``, ``"ball"``), its twist hinge at 0 about the new mid-frame
        tangent (``"twist_axis"``), its slide at the projection of the change of the parent's
        chord on the slide axis (that of the pose rest: exact for a straight pose rest,
        ``"slide"``); the joints' stiffness of ``rest`` (``"stiffness_{kind}"``) and each
        segment's centre of mass and inertia along its new chord (``"com"``, ``"inertia"``; the
        body frames keep the pose rest's orientation, the chord stays the body's ``e3``).
        Smooth in the activation: states may be interpolated (then the ball's renormalised)."""
        base = self.base
        q0, q1 = base.body_quat, rest.body_quat
        w0, v0, w1, v1 = q0[:, :1], -q0[:, 1:], q1[:, :1], q1[:, 1:]  # conj(q0) * q1
        ref = np.concatenate([w0 * w1 - np.sum(v0 * v1, axis=1, keepdims=True),
                              w0 * v1 + w1 * v0 + np.cross(v0, v1)], axis=1)
        slide_axis = np.einsum("kij,kj->ki", quat_to_matrix(q0.T), base.slide_axes)
        _, com, inertia = segment_inertials(self._mass, rest, self._dZ)
        state = {"ball": ref, "slide": np.sum(slide_axis * (rest.body_pos - base.body_pos), 1),
                 "twist_axis": np.einsum("kij,kj->ki", quat_to_matrix(ref.T),
                                         rest.hinge_axes[:, 2]),
                 "com": com, "inertia": inertia}
        for kind, k in joint_springs(rest.stiffness, self.representation).items():
            state[f"stiffness_{kind}"] = k
        return state

    def write(self, model: mujoco.MjModel, state: dict[str, np.ndarray]) -> None:
        """Write a :meth:`state` (or an interpolation of two) into ``model``."""
        lay = self.layout
        if not np.array_equal(model.body_quat[lay.chain], self._body_quat):
            raise RuntimeError("the twin was reset while driven by springs; call "
                               "drive_by_springs(False) before reset()")
        for kind, jid in lay.joints.items():
            adr = model.jnt_qposadr[jid]
            if kind == "ball":
                q = state["ball"]
                model.qpos_spring[adr[:, None] + np.arange(4)] = (
                    q / np.linalg.norm(q, axis=1)[:, None])
            elif kind == "twist":
                ax = state["twist_axis"]
                model.jnt_axis[jid] = ax / np.linalg.norm(ax, axis=1)[:, None]
            elif kind == "slide":
                model.qpos_spring[adr] = state["slide"]
            lay.write_damping(model, kind, state[f"stiffness_{kind}"], self._tau_d)
        model.body_ipos[lay.seg, 2] = state["com"]
        model.body_inertia[lay.seg] = state["inertia"]

    def release(self, model: mujoco.MjModel) -> None:
        """The springs' rest positions back to the pose rest's (the rest of the model is
        rewritten by the pose rest itself, :meth:`twin.sim.twin.Twin.apply_rest`)."""
        model.qpos_spring[:] = self._qpos_spring


__all__ = ["SpringDrive"]
