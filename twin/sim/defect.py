"""Defect correction of the twin's rest from the exact statics (docs/twin.md, "Heavy arms:
discretisation error"; docs/physics.md Sec. 9).

The chain of ``N`` segments converges to the loaded Kirchhoff rod at second order in ``dZ``,
with constants that grow with the load (2-5e-4 L at ``N = 40`` for gravity numbers 20 and 50):
the trapezoidal stiffness cells at the clamp and the geometric nonlinearity of large
deflections (docs/twin.md). The exact statics (docs/physics.md Sec. 8) know the loaded rod; a
*defect correction* changes the chain's rest so that its loaded equilibrium *without contact*
is the discretised statics, and keeps that rest when contacts or other loads act:

1. the loaded statics at the chain's nodes and segment midpoints (``2N + 1`` points of an
   ``n_steps`` grid that is a multiple of ``2N``) give a chain geometry ``C*`` by the same map
   the rest uses (:func:`twin.sim.rest.rest_geometry`, (9.1)-(9.4)): chord lengths, segment
   frames, joint rotations and mid-frame axes;
2. that geometry is written as the model's body poses (``body_quat``, ``body_pos``, the axes;
   stiffnesses are the intrinsic rest's, (9.5)-(9.6)), so at ``qpos0`` the chain *is* ``C*``;
3. there the loads' generalized force ``f`` (gravity, buoyancy and tip loads, ``qvel = 0``;
   :func:`twin.sim.warm.static_force`) is computed, and every spring's reference is moved to
   ``qpos_spring = qpos0 (-) f / k`` (``mj_integratePos``; ball, twist hinge and slide alike),
   so the springs balance ``f`` exactly at ``C*``. For a twist hinge in series with a ball the
   torque about the tangent is on both, each takes its own share: the series compliance.

The loaded equilibrium of the corrected chain is ``C*`` to the statics' own accuracy (its
``O(h^4)`` and residual): the twin-vs-statics distance of a corrected twin measures the
correction's residual (measured: 7e-15 L), not the chain's discretisation. What the
correction is worth under *other* loads (a contact, a payload it was not computed with) is the
independent check, measured by scripts/heavy_accuracy_study.py and
tests/sim/test_defect_correction.py with an extra tip force of 5% of the weight that the
correction never saw: hanging and sideways the corrected twin is 3-4x closer to the statics
of the new loads than the uncorrected one (6-11e-5 L against 2.3-4.6e-4 L at ``N = 40``);
upright (past Greenhill's load, a hung-over arm) it is *not* better (4-11e-4 against 3-6e-4
L): there the correction does not carry over to other loads.

The corrected rest belongs to one activation and one set of dead loads. :meth:`~twin.sim.twin.
Twin.reset` and a new activation (:meth:`~twin.sim.twin.Twin.sync`) write the intrinsic body
poses but leave ``qpos_spring``: call :func:`remove_defect_correction` before them (or
:func:`apply_defect_correction` again after a reset at the same activation). Not for a twin
driven by springs (:meth:`~twin.sim.twin.Twin.drive_by_springs`), which owns
``qpos_spring``, nor in a host model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from twin.model.rod import equilibrium
from twin.sim.rest import RestConfig, rest_geometry
from twin.sim.twin import Twin
from twin.sim.warm import _dof_stiffness, static_force

#: Statics intervals per chain: at least this many (docs/physics.md Sec. 8.4: 400 is the
#: default of :func:`twin.model.rod.equilibrium`), rounded up to a multiple of ``2N``.
MIN_STATICS_STEPS = 400


@dataclass(frozen=True)
class DefectCorrection:
    """A corrected rest of one twin (:func:`defect_correction`).

    Attributes:
        gamma: ``(n_gamma,)`` the activation it belongs to.
        rest: the chain geometry ``C*`` of the loaded statics, written as the body poses.
        qpos_spring: ``(nq,)`` the springs' references that balance the dead loads at ``C*``.
        qpos: ``(nq,)`` the chain at ``C*`` (the model's ``qpos0``).
        load_force: ``(nv,)`` the loads' generalized force at ``C*`` (what the springs carry).
        n_steps: intervals of the statics the correction was taken from.
        max_deflection: the springs' largest deflection at ``C*`` (radians, slides over
            ``L``): what the dead loads bend each joint by, ``max |f / k|``.
    """

    gamma: np.ndarray
    rest: RestConfig
    qpos_spring: np.ndarray
    qpos: np.ndarray
    load_force: np.ndarray
    n_steps: int
    max_deflection: float


def statics_steps(n_segments: int, at_least: int = MIN_STATICS_STEPS) -> int:
    """The statics grid for an ``N``-segment chain: a multiple of ``2N`` (nodes and segment
    midpoints on the grid), at least ``at_least`` intervals."""
    per = 2 * int(n_segments)
    return per * max(1, math.ceil(at_least / per))


def loaded_geometry(twin: Twin, statics) -> RestConfig:
    """The chain geometry ``C*`` of a loaded statics result (its grid a multiple of ``2N``):
    the twin's rest configuration with the nodes, frames, chords, joint rotations and axes of
    the loaded rod (:func:`twin.sim.rest.rest_geometry`), its stiffnesses, radii and mass
    scales unchanged."""
    N = twin.n_segments
    n = len(statics.r) - 1
    if n % (2 * N):
        raise ValueError(f"the statics grid ({n} intervals) must be a multiple of 2N = {2 * N}")
    every = n // (2 * N)
    r, D = np.asarray(statics.r)[::every], np.asarray(statics.D)[::every]
    lengths, frames, quat, axes, slide = rest_geometry(r, D)
    body_pos = np.zeros((N + 1, 3))
    body_pos[1:, 2] = lengths
    return dataclasses.replace(twin.rest, nodes=r[0::2].copy(), frames=frames,
                               tip_frame=D[-1].copy(), lengths=lengths, body_pos=body_pos,
                               body_quat=quat, hinge_axes=axes, slide_axes=slide)


def defect_correction(twin: Twin, gamma=None, statics=None) -> DefectCorrection:
    """The defect correction of ``twin`` at activation ``gamma`` (default: its rest's) under
    its own dead loads (module docstring). ``statics``: a loaded statics result of that arm,
    activation and loads on a grid that is a multiple of ``2N`` (default: computed,
    :func:`twin.model.rod.equilibrium` on :func:`statics_steps`). The twin is reset to
    ``gamma`` and left there, uncorrected: :func:`apply_defect_correction` writes the
    correction.

    Raises:
        ValueError: a twin in a host or driven by springs, or a statics grid that does not fit.
    """
    if twin.hosted or twin.springs is not None:
        raise ValueError("defect_correction: the standalone twin with pose rests only (not in a "
                         "host, not driven by springs)")
    g = twin.rest_gamma if gamma is None else np.asarray(gamma, dtype=float)
    if statics is None:
        statics = equilibrium(twin.arm, g, twin.params.loads,
                              n_steps=statics_steps(twin.n_segments))
    twin.reset(g)
    m, d = twin.model, twin.data
    saved = m.qpos_spring.copy()
    rest = loaded_geometry(twin, statics)
    try:
        twin.apply_rest(rest, g)
        d.qpos[:] = m.qpos0
        d.qvel[:] = 0
        bodies = np.nonzero(np.any(d.xfrc_applied != 0, axis=1))[0]
        f = static_force(m, d, bodies)
        k = _dof_stiffness(m)
        ref = m.qpos0.copy()
        mujoco.mj_integratePos(m, ref, -f / k, 1.0)
    finally:
        m.qpos_spring[:] = saved
        twin.reset(g)  # the intrinsic rest again
    scale = np.ones(m.nv)
    slide = m.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE
    scale[m.jnt_dofadr[slide]] = 1.0 / twin.arm.length
    return DefectCorrection(gamma=np.array(g), rest=rest, qpos_spring=ref,
                            qpos=m.qpos0.copy(), load_force=f,
                            n_steps=len(statics.r) - 1,
                            max_deflection=float(np.max(np.abs(f / k * scale))))


def apply_defect_correction(twin: Twin, correction: DefectCorrection) -> None:
    """Write ``correction`` into ``twin`` (reset to its activation first) and put the chain at
    rest at ``C*``: the corrected rest's loaded equilibrium without contact. Step or
    :func:`~twin.sim.run.settle` (``reset=False``) from there; contacts and further loads then
    act on the corrected rest. A reset or a new activation removes it (module docstring)."""
    twin.reset(correction.gamma)
    m, d = twin.model, twin.data
    twin.apply_rest(correction.rest, correction.gamma)
    m.qpos_spring[:] = correction.qpos_spring
    d.qpos[:] = correction.qpos
    d.qvel[:] = 0
    twin.forward()


def remove_defect_correction(twin: Twin) -> None:
    """The intrinsic rest again (the arm's springs' references at ``qpos0``), the twin
    reset at rest in it."""
    twin.model.qpos_spring[:] = twin.model.qpos0
    twin.reset(twin.rest_gamma)


__all__ = ["DefectCorrection", "MIN_STATICS_STEPS", "apply_defect_correction",
           "defect_correction", "loaded_geometry", "remove_defect_correction", "statics_steps"]
