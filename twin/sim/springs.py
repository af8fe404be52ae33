"""Physical actuation of the twin (docs/physics.md Sec. 11 (11.5)): the activation drives the
joints' spring rest positions instead of the bodies' rest poses, so a played path has the arm's
inertia and damping (twin.loop.dynamic). Functions of a :class:`twin.sim.Twin` (its first
argument, ``self``), kept out of the class so it stays one screenful of state and stepping.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from twin.lie import quat_to_matrix
from twin.sim.build import segment_inertials
from twin.sim.errors import TwinBuildError
from twin.sim.rest import RestConfig, joint_springs

if TYPE_CHECKING:
    from twin.sim.twin import Twin


def drive_by_springs(self: Twin, on: bool = True) -> None:
    """Actuate through the springs' rest positions instead of the bodies' rest poses
    (docs/physics.md (11.5)). By default a new activation rewrites ``body_quat`` and
    ``body_pos`` (the arm is moved to its new rest at once: right for statics, kinematic in
    time). Driven by springs, the bodies' rest poses stay those of the last :meth:`reset`
    and the activation writes the joints' spring references ``qpos_spring`` (and the
    stiffness and damping of the new rest), so the arm follows its activation through its
    elastic forces, with inertia and damping: the physical dynamics of a played path.
    ``drive_by_springs(twin, False)`` restores the model of the pose rest; :meth:`reset` the
    state after it (and only after it)."""
    if on and self.representation == "hinges":
        raise TwinBuildError("drive_by_springs: the 'hinges' representation (nu < 0) has no "
                             "ball joint to take the rest rotation; not supported")
    if on and getattr(self, "_spring_drive", None) is None:
        self._spring_drive = (self._rest, self.model.qpos_spring.copy(),
                              self.model.body_quat[self._layout.chain].copy(),
                              self._rest_gamma.copy())
    elif not on and getattr(self, "_spring_drive", None) is not None:
        base, qpos_spring, _, gamma = self._spring_drive
        self.model.qpos_spring[:] = qpos_spring
        self._spring_drive = None
        self.apply_rest(base, gamma)

def apply_rest_springs(self: Twin, rest: RestConfig, gamma) -> None:
    """Write ``rest`` as the springs' rest positions relative to the bodies' rest poses
    (:func:`drive_by_springs`; :func:`spring_state`, :func:`write_spring_state`)."""
    write_spring_state(self, spring_state(self, rest), gamma, rest)

def spring_state(self: Twin, rest: RestConfig) -> dict[str, np.ndarray]:
    """The model arrays that make ``rest`` the springs' rest (:func:`drive_by_springs`):
    joint ``k``'s ball spring rests at ``Q_k^-1 Q'_k`` (the rotation from the pose rest
    ``Q_k`` to the new ``Q'_k``, ``"ball"``), its twist hinge at 0 about the new mid-frame
    tangent (``"twist_axis"``), its slide at the projection of the change of the parent's
    chord on the slide axis (that of the pose rest: exact for a straight pose rest,
    ``"slide"``); the joints' stiffness of ``rest`` (``"stiffness"``, per kind) and each
    segment's centre of mass and inertia along its new chord (``"com"``, ``"inertia"``; the
    body frames keep the pose rest's orientation, the chord stays the body's ``e3``). Smooth
    in the activation: states may be interpolated (then the ball's renormalised)."""
    if getattr(self, "_spring_drive", None) is None:
        raise RuntimeError("spring_state needs drive_by_springs(True)")
    base = self._spring_drive[0]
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

def write_spring_state(self: Twin, state: dict[str, np.ndarray], gamma,
                       rest: RestConfig | None = None) -> None:
    """Write a :func:`spring_state` (or an interpolation of two) into the model, as the
    rest of activation ``gamma`` (so that :meth:`sync` leaves it while ``ctrl`` is
    ``gamma``); ``rest``: the configuration it came from, if one (else the last stays)."""
    m, lay = self.model, self._layout
    quat0 = self._spring_drive[2]
    if not np.array_equal(m.body_quat[lay.chain], quat0):
        raise RuntimeError("the twin was reset while driven by springs; call "
                           "drive_by_springs(False) before reset()")
    tau_d = self._resolved["damping"]
    for kind, jid in lay.joints.items():
        adr = m.jnt_qposadr[jid]
        if kind == "ball":
            q = state["ball"]
            m.qpos_spring[adr[:, None] + np.arange(4)] = q / np.linalg.norm(q, axis=1)[:, None]
        elif kind == "twist":
            ax = state["twist_axis"]
            m.jnt_axis[jid] = ax / np.linalg.norm(ax, axis=1)[:, None]
        elif kind == "slide":
            m.qpos_spring[adr] = state["slide"]
        k = state[f"stiffness_{kind}"]
        m.jnt_stiffness[jid] = k
        dofs = lay.dofs[kind]
        m.dof_damping[dofs] = tau_d * (k[:, None] if dofs.ndim == 2 else k)
    m.body_ipos[lay.seg, 2] = state["com"]
    m.body_inertia[lay.seg] = state["inertia"]
    if rest is not None:
        self._rest = rest
    self._rest_gamma = np.array(gamma, dtype=float)


__all__ = ["apply_rest_springs", "drive_by_springs", "spring_state", "write_spring_state"]
