"""Warm start of a settle: the chain's static equilibrium from MuJoCo's own forces.

A settle from rest in the intrinsic shape (:func:`twin.sim.run.settle`) spends its steps letting
the loads bend the arm: ~32 steps of ~0.7 ms at ``N = 40`` (docs/benchmarks.md). The
equilibrium of the discrete chain at rest (``qvel = 0``) solves ``f(q) = 0`` with

    f(q) = qfrc_passive(q) - qfrc_bias(q, 0) + J(q)^T xfrc_applied

(the joint springs, gravity, and the tip and buoyancy loads; docs/physics.md Sec. 9 (9.9)).
:func:`static_equilibrium` finds it by the Jacobi fixed-point iteration
``q <- q (+) omega K^-1 f(q)`` (``(+)`` is ``mj_integratePos``, ``K`` the joints' diagonal
spring stiffness per DOF, ``omega`` = 1, else 1/2: :data:`RELAXATION`). For a ball joint in
series with a twist hinge the torque is common, so the diagonal update gives the series
compliance exactly; the iteration contracts by the ratio of
the load stiffness to the spring stiffness (measured: ~0.3 per iteration for fig2b at gravity
number 5, ~25 iterations of ~0.03 ms at ``N = 40`` to round-off). It needs no mass matrix:
``mj_kinematics``, ``mj_comPos``, ``mj_passive`` and ``mj_rne`` without accelerations.

Linearised at the fixed point, the iteration matrix is ``I - omega K^-1 (K_t - H)`` (``K_t``
the springs' tangent stiffness, ``H`` the load stiffness); for conservative loads ``H`` is
symmetric and convergence (every eigenvalue of ``K^-1 (K_t - H)`` in ``(0, 2 / omega)``) makes
``K_t - H`` positive definite, so it converges only to stable equilibria.

The iteration knows nothing about contacts, so it is used only in models where no constraint
can become active (:func:`twin.sim.constants.constants_matter` is ``False``); it gives up (and
restores the start) when it does not contract, e.g. near buckling, where the dynamic settle
decides which branch the arm takes.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin.sim.twin import Twin

#: Converged when the largest update is below this (radians, and slide lengths over L).
STATIC_TOL = 1e-13
#: Give up after this many iterations in all, or (per relaxation factor) when an update shrinks
#: by less than this factor after the first few: it then contracts too slowly to beat stepping.
MAX_ITER = 200
MIN_CONTRACTION = 0.9
#: Relaxation factors tried in turn, each from the start: a load that stiffens the arm
#: (eigenvalues of ``K^-1 (K_t - H)`` above 2) makes the full update overshoot; half of it
#: converges (measured: fig2b at gravity number 20 diverges at 1, converges at 0.5).
RELAXATION = (1.0, 0.5)


def _dof_stiffness(model: mujoco.MjModel) -> np.ndarray:
    """The spring stiffness of every DOF ``(nv,)`` (a ball joint's on its three DOFs)."""
    k = np.zeros(model.nv)
    ndof = {int(mujoco.mjtJoint.mjJNT_FREE): 6, int(mujoco.mjtJoint.mjJNT_BALL): 3}
    for j in range(model.njnt):
        adr = int(model.jnt_dofadr[j])
        k[adr:adr + ndof.get(int(model.jnt_type[j]), 1)] = model.jnt_stiffness[j]
    return k


def _scale(model: mujoco.MjModel, L: float) -> np.ndarray:
    """``1 / L`` on slide DOFs, 1 on rotations: the update in units of the arm."""
    s = np.ones(model.nv)
    slide = model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE
    s[model.jnt_dofadr[slide]] = 1.0 / L
    return s


def static_force(model: mujoco.MjModel, data: mujoco.MjData, bodies: np.ndarray) -> np.ndarray:
    """``f(q) (nv,)`` at ``data.qpos`` with ``qvel = 0`` (module docstring); ``bodies``: those with
    a nonzero ``xfrc_applied``, applied at their centre of mass (as MuJoCo applies it)."""
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_passive(model, data)
    bias = np.zeros(model.nv)
    mujoco.mj_rne(model, data, 0, bias)
    f = data.qfrc_passive - bias
    for b in bodies:
        x = data.xfrc_applied[b]
        mujoco.mj_applyFT(model, data, x[:3], x[3:], data.xipos[b], int(b), f)
    return f


def static_equilibrium(twin: Twin) -> int | None:
    """Move ``twin`` (at rest, ``qvel = 0``) to the static equilibrium of its chain under its
    loads (module docstring). Returns the iterations taken, or ``None`` if the iteration did not
    converge (the state is then restored). The caller runs ``mj_forward`` afterwards."""
    m, d = twin.model, twin.data
    if np.any(d.qvel != 0):
        raise ValueError("static_equilibrium needs the twin at rest (qvel = 0)")
    k = _dof_stiffness(m)
    if not np.all(k > 0):
        return None  # a DOF without a spring has no static equilibrium of its own
    scale = _scale(m, twin.arm.length)
    bodies = np.nonzero(np.any(d.xfrc_applied != 0, axis=1))[0]
    q0 = d.qpos.copy()
    total = 0
    for omega in RELAXATION:
        prev = np.inf
        for it in range(1, MAX_ITER - total + 1):
            dq = static_force(m, d, bodies) / k
            step = float(np.max(np.abs(dq * scale)))
            if not np.isfinite(step) or (it > 3 and step > MIN_CONTRACTION * prev):
                break
            mujoco.mj_integratePos(m, d.qpos, dq, omega)
            if step <= STATIC_TOL:
                return total + it
            prev = step
        total += it
        d.qpos[:] = q0
        if total >= MAX_ITER:
            break
    return None
