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
``K_t - H`` positive definite, so it converges only to stable equilibria, provided the start
excites every mode: a start with exact symmetry (a straight column past buckling) can converge
onto an unstable rest along the symmetric subspace. So the converged state is probed: the
iteration is run again from it moved by a small generic perturbation (:data:`PROBE`) and must
come back; if it does not, the warm start is refused and the dynamic settle runs as without it.
The probe costs about as much as the iteration itself (~0.2 ms at ``N = 40``), far less than
``twin.loop.dynamic.equilibrium_stability`` (~150 ms there).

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
#: The stability probe (:func:`_attracts`): a perturbation of this size (radians, slides over
#: L) per DOF, well above the iteration's tolerance and well inside its linear range, and how
#: close (same units) the iteration must come back to the equilibrium it starts next to.
PROBE = 1e-6
RETURN_TOL = 1e-10


def _dof_stiffness(model: mujoco.MjModel) -> np.ndarray:
    """The spring stiffness of every DOF ``(nv,)`` (a ball joint's on its three DOFs)."""
    # each DOF's joint is dof_jntid (vectorised: a loop over the joints was ~0.6 ms at N = 40)
    return model.jnt_stiffness[model.dof_jntid].astype(float)


def _scale(model: mujoco.MjModel, L: float) -> np.ndarray:
    """``1 / L`` on slide DOFs, 1 on rotations: the update in units of the arm."""
    s = np.ones(model.nv)
    # an int, not the enum: numpy compares an array with a pybind11 enum element by element
    # in Python (~0.7 ms at N = 40)
    slide = model.jnt_type == int(mujoco.mjtJoint.mjJNT_SLIDE)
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


def tangent_stiffness(model: mujoco.MjModel, data: mujoco.MjData, eps: float = 1e-6) -> np.ndarray:
    """The chain's tangent stiffness ``K = -df/dq (nv, nv)`` at ``data.qpos`` (``qvel = 0``):
    central differences of :func:`static_force` (springs, gravity; the applied loads of the
    bodies whose ``xfrc_applied`` is nonzero) along each DOF, ``q (+) +-eps e_j`` on the
    joints' manifold (``mj_integratePos``). Each evaluation is position-level kinematics, the
    passive forces and Newton-Euler without accelerations, O(N) on the chain, so ``K`` costs
    O(N^2); ``mjd_inverseFD`` runs MuJoCo's whole inverse dynamics (mass matrix and its
    factorisation, O(nv^3) on a chain) per column. ``data`` is not changed."""
    nv = model.nv
    work = mujoco.MjData(model)
    work.qpos[:], work.act[:], work.ctrl[:] = data.qpos, data.act, data.ctrl
    work.xfrc_applied[:] = data.xfrc_applied
    bodies = np.flatnonzero(np.any(data.xfrc_applied != 0.0, axis=1))
    q0 = data.qpos.copy()
    K = np.empty((nv, nv))
    step = np.zeros(nv)
    for j in range(nv):
        step[j] = eps
        mujoco.mj_integratePos(model, work.qpos, step, 1.0)
        plus = static_force(model, work, bodies)
        work.qpos[:] = q0
        mujoco.mj_integratePos(model, work.qpos, step, -1.0)
        K[:, j] = (static_force(model, work, bodies) - plus) / (2.0 * eps)
        work.qpos[:] = q0
        step[j] = 0.0
    return K


def _iterate(m, d, k, scale, bodies, omega: float, budget: int) -> tuple[bool, int]:
    """The relaxed Jacobi iteration from ``d.qpos`` (in place): ``(converged, iterations)``."""
    prev = np.inf
    it = 0
    for it in range(1, budget + 1):
        dq = static_force(m, d, bodies) / k
        step = float(np.max(np.abs(dq * scale)))
        if not np.isfinite(step) or (it > 3 and step > MIN_CONTRACTION * prev):
            return False, it
        mujoco.mj_integratePos(m, d.qpos, dq, omega)
        if step <= STATIC_TOL:
            return True, it
        prev = step
    return False, it


def _probe(nv: int) -> np.ndarray:
    """The stability probe's direction ``(nv,)``: deterministic, every DOF excited with its
    own sign and size (a fixed quasi-random sequence, unit maximum)."""
    i = np.arange(1, nv + 1)
    return np.cos(i * (1.0 + np.sqrt(5.0)) * np.pi)


def _attracts(m, d, k, scale, bodies, omega: float, budget: int) -> tuple[bool, int]:
    """Whether the converged ``d.qpos`` attracts the iteration: started again from it moved by
    :data:`PROBE` along :func:`_probe`, does it come back (to :data:`RETURN_TOL`)? Linearised,
    the iteration matrix is ``I - omega K^-1 (K_t - H)``; coming back from a generic
    perturbation means every eigenvalue of ``K^-1 (K_t - H)`` lies in ``(0, 2 / omega)``, so
    ``K_t - H`` is positive definite: a stable equilibrium (module docstring), also when the
    first run converged onto an unstable one whose growing mode it happened not to excite
    (e.g. a straight column past buckling). ``d.qpos`` ends at the equilibrium either way."""
    q_star = d.qpos.copy()
    mujoco.mj_integratePos(m, d.qpos, PROBE * _probe(m.nv) / scale, 1.0)
    ok, it = _iterate(m, d, k, scale, bodies, omega, budget)
    if ok:
        diff = np.zeros(m.nv)
        mujoco.mj_differentiatePos(m, diff, 1.0, q_star, d.qpos)
        ok = float(np.max(np.abs(diff * scale))) <= RETURN_TOL
    d.qpos[:] = q_star
    return ok, it


def static_equilibrium(twin: Twin) -> int | None:
    """Move ``twin`` (at rest, ``qvel = 0``) to the static equilibrium of its chain under its
    loads (module docstring), checked to be stable (:func:`_attracts`). Returns the iterations
    taken (the probe's included), or ``None`` if the iteration did not converge or the
    equilibrium is not stable (the state is then restored, ``mj_forward`` included: the data
    are the start's). After an equilibrium found, the caller runs ``mj_forward``."""
    m, d = twin.model, twin.data
    if np.any(d.qvel != 0):
        raise ValueError("static_equilibrium needs the twin at rest (qvel = 0)")
    k = _dof_stiffness(m)
    if not np.all(k > 0):  # a DOF without a spring has no static equilibrium of its own
        mujoco.mj_forward(m, d)  # the start's data, as promised (the reset may have skipped it)
        return None
    scale = _scale(m, twin.arm.length)
    bodies = np.nonzero(np.any(d.xfrc_applied != 0, axis=1))[0]
    q0 = d.qpos.copy()
    total = 0
    for omega in RELAXATION:
        ok, it = _iterate(m, d, k, scale, bodies, omega, MAX_ITER - total)
        total += it
        if ok:  # stable if the probe comes back at this relaxation (a stiffening load can
            # make the full update overshoot the probe although the rest is stable)
            stable, it = _attracts(m, d, k, scale, bodies, omega, MAX_ITER)
            total += it
            if stable:
                return total
        d.qpos[:] = q0  # not converged, or not (yet) shown stable: the dynamic settle decides
        if total >= MAX_ITER:
            break
    # the iterations left the last iterate's kinematics in data (positions off by up to the
    # arm's size where it diverged): recompute the start's (a reset before a warm start skips
    # its own mj_forward: twin.sim.run.reset_twin)
    mujoco.mj_forward(m, d)
    return None
