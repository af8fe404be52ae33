"""When a rest update needs ``mj_setConst``: the model's derived constants and what reads them.

``mj_setConst`` (MuJoCo 4, ``MJSETCONST_ARRAYS`` in ``mjxmacro.h``) recomputes, from the bodies'
poses and inertias in ``qpos0``, four groups of constants. For the twin's chain:

* *fixed*: ``body_subtreemass`` (from ``body_mass``, which a rest update does not change),
  the bounding volumes ``geom_rbound``, ``geom_aabb``, ``bvh_aabb`` (the twin writes those
  itself, :meth:`twin.sim.twin.Twin.apply_rest`) and collision masks;
* *kin0*: ``dof_length``, ``tendon_length0``, ``actuator_length0``, ``eq_data`` of welds,
  camera and light offsets;
* *inert0*: ``body_invweight0``, ``dof_invweight0``, ``tendon_invweight0``, ``dof_M0``,
  ``actuator_acc0``;
* *spring*: the precomputed factor of flex elasticity (``efm0_*``).

What reads them while stepping: the impedance of constraints (contacts, joint limits,
friction loss, equalities, tendon limits) is scaled by the ``invweight0``; ``dof_length`` sets
the sleep thresholds; flex needs the spring factor; the lengths/``acc0`` of tendons and
actuators matter only to tendons, position actuators with ``dampratio`` (resolved at compile
time in MuJoCo 4) and the camera/light offsets only to rendering. So a model in which no
constraint can ever become active (no contact pair can form, nothing limited, no equality,
no tendon, no flex, no friction loss, sleeping off) steps *bitwise* identically with stale
constants; ``tests/sim/test_settle_fast.py`` checks that.
"""

from __future__ import annotations

import mujoco
import numpy as np


def constants_matter(model: mujoco.MjModel) -> bool:
    """Whether stepping ``model`` can depend on the constants ``mj_setConst`` derives (module
    docstring): ``False`` only if no constraint can ever be active and nothing else reads them."""
    m = model
    if (m.neq or m.ntendon or m.nflex or m.npair or np.any(m.jnt_limited)
            or np.any(m.dof_frictionloss > 0)):
        return True
    if m.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP:
        return True
    if not m.opt.disableflags & (mujoco.mjtDisableBit.mjDSBL_CONTACT
                                 | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT):
        # a contact needs two geoms whose masks match ((ct_i & ca_j) | (ct_j & ca_i))
        ct = m.geom_contype.astype(np.int64)
        ca = m.geom_conaffinity.astype(np.int64)
        match = ((ct[:, None] & ca[None, :]) | (ca[:, None] & ct[None, :])) != 0
        np.fill_diagonal(match, False)  # a geom does not collide with itself
        if np.any(match):
            return True
    return False
