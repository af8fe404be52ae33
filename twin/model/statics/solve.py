"""Equilibrium of the clamped, loaded rod: multiple shooting condensed to the 3x3 shooting
system, Newton with backtracking, load continuation that follows the stable branch
(docs/physics.md Sec. 8; the method is described in :mod:`twin.model.statics`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from twin.errors import ModelError
from twin.model.kernels import statics_condense, statics_continuation, statics_newton
from twin.model.statics.grid import (
    Grid,
    RodFields,
    build_grid,
    node_stiffness,
    vec3,
    with_stages,
)
from twin.model.statics.report import failure_message
from twin.model.statics.stability import unstable_mode_shape, unstable_modes
from twin.spec.loads import Loads

# A load increment that leads from a stable to an unstable state is halved until it is 2^-5 of
# the initial increment; an unstable state reached with the smallest increment is accepted as a
# genuine loss of stability (a perfect column past its buckling load, a limit point).
_STABILITY_CUTS = 5
# On an imperfect rod (see _IMPERFECTIONS) the stable branch exists all the way, but near the
# critical load it turns within a load range of about eps^(2/3) of it (1% for eps = 1e-3): the
# increments are cut down to 2^-12 of the first one (a few Newton solves more) to stay on it,
# within a larger budget of increments.
_IMPERFECT_CUTS = 12
_IMPERFECT_BUDGET = 4
# Imperfections that take an unstable equilibrium off its branch (docs/physics.md Sec. 8.5):
# intrinsic curvature along the unstable mode xi (max |xi| = 1 rad) that would rotate the frames
# by at most eps rad. 1e-3 follows the bifurcation closely (with _IMPERFECT_CUTS it finds the
# buckled heavy column from just past Greenhill's load to 100, past its third critical load);
# 1e-1 is the fallback when that continuation fails (without the deeper cuts 1e-3 and 1e-2 fell
# back onto the straight branch at G = 60, 1e-1 did not).
_IMPERFECTIONS = (1e-3, 1e-1)
class StaticsError(ModelError, RuntimeError):
    """The loaded statics did not converge.

    Attributes:
        load_factor: the last load factor (fraction of the full loads) at which equilibrium was
            found.
        residual: the smallest scaled residual reached at the failing load factor.
    """

    def __init__(self, message: str, *, load_factor: float, residual: float):
        super().__init__(message)
        self.load_factor = load_factor
        self.residual = residual

    def __reduce__(self):
        # keyword-only fields: the default pickling (args only) could not rebuild it, so a
        # worker process's failure would surface as a dead worker instead of this error
        return _rebuild_statics_error, (str(self), self.load_factor, self.residual)


def _rebuild_statics_error(message: str, load_factor: float, residual: float) -> StaticsError:
    return StaticsError(message, load_factor=load_factor, residual=residual)


@dataclass(frozen=True)
class StaticsResult:
    """Equilibrium of the loaded rod on the grid ``Z_k = k L / n_steps``.

    Attributes:
        Z: ``(n+1,)`` reference coordinate of the nodes.
        r: ``(n+1, 3)`` loaded centerline (world).
        D: ``(n+1, 3, 3)`` director frames, columns ``d1 d2 d3`` (world components).
        n: ``(n+1, 3)`` internal (contact) force, world frame: the force the part beyond ``Z``
            exerts on the part before it.
        m: ``(n+1, 3)`` internal moment, world frame, same convention.
        u: ``(n+1, 3)`` body strains per unit grown length, ``u_hat + m_b / (K1, K2, K3)``.
        zeta: ``(n+1,)`` total stretch ``zeta_hat (1 + n.d3 / K0)`` (``zeta_hat`` if inextensible).
        base_force: ``n(0)``: the force the arm transmits to its clamp (= total applied load,
            weight + tip load). The clamp's reaction on the arm is ``-base_force``.
        base_moment: ``m(0)``: the moment the arm transmits to its clamp about
            ``base_position`` (= moment of all loads about the base). Reaction: ``-base_moment``.
        energy: elastic energy (integral of ``psi``, see module docstring).
        converged: always ``True`` (failures raise :class:`StaticsError`).
        iterations: total Newton iterations over all load increments.
        residual: final scaled residual: per component, the sum over the grid of the interval
            defects (rotation in rad; moment in units of ``max(K1, K2, K3) / L``), and the tip
            moment error in the same units. It bounds the accumulated distance to the exact
            discrete solution (not the discretisation error, which is ``O(h^4)``).
        load_steps: number of accepted load increments.
        inextensible: whether the elastic stretch was switched off.
        unstable_modes: number of conjugate points (unstable modes) by the Jacobi test; 0 means
            a stable equilibrium. ``None`` when not checked (``check_stability=False``) or when a
            tip moment is applied: a dead (world-fixed) couple is not conservative, so the
            energy criterion does not apply. A neutral mode (a continuous family of equilibria,
            e.g. a buckled round column turned about the load axis) is not counted.
        left_unstable_branch: ``True`` when the load continuation ended on an unstable
            equilibrium and this one is its stable neighbour, found by perturbing that
            equilibrium along its unstable mode (docs/physics.md Sec. 8.5): e.g. the buckled
            shape of a perfectly straight column past Greenhill's load, where the straight
            column is still an (unstable) equilibrium.
        note: what a verdict should say about this equilibrium; empty when it is stable and was
            reached directly. Set when it is unstable (no stable neighbour found: the arm would
            not rest here), when it was reached by leaving an unstable branch, and when the
            stability was not judged (tip moment). One sentence.
    """

    Z: np.ndarray
    r: np.ndarray
    D: np.ndarray
    n: np.ndarray
    m: np.ndarray
    u: np.ndarray
    zeta: np.ndarray
    base_force: np.ndarray
    base_moment: np.ndarray
    energy: float
    converged: bool
    iterations: int
    residual: float
    load_steps: int
    inextensible: bool
    unstable_modes: int | None
    left_unstable_branch: bool = False
    note: str = ""
    #: the grid (fields, loads, layout) the equilibrium was solved on, for
    #: :func:`~twin.model.statics.statics_sensitivity` (not part of the result's value)
    grid: Grid | None = field(default=None, repr=False, compare=False)

    @property
    def n_steps(self) -> int:
        return len(self.Z) - 1

    @property
    def stable(self) -> bool | None:
        """``True`` if the equilibrium is stable (``unstable_modes == 0``); ``False`` if it is
        unstable (the solver found no stable neighbour, see :attr:`note`); ``None`` if not
        checked or not decidable (tip moment)."""
        return None if self.unstable_modes is None else self.unstable_modes == 0


def _check_frame(base_frame) -> np.ndarray:
    if base_frame is None:
        return np.eye(3)
    F = np.array(base_frame, dtype=float)
    if F.shape != (3, 3) or not np.all(np.isfinite(F)):
        raise ValueError("base_frame must be a finite 3x3 matrix")
    if np.max(np.abs(F.T @ F - np.eye(3))) > 1e-9 or np.linalg.det(F) < 0:
        raise ValueError("base_frame must be a proper rotation (orthonormal, det +1)")
    return F


def solve_statics(
    fields: RodFields,
    loads: Loads,
    *,
    inextensible: bool = False,
    base_position: np.ndarray | None = None,
    base_frame: np.ndarray | None = None,
    n_steps: int = 200,
    load_steps: int = 1,
    tol: float = 1e-10,
    max_iter: int = 20,
    max_halvings: int = 10,
    max_load_steps: int = 64,
    warm_start: StaticsResult | None = None,
    check_stability: bool = True,
    seek_stable: bool = True,
) -> StaticsResult:
    """Equilibrium of the clamped, loaded morphoelastic rod (docs/physics.md Sec. 8).

    Args:
        fields: intrinsic strains ``zeta_hat``, ``u_hat``, stiffnesses ``K0..K3`` and weight
            per unit reference length, as callables of ``Z``.
        loads: gravity (any direction), tip mass, tip force and moment (dead loads, world).
        inextensible: switch the elastic stretch off (``zeta = zeta_hat``). For the paper's
            inextensible arm also pass ``zeta_hat = 1`` (docs/physics.md Sec. 4).
        base_position, base_frame: clamp pose, ``r(0)`` and ``D(0)`` (default origin, identity).
        n_steps: number of RKMK4 intervals (global error ``O(n_steps^-4)``).
        load_steps: initial number of equal load increments from 0 to the full loads; the
            increment is halved on failure (at most ``max_halvings`` times in a row) and doubled
            again after easy steps; at most ``max_load_steps`` increments are attempted in all.
        tol: convergence threshold on the scaled residual (see ``StaticsResult.residual``):
            frames to about ``tol`` rad, the centerline to about ``tol * L``, moments to about
            ``tol * max(K1, K2, K3) / L`` of the exact discrete solution.
        max_iter: Newton iterations per load increment.
        warm_start: a previous result on the same grid (e.g. from a nearby activation in an
            inverse solver); Newton starts from it at the full load and falls back to load
            continuation from zero if that fails (or, with ``check_stability``, if it ends on an
            unstable equilibrium).
        check_stability: run the Jacobi test (:attr:`StaticsResult.unstable_modes`, ~1 ms) on
            every accepted load step. A step from a stable to an unstable state is refined
            (down to 1/32 of the first increment) and, if stability is still lost, the whole
            continuation is retried once with 16x finer steps, so that a nearly symmetric rod
            past a buckling load (an upright arm with ``rho g A L^3 / EI > 7.84``, Greenhill)
            ends on its stable, buckled branch rather than on the unstable near-straight one.
            ``False`` skips all of this (``unstable_modes = None``).
        seek_stable: with ``check_stability``, when the continuation still ends on an unstable
            equilibrium (a *perfectly* symmetric rod past a bifurcation: the straight upright
            column stays an equilibrium at every load, so no load step leaves it), perturb it
            along its unstable mode, re-solve and return the stable neighbour with
            ``left_unstable_branch = True`` (docs/physics.md Sec. 8.5). If none is found, or
            with ``seek_stable=False``, the unstable equilibrium is returned with
            ``unstable_modes > 0`` and a :attr:`StaticsResult.note` saying so; never silently.

    Returns:
        :class:`StaticsResult`.

    Raises:
        StaticsError: no equilibrium found; the message names the cause (loads too large for
            the continuation or for the grid, a residual stalled at round-off, ...), the load
            factor reached and the residual. Numpy's floating-point warnings of the failed
            trial states are suppressed (they are expected, and the error says what happened).
        ValueError: invalid fields, loads or options.
    """
    if int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
    if int(load_steps) != load_steps or load_steps < 1:
        raise ValueError(f"load_steps must be a positive integer, got {load_steps!r}")
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol!r}")
    n_steps = int(n_steps)
    frame = _check_frame(base_frame)
    origin = vec3(np.zeros(3) if base_position is None else base_position, "base_position")
    grid = build_grid(fields, loads, n_steps, inextensible)
    if warm_start is not None and warm_start.n_steps != n_steps:
        raise ValueError(f"warm_start has {warm_start.n_steps} steps, this solve uses {n_steps}")
    # Far from equilibrium (loads too large for a load step, a Newton step out of the basin)
    # trial states overflow. Newton rejects them (non-finite merit), the continuation cuts the
    # step and in the end raises a StaticsError naming the cause, so numpy's overflow and
    # invalid-value RuntimeWarnings along the way are expected and would only be noise.
    with np.errstate(all="ignore"):
        return _solve(grid, origin, frame, loads, load_steps, tol, max_iter, max_halvings,
                      max_load_steps, warm_start, check_stability, seek_stable)


def _solve(grid, origin, frame, loads, load_steps, tol, max_iter, max_halvings, max_load_steps,
           warm_start, check_stability, seek_stable) -> StaticsResult:
    # The Jacobi stability test needs conservative loads; a dead tip couple is not.
    conservative = check_stability and not np.any(loads.tip_moment)

    def modes(D, m, ev):
        if not conservative:
            return None
        return unstable_modes(ev.T, D, m, node_stiffness(grid), float(grid.Z[-1]))

    cont = (load_steps, tol, max_iter, max_halvings, max_load_steps)
    note = "" if conservative or not check_stability else (
        "stability not judged: a dead tip moment is not a conservative load")
    iterations = 0
    if warm_start is not None:
        # Re-clamp: the warm start may come from another base frame; rotate it rigidly.
        Q = frame @ warm_start.D[0].T
        ok, D, m, ev, it, _ = newton(
            grid, 1.0, Q[None] @ warm_start.D, warm_start.m @ Q.T, tol, max_iter
        )
        iterations += it
        if ok:
            unstable = modes(D, m, ev)
            # An unstable end state may sit on the wrong branch: redo by continuation then.
            if not unstable:
                return _assemble(grid, origin, D, m, ev, iterations, 1, unstable, note=note)

    D, m, ev, unstable, it, accepted, lost = _continuation(grid, frame, conservative, *cont)
    iterations += it
    if lost:
        # Stability was lost along the load path. With load steps that are large compared to
        # the sharp turn of a near-bifurcating (nearly symmetric) rod, Newton lands on the
        # unstable branch; finer steps follow the stable one. Keep the retry if it is stable.
        retry = _continuation(grid, frame, conservative, 16 * load_steps, *cont[1:])
        iterations += retry[4]
        if retry[3] == 0:
            D, m, ev, unstable, _, accepted, _ = retry
    left = False
    if unstable and seek_stable:
        # Still unstable: a perfectly symmetric rod past a bifurcation (the straight column is
        # an equilibrium at every load; no load step can leave it) or a state past a limit
        # point. Look for the stable neighbour along the unstable mode.
        found = _stable_neighbour(grid, frame, modes, D, m, ev, cont)
        iterations += found[-1]
        if found[0] is not None:
            was = unstable
            D, m, ev, accepted, _ = found
            unstable, left = 0, True
            note = (f"left an unstable equilibrium ({was} unstable mode{'s' * (was > 1)}, "
                    "e.g. a straight column past its buckling load) for this stable neighbour, "
                    "found by perturbing it along its unstable mode")
    if unstable:
        searched = ("no stable neighbour found along the unstable mode" if seek_stable
                    else "no stable neighbour searched (seek_stable=False)")
        note = (f"UNSTABLE equilibrium: {unstable} unstable mode{'s' * (unstable > 1)} by the "
                f"Jacobi test and {searched}; the arm would not rest here (past a buckling or "
                "limit load?)")
    return _assemble(grid, origin, D, m, ev, iterations, accepted, unstable, left=left,
                     note=note)


def _with_imperfection(grid: Grid, du: np.ndarray) -> Grid:
    """The grid with intrinsic curvature ``u_hat + du`` (``du`` ``(n, 3)``, per interval)."""
    st = grid.stages
    return with_stages(grid, st._replace(uh=st.uh + du[None]))


def _stable_neighbour(grid, frame, modes, D, m, ev, cont):
    """A stable equilibrium next to the unstable one ``(D, m)`` (docs/physics.md Sec. 8.5).

    The unstable mode ``xi(Z)`` (:func:`~twin.model.statics.stability.unstable_mode_shape`)
    gives an imperfection: the intrinsic curvature that would rotate the arm's frames by
    ``eps xi`` (``d(eps xi)/dZ + omega x eps xi`` per unit grown length, ``eps = 1e-3``, then
    ``1e-1`` rad; both signs). The load continuation of the imperfect rod follows its stable
    branch (the imperfection makes the bifurcation an imperfect one); the imperfection is then
    removed at full load by Newton steps that keep to stable states.

    Returns ``(D, m, ev, accepted_load_steps, iterations)``, ``(None, ..., iterations)`` if no
    stable neighbour was found.
    """
    iterations = 0
    xi = unstable_mode_shape(ev.T, D, m, node_stiffness(grid), float(grid.Z[-1]))
    if xi is None:
        return None, None, None, 0, iterations
    st = grid.stages
    # Body rate and moment at the interval midpoints: the curvature change of the rotation
    # field xi is xi' + omega x xi (right perturbations D exp([xi]_x)), per unit grown length.
    xi_mid = 0.5 * (xi[1:] + xi[:-1])
    mb = np.einsum("kji,kj->ki", D[:-1], 0.5 * (m[1:] + m[:-1]))
    omega = st.zh[1][:, None] * (st.uh[1] + mb * st.ik[1])
    du = (np.diff(xi, axis=0) / grid.h + np.cross(omega, xi_mid)) / st.zh[1][:, None]
    for eps in _IMPERFECTIONS:
        for sign in (1.0, -1.0):
            bump = sign * eps * du
            try:
                Db, mbk, _, unstable, it, accepted, _ = _continuation(
                    _with_imperfection(grid, bump), frame, True, *cont[:-1],
                    _IMPERFECT_BUDGET * cont[-1], _IMPERFECT_CUTS)
            except StaticsError:
                continue
            iterations += it
            if unstable:
                continue
            out = _remove_imperfection(grid, bump, Db, mbk, modes, cont[1], cont[2])
            iterations += out[-1]
            if out[0] is not None:
                return out[0], out[1], out[2], accepted, iterations
    return None, None, None, 0, iterations


def _remove_imperfection(grid, bump, D, m, modes, tol, max_iter, max_cuts: int = 8):
    """Newton at full load while the imperfection ``bump`` is scaled from 1 to 0, keeping to
    stable states (steps doubled after a success, halved after a failure or a stable-to-unstable
    step). Returns ``(D, m, ev, iterations)``, ``(None, None, None, iterations)`` if it cannot
    reach 0 on a stable branch."""
    t, dt, iterations, cuts = 1.0, 1.0, 0, 0
    while cuts <= max_cuts:
        t_new = max(0.0, t - dt)
        g = grid if t_new == 0.0 else _with_imperfection(grid, t_new * bump)
        ok, D_new, m_new, ev, it, _ = newton(g, 1.0, D, m, tol, max_iter)
        iterations += it
        if ok and modes(D_new, m_new, ev) == 0:
            if t_new == 0.0:
                return D_new, m_new, ev, iterations
            t, D, m, dt = t_new, D_new, m_new, 2.0 * dt
        else:
            dt, cuts = 0.5 * dt, cuts + 1
    return None, None, None, iterations


# Why a continuation gave up (twin/model/kernels/_statics_core.h, ST_HALVINGS ...).
_WHY = {1: "increment halved {halvings} times", 2: "{attempts} load increments attempted",
        3: "a transfer matrix became singular"}


class Continuation(NamedTuple):
    """The end of a load continuation (:func:`_continuation`)."""

    D: np.ndarray  # (n+1, 3, 3) frames
    m: np.ndarray  # (n+1, 3) internal moments
    ev: Evaluation  # the end state's residual, defects, transfer matrices
    unstable: int | None  # Jacobi count (None: not judged)
    iterations: int  # Newton iterations, all increments
    accepted: int  # accepted load increments
    lost: bool  # a stable-to-unstable step was accepted with the smallest increment


class NewtonResult(NamedTuple):
    """The end of a Newton solve at one load factor (:func:`newton`)."""

    ok: bool  # converged to ``tol``
    D: np.ndarray  # (n+1, 3, 3) the final frames
    m: np.ndarray  # (n+1, 3) the final moments
    ev: Evaluation  # of the final state
    iterations: int
    best: float  # the smallest residual reached


def _continuation(grid, frame, conservative, load_steps, tol, max_iter, max_halvings,
                  max_load_steps, cuts: int = _STABILITY_CUTS) -> Continuation:
    """Load continuation from the unloaded rod to the full loads (see :func:`solve_statics`),
    one kernel (:func:`twin.model.kernels.statics_continuation`): secant predictor on
    ``SO(3) x R^3`` from the last two accepted states (from the unloaded state the start is that
    state itself: the first Newton step is then the tangent predictor), Newton, the increment
    halved on failure and doubled after easy steps (``<= 4`` iterations); with
    ``conservative`` every converged state gets the Jacobi test and a step from a stable to an
    unstable state is halved down to ``2^-cuts`` of the first increment.

    Returns a :class:`Continuation`.
    """
    n = len(grid.Z) - 1
    D, m = np.empty((n + 1, 3, 3)), np.empty((n + 1, 3))
    T, c, dr, de = np.empty((n, 6, 6)), np.empty((n, 6)), np.empty((n, 3)), np.empty(n)
    opts = (int(load_steps), float(tol), int(max_iter), int(max_halvings), int(max_load_steps),
            int(cuts), bool(conservative))
    out = statics_continuation(grid.packed, grid.params, np.ascontiguousarray(frame, dtype=float),
                               opts, D, m, T, c, dr, de)
    if out.status:
        why = _WHY[out.status].format(halvings=max_halvings, attempts=max_load_steps)
        raise StaticsError(failure_message(grid, out.lam, out.lam_new, out.best, out.last_it,
                                           why, tol),
                           load_factor=out.lam, residual=out.best)
    ev = Evaluation(T, c, np.array(out.tip), dr, de, out.residual, out.merit)
    return Continuation(D, m, ev, out.unstable if conservative else None, out.iterations,
                        out.accepted, bool(out.lost))


def _assemble(
    grid, origin, D, m, ev: Evaluation, iterations: int, accepted: int, unstable: int | None,
    *, left: bool = False, note: str = "",
) -> StaticsResult:
    n_world = grid.n_nodes
    mb = np.einsum("kji,kj->ki", D, m)
    # Node values of the fields: interval starts plus the end of the last interval.
    nodes = np.concatenate([grid.packed[:, 0], grid.packed[-1:, 2]])
    zh, uh, ik, ik0 = nodes[:, 0], nodes[:, 1:4], nodes[:, 4:7], nodes[:, 7]
    u = uh + mb * ik
    if grid.extensible:
        zeta = zh * (1.0 + np.einsum("ki,ki->k", n_world, D[:, :, 2]) * ik0)
    else:
        zeta = zh.copy()
    r = _positions(origin, ev.dr)
    return StaticsResult(
        Z=grid.Z,
        r=r,
        D=D,
        n=n_world,
        m=m,
        u=u,
        zeta=zeta,
        base_force=n_world[0].copy(),
        base_moment=m[0].copy(),
        energy=float(np.sum(ev.de)),
        converged=True,
        iterations=iterations,
        residual=ev.residual,
        load_steps=accepted,
        inextensible=not grid.extensible,
        unstable_modes=unstable,
        left_unstable_branch=left,
        note=note,
        grid=grid,
    )


class Evaluation(NamedTuple):
    """Discrete map, its defects and (approximate) Jacobian at given node values."""

    T: np.ndarray  # (n, 6, 6) d(D_end, m_end)/d(D_start, m_start) in (right-tangent, m) coords
    c: np.ndarray  # (n, 6) defects: log(D_{k+1}^T Phi_D), Phi_m - m_{k+1}
    tip: np.ndarray  # (3,) lam * m_tip - m_n
    dr: np.ndarray  # (n, 3)
    de: np.ndarray  # (n,)
    residual: float  # scaled: L1 over the grid of the defects, max over components
    merit: float  # scaled squared 2-norm


def newton(grid: Grid, lam: float, D: np.ndarray, m: np.ndarray, tol: float,
           max_iter: int) -> NewtonResult:
    """Newton with backtracking on the multiple-shooting residual at load factor ``lam``
    (one kernel: :func:`twin.model.kernels.statics_newton`). The correction is the condensed
    system (:func:`condense`) with the approximate transfer matrices (Eq. 8.10); a full step
    is tried first, then up to 5 halvings on the squared residual; it gives up at
    ``max_iter`` iterations, when 4 iterations gain less than 10x (outside the basin: the
    caller cuts the load increment), or on a non-finite state.

    Returns a :class:`NewtonResult`.
    """
    n = len(grid.Z) - 1
    D = np.array(D, dtype=float, order="C")
    m = np.array(m, dtype=float, order="C")
    T, c, dr, de = np.empty((n, 6, 6)), np.empty((n, 6)), np.empty((n, 3)), np.empty(n)
    out = statics_newton(grid.packed, grid.params, float(lam), float(tol), int(max_iter), D, m,
                         T, c, dr, de)
    ev = Evaluation(T, c, np.array(out.tip), dr, de, out.residual, out.merit)
    return NewtonResult(bool(out.ok), D, m, ev, out.iterations, out.best)


def evaluate(grid: Grid, lam: float, D: np.ndarray, m: np.ndarray) -> Evaluation:
    """The residual, defects and transfer matrices at the given node values (Newton without
    an iteration)."""
    return newton(grid, lam, D, m, np.finfo(float).tiny, 0).ev


def condense(T: np.ndarray, c: np.ndarray, tip_target: np.ndarray) -> np.ndarray:
    """Solve the linearised multiple-shooting system for ``q`` right-hand sides.

    Node corrections ``x_k = (xi_k, mu_k)`` obey ``x_{k+1} = T_k x_k + c_k`` with ``xi_0 = 0``
    (clamped frame) and ``mu_n = tip_target`` (tip moment). Every ``x_k`` is an affine function
    of the 3 shooting unknowns ``mu_0`` (a recursion along the grid, one kernel:
    :func:`twin.model.kernels.statics_condense`); its 3x3 block at the tip is the
    single-shooting Jacobian ``d m(L) / d m(0)``.

    Args:
        T: ``(n, 6, 6)``; c: ``(n, 6, q)``; tip_target: ``(3, q)``.

    Returns:
        ``(n+1, 6, q)`` corrections.

    Raises:
        np.linalg.LinAlgError: the shooting Jacobian is singular (or the system not finite).
    """
    n, q = len(T), c.shape[-1]
    x = np.empty((n + 1, 6, q))
    try:
        statics_condense(np.ascontiguousarray(T, dtype=float), np.ascontiguousarray(c, dtype=float),
                         np.ascontiguousarray(tip_target, dtype=float), x, int(q))
    except ArithmeticError as exc:
        raise np.linalg.LinAlgError(str(exc)) from None
    return x


def _positions(base_position: np.ndarray, dr: np.ndarray) -> np.ndarray:
    return np.concatenate([base_position[None], base_position[None] + np.cumsum(dr, axis=0)])
