"""Defect correction of the twin's rest from the exact statics (docs/twin.md, "Heavy arms:
discretisation error"; docs/physics.md Sec. 9).

The chain of ``N`` segments converges to the loaded Kirchhoff rod at second order in ``dZ``,
with constants that grow with the load (2-5e-4 L at ``N = 40`` for gravity numbers 20 and 50:
several second-order terms of the large deflection, docs/twin.md). The exact statics
(docs/physics.md Sec. 8) know the loaded rod; a *defect correction* changes the chain's rest so
that its loaded equilibrium *without contact* is the discretised statics, and keeps that rest
when contacts or other loads act:

1. the loaded statics at the chain's nodes and segment midpoints (``2N + 1`` points of an
   ``n_steps`` grid that is a multiple of ``2N``) give the target chain geometry ``C*`` by the
   map the rest uses (:func:`twin.sim.rest.rest_geometry`, (9.1)-(9.4)): chord lengths
   ``l*_k`` and joint rotations ``P*_k = F*_(k-1)^T F*_k``;
2. from the intrinsic rest (rest rotations ``Q_k``, chords ``l_k``), repeat: write the rest
   (:meth:`~twin.sim.twin.Twin.apply_rest`), find the chain's static equilibrium under its
   loads (:func:`twin.sim.warm.static_equilibrium`), and move each joint's rest rotation by the
   residual rotation and each chord by the residual length,

       Q_k <- P*_k P_k^T Q_k,     l_k <- l_k + (l*_k - |x_(k+1) - x_k|)

   (``P_k`` the equilibrium's joint rotations, ``x_k`` its nodes; ``P*`` from ``C*``'s frames
   tilted by the small angle a loaded slide moves a node off its parent's axis,
   :func:`_joint_targets`; the steps Anderson-accelerated, :data:`ANDERSON`; a dynamic settle
   where the warm-start iteration does not converge), until the equilibrium's nodes are within
   ``tol L`` of ``C*``'s (measured: 11-18 steps, 0.1-1.3 s at ``N = 40``). The corrected rest is
   an ordinary rest configuration (:class:`~twin.sim.rest.RestConfig`: body poses, mid-frame
   axes of its own rotations, springs' references at zero, the intrinsic stiffnesses): the chain
   around it is the same second-order chain as around the intrinsic rest, so its response to
   other loads keeps the chain's own accuracy for the *increment*. (Keeping ``C*`` as the body
   poses and moving the springs' references instead balances the loads exactly but turns the
   twist hinges' axes by each joint's deflection: measured, that makes the response to a new
   load worse than the uncorrected chain's.)

The corrected twin's distance to the statics measures the correction's residual (``tol``), not
the chain's discretisation. What the correction is worth under *other* loads (a contact, a
payload it was not computed with) is the independent check (scripts/heavy_accuracy_study.py
``--defect-correction``, tests/sim/test_defect_correction.py): an extra tip force the
correction never saw, against the statics of the new loads (docs/twin.md has the table).

The corrected rest belongs to one activation and one set of dead loads: :meth:`~twin.sim.twin.
Twin.reset` and a new activation (:meth:`~twin.sim.twin.Twin.sync`) write the intrinsic rest
again (the correction is gone; :func:`apply_defect_correction` writes it again). Not for a twin
driven by springs (:meth:`~twin.sim.twin.Twin.drive_by_springs`), nor in a host model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from twin.lie import align_rotation, exp_so3, log_so3, prefix_products, quat_to_matrix
from twin.model.rod import equilibrium
from twin.sim.rest import RestConfig, rest_geometry
from twin.sim.run import settle
from twin.sim.twin import Twin
from twin.sim.warm import static_equilibrium

#: Statics intervals per chain: at least this many (docs/physics.md Sec. 8.4: 400 is the
#: default of :func:`twin.model.rod.equilibrium`), rounded up to a multiple of ``2N``.
MIN_STATICS_STEPS = 400


@dataclass(frozen=True)
class DefectCorrection:
    """A corrected rest of one twin (:func:`defect_correction`).

    Attributes:
        gamma: ``(n_gamma,)`` the activation it belongs to.
        rest: the corrected rest configuration.
        qpos: ``(nq,)`` the chain's loaded equilibrium on it (without contact).
        target: the chain geometry ``C*`` of the loaded statics.
        residual: the largest node distance of that equilibrium to ``C*``, over ``L``.
        iterations: correction steps taken.
        n_steps: intervals of the statics the correction was taken from.
        size: the largest change of a joint's rest rotation (radians) from the intrinsic rest.
        uncorrected_nodes: ``(N+1, 3)`` the chain's loaded equilibrium on the intrinsic rest
            (the first step's; without contact): the uncorrected twin's discretisation error
            stays measurable against the statics.
    """

    gamma: np.ndarray
    rest: RestConfig
    qpos: np.ndarray
    target: RestConfig
    residual: float
    iterations: int
    n_steps: int
    size: float
    uncorrected_nodes: np.ndarray | None = None


#: The correction's residual: node distance to the statics over ``L`` (far below the chain's
#: own 1e-5-1e-3 L, far above the statics' own accuracy ~1e-10 L at 400 intervals).
TOL = 1e-9
MAX_ITER = 60
#: Steps of the Anderson mixing's memory (:func:`defect_correction`).
ANDERSON = 5
#: A correction step whose warm-start iteration fails settles dynamically to this (over L)
SETTLE_TOL = 1e-11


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
    return _with_geometry(twin.rest, np.asarray(statics.r)[::every],
                          np.asarray(statics.D)[::every])


def _with_geometry(rest: RestConfig, r: np.ndarray, D: np.ndarray) -> RestConfig:
    """``rest`` with the geometry of the centreline ``r (2N+1, 3)`` and frames ``D (2N+1, 3,
    3)`` at nodes and midpoints (:func:`twin.sim.rest.rest_geometry`)."""
    N = rest.n_segments
    lengths, frames, quat, axes, slide = rest_geometry(r, D)
    body_pos = np.zeros((N + 1, 3))
    body_pos[1:, 2] = lengths
    return dataclasses.replace(rest, nodes=np.asarray(r)[0::2].copy(), frames=frames,
                               tip_frame=np.asarray(D)[-1].copy(), lengths=lengths,
                               body_pos=body_pos, body_quat=quat, hinge_axes=axes,
                               slide_axes=slide)


def _from_joints(rest: RestConfig, Q: np.ndarray, lengths: np.ndarray) -> RestConfig:
    """The rest configuration of joint rotations ``Q (N+1, 3, 3)`` (``F_k = F_(k-1) Q_k``, the
    clamp frame ``I``; ``Q_N`` the tip's) and chords ``(N,)`` along the segments' ``e3``, in the
    form :func:`twin.sim.rest.rest_geometry` builds every rest from (its mid-frame axes)."""
    N = rest.n_segments
    F = prefix_products(Q.copy())  # F[k] = Q_0 ... Q_k; F[N] is the tip frame
    x = np.zeros((N + 1, 3))
    x[1:] = np.cumsum(lengths[:, None] * F[:N, :, 2], axis=0)
    r = np.zeros((2 * N + 1, 3))
    r[0::2] = x
    r[1::2] = 0.5 * (x[:-1] + x[1:])  # not used by rest_geometry
    D = np.empty((2 * N + 1, 3, 3))
    D[0::2] = np.eye(3)  # nodes: not used, but the tip
    D[1::2] = F[:N]
    D[-1] = F[N]
    return _with_geometry(rest, r, D)


def _equilibrium(twin: Twin, start: np.ndarray) -> bool:
    """``twin`` (its current rest) to its chain's static equilibrium without contact, from
    ``qpos = start`` (the last correction step's equilibrium: the rest moves by little); the
    warm-start iteration, else a dynamic settle from there. Whether it converged."""
    d = twin.data
    d.qpos[:] = start
    d.qvel[:] = 0
    ok = static_equilibrium(twin) is not None
    if not ok:
        d.qpos[:] = start
        d.qvel[:] = 0
        ok = settle(twin, twin.rest_gamma, reset=False, tol=SETTLE_TOL).settled
        d.qvel[:] = 0
    twin.forward()
    return ok


def _joint_rotations(twin: Twin) -> np.ndarray:
    """The chain's joint rotations ``F_(k-1)^T F_k (N+1, 3, 3)`` now (``F_(-1)`` the clamp)."""
    F = twin.data.xmat[twin.layout.chain].reshape(-1, 3, 3)
    prev = np.concatenate([np.eye(3)[None], F[:-1]])
    return np.einsum("kji,kjl->kil", prev, F)


def _joint_targets(twin: Twin, target: RestConfig, x: np.ndarray) -> np.ndarray:
    """The joint rotations ``(N+1, 3, 3)`` to aim for: ``C*``'s segment frames ``F*_k``, each
    turned by the small rotation ``A_k`` that makes the equilibrium's chord (in its own body
    frame, ``c_k = F_k^T (x_(k+1) - x_k)``) point along ``C*``'s chord: a loaded slide moves a
    node along its joint's mid-frame tangent, off the parent's ``e3`` by about half the joint's
    rotation, so matching the frames alone leaves the nodes ``~1e-4 L`` off (measured); the tip
    frame is ``C*``'s."""
    F = twin.data.xmat[twin.layout.seg].reshape(-1, 3, 3)
    c = np.einsum("kji,kj->ki", F, np.diff(x, axis=0))
    A = align_rotation(c / np.linalg.norm(c, axis=1)[:, None], np.array([0.0, 0.0, 1.0]))
    Ft = np.concatenate([np.einsum("kij,kjl->kil", target.frames, A), target.tip_frame[None]])
    prev = np.concatenate([np.eye(3)[None], Ft[:-1]])
    return np.einsum("kji,kjl->kil", prev, Ft)


def defect_correction(twin: Twin, gamma=None, statics=None, *, tol: float = TOL,
                      max_iter: int = MAX_ITER) -> DefectCorrection:
    """The defect correction of ``twin`` at activation ``gamma`` (default: its rest's) under
    its own dead loads (module docstring). ``statics``: a loaded statics result of that arm,
    activation and loads on a grid that is a multiple of ``2N`` (default: computed,
    :func:`twin.model.rod.equilibrium` on :func:`statics_steps`). The twin is reset to
    ``gamma`` and left there, uncorrected: :func:`apply_defect_correction` writes the
    correction.

    Raises:
        ValueError: a twin in a host or driven by springs, a statics grid that does not fit,
            a chain whose static equilibrium the warm-start iteration does not find, or no
            convergence to ``tol`` in ``max_iter`` steps.
    """
    if twin.hosted or twin.springs is not None:
        raise ValueError("defect_correction: the standalone twin with pose rests only (not in a "
                         "host, not driven by springs)")
    g = twin.rest_gamma if gamma is None else np.asarray(gamma, dtype=float)
    if statics is None:
        statics = equilibrium(twin.arm, g, twin.params.loads,
                              n_steps=statics_steps(twin.n_segments))
    twin.reset(g)
    intrinsic = twin.rest
    target = loaded_geometry(twin, statics)
    L = twin.arm.length
    N = twin.n_segments
    Q0 = quat_to_matrix(intrinsic.body_quat.T)
    # the unknowns: the rest rotations exp([v_k]) Q0_k and the chords l_k / L
    x = np.concatenate([np.zeros(3 * (N + 1)), intrinsic.lengths / L])
    rest, residual, iterations = intrinsic, math.inf, 0
    start = twin.model.qpos0.copy()
    hist_f: list[np.ndarray] = []
    hist_g: list[np.ndarray] = []
    uncorrected = None
    try:
        for step in range(1, max_iter + 1):
            iterations = step
            v, lengths = x[:3 * (N + 1)].reshape(N + 1, 3), x[3 * (N + 1):] * L
            rest = _from_joints(intrinsic, exp_so3(v) @ Q0, lengths)
            twin.apply_rest(rest, g)
            if not _equilibrium(twin, start):
                raise ValueError("defect_correction: the chain's static equilibrium was not "
                                 "found (twin.sim.warm.static_equilibrium, then a settle)")
            start = twin.data.qpos.copy()
            nodes = twin.node_positions()
            if uncorrected is None:
                uncorrected = nodes.copy()
            residual = float(np.max(np.linalg.norm(nodes - target.nodes, axis=1))) / L
            if residual <= tol:
                break
            # the fixed-point step Q <- P~ P^T Q, l <- l + (l* - l_eq) ...
            P = _joint_rotations(twin)
            turn = log_so3(np.einsum("kij,klj->kil", _joint_targets(twin, target, nodes), P))
            stretch = target.lengths - np.linalg.norm(np.diff(nodes, axis=0), axis=1)
            f = np.concatenate([turn.ravel(), stretch / L])
            # ... accelerated (Anderson mixing of the last ANDERSON steps): the step alone
            # contracts by the load stiffness over the springs' (measured 0.45 per step at
            # G = 20, 0.7 at G = 50)
            hist_f.append(f)
            hist_g.append(x + f)
            del hist_f[:-ANDERSON - 1], hist_g[:-ANDERSON - 1]
            x = x + f
            if len(hist_f) > 1:
                dF = np.diff(np.array(hist_f), axis=0).T
                dG = np.diff(np.array(hist_g), axis=0).T
                coef = np.linalg.lstsq(dF, f, rcond=None)[0]
                x = x - dG @ coef
        else:
            raise ValueError(f"defect_correction: residual {residual:.3g} L after {max_iter} "
                             f"steps (tol {tol:g} L)")
        qpos = twin.data.qpos.copy()
    finally:
        twin.reset(g)  # the intrinsic rest again
    size = float(np.max(np.linalg.norm(x[:3 * (N + 1)].reshape(N + 1, 3), axis=1)))
    return DefectCorrection(gamma=np.array(g), rest=rest, qpos=qpos, target=target,
                            residual=residual, iterations=iterations, n_steps=len(statics.r) - 1,
                            size=size, uncorrected_nodes=uncorrected)


def apply_defect_correction(twin: Twin, correction: DefectCorrection) -> None:
    """Write ``correction`` into ``twin`` (reset to its activation first) and put the chain at
    rest at its loaded equilibrium without contact (the statics to the correction's residual).
    Step or :func:`~twin.sim.run.settle` (``reset=False``) from there; contacts and further
    loads then act on the corrected rest. A reset or a new activation removes it."""
    twin.reset(correction.gamma)
    twin.apply_rest(correction.rest, correction.gamma)
    twin.data.qpos[:] = correction.qpos
    twin.data.qvel[:] = 0
    twin.forward()


def corrected_reset(twin: Twin, gamma, statics=None) -> DefectCorrection:
    """:func:`defect_correction` of ``twin`` at ``gamma`` (``statics``: as there), written
    into it (:func:`apply_defect_correction`): the reset of ``twin simulate`` with ``[twin]
    defect_correction`` and of its replay (deterministic: the same rest, bitwise)."""
    corr = defect_correction(twin, gamma, statics)
    apply_defect_correction(twin, corr)
    return corr


def remove_defect_correction(twin: Twin) -> None:
    """The intrinsic rest again: the twin reset at rest in it."""
    twin.reset(twin.rest_gamma)


__all__ = ["ANDERSON", "DefectCorrection", "MAX_ITER", "MIN_STATICS_STEPS", "TOL",
           "apply_defect_correction", "corrected_reset", "defect_correction", "loaded_geometry",
           "remove_defect_correction", "statics_steps"]
