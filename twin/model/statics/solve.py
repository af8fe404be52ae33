"""Equilibrium of the clamped, loaded rod: multiple shooting condensed to the 3x3 shooting
system, Newton with backtracking, load continuation that follows the stable branch
(docs/physics.md Sec. 8; the method is described in :mod:`twin.model.statics`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from twin.errors import ModelError
from twin.lie import exp_so3, log_so3, prefix_products
from twin.model.statics.grid import (
    Grid,
    RodFields,
    build_grid,
    intrinsic,
    rkmk_step,
    transfer_approx,
    vec3,
)
from twin.model.statics.stability import unstable_modes
from twin.spec.loads import Loads

# A load increment that leads from a stable to an unstable state is halved until it is 2^-5 of
# the initial increment; an unstable state reached with the smallest increment is accepted as a
# genuine loss of stability (a perfect column past its buckling load, a limit point).
_STABILITY_CUTS = 5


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
            energy criterion does not apply.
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

    @property
    def n_steps(self) -> int:
        return len(self.Z) - 1

    @property
    def stable(self) -> bool | None:
        """``True`` if the equilibrium is stable; ``None`` if not checked or not decidable."""
        return None if self.unstable_modes is None else self.unstable_modes == 0


def _check_frame(base_frame) -> np.ndarray:
    F = np.array(np.eye(3) if base_frame is None else base_frame, dtype=float)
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

    Returns:
        :class:`StaticsResult`.

    Raises:
        StaticsError: no equilibrium found; the message names the load factor reached and the
            residual.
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

    # The Jacobi stability test needs conservative loads; a dead tip couple is not.
    conservative = check_stability and not np.any(loads.tip_moment)

    def modes(D, m, ev):
        return unstable_modes(ev.T, D, m) if conservative else None

    iterations = 0
    if warm_start is not None:
        if warm_start.n_steps != n_steps:
            raise ValueError(
                f"warm_start has {warm_start.n_steps} steps, this solve uses {n_steps}"
            )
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
                return _assemble(grid, origin, D, m, ev, iterations, 1, unstable)

    D, m, ev, unstable, it, accepted, lost = _continuation(
        grid, frame, modes, load_steps, tol, max_iter, max_halvings, max_load_steps
    )
    iterations += it
    if lost:
        # Stability was lost along the load path. With load steps that are large compared to
        # the sharp turn of a near-bifurcating (nearly symmetric) rod, Newton lands on the
        # unstable branch; finer steps follow the stable one. Keep the retry if it is stable.
        retry = _continuation(
            grid, frame, modes, 16 * load_steps, tol, max_iter, max_halvings, max_load_steps
        )
        iterations += retry[4]
        if retry[3] == 0:
            D, m, ev, unstable, _, accepted, _ = retry
    return _assemble(grid, origin, D, m, ev, iterations, accepted, unstable)


def _continuation(grid, frame, modes, load_steps, tol, max_iter, max_halvings, max_load_steps):
    """Load continuation from the unloaded rod to the full loads (see :func:`solve_statics`).

    Returns ``(D, m, ev, unstable_modes, iterations, accepted_steps, lost_stability)``.
    """
    D, m = intrinsic(grid, frame)
    lam = 0.0
    history: list[tuple[float, np.ndarray, np.ndarray]] = [(0.0, D, m)]
    ev, unstable, lost = None, 0, False
    dlam = 1.0 / load_steps
    dlam_min = dlam / 2**_STABILITY_CUTS
    halvings = attempts = accepted = iterations = 0
    while lam < 1.0:
        attempts += 1
        lam_new = min(1.0, lam + dlam)
        D_pred, m_pred = _predict(history, lam_new)
        ok, D_new, m_new, ev_new, it, best = newton(grid, lam_new, D_pred, m_pred, tol, max_iter)
        iterations += it
        if ok:
            unstable_new = modes(D_new, m_new, ev_new)
            if unstable_new and unstable == 0:
                if dlam > dlam_min:
                    # From a stable state the step reached an unstable one: it jumped to
                    # another branch or crossed a stability limit. Smaller increments follow
                    # the stable branch; if they keep failing, the limit is real (a perfect
                    # column past its buckling load, a limit point) and the step is accepted.
                    dlam *= 0.5
                    continue
                lost = True
            lam, ev, unstable = lam_new, ev_new, unstable_new
            history = [*history[-1:], (lam, D_new, m_new)]
            accepted += 1
            halvings = 0
            if it <= 4:  # easy step: let the increment grow again
                dlam = min(2.0 * dlam, 1.0)
            continue
        halvings += 1
        if halvings > max_halvings or attempts >= max_load_steps:
            why = (
                f"increment halved {max_halvings} times"
                if halvings > max_halvings
                else f"{max_load_steps} load increments attempted"
            )
            raise StaticsError(
                f"loaded statics did not converge: equilibrium found up to load factor "
                f"{lam:.6g} of the full loads; at load factor {lam_new:.6g} Newton reached "
                f"residual {best:.3e} > tol {tol:.1e} after {it} iterations ({why}). "
                f"Try more load_steps or n_steps, or check the loads (buckling?)",
                load_factor=lam,
                residual=best,
            )
        dlam *= 0.5

    D, m = history[-1][1], history[-1][2]
    if ev is None:  # zero loads: the intrinsic shape is the solution
        ev = evaluate(grid, 1.0, D, m)
        unstable = modes(D, m, ev)
    return D, m, ev, unstable, iterations, accepted, lost


def _predict(history, lam_new: float):
    """Warm start for the next load factor: secant extrapolation on SO(3) x R^3 from the last
    two accepted states. From the unloaded state the start is the unloaded state itself: the
    first Newton step from there is then the tangent (Euler) predictor, which beat a
    frozen-shape moment guess in trials."""
    lam_b, D_b, m_b = history[-1]
    if len(history) < 2:
        return D_b, m_b
    lam_a, D_a, m_a = history[-2]
    s = (lam_new - lam_b) / (lam_b - lam_a)
    rel = log_so3(np.swapaxes(D_a, -1, -2) @ D_b)
    return D_b @ exp_so3(s * rel), m_b + s * (m_b - m_a)


def _assemble(
    grid, origin, D, m, ev: Evaluation, iterations: int, accepted: int, unstable: int | None
) -> StaticsResult:
    n_world = grid.n_nodes
    mb = np.einsum("kji,kj->ki", D, m)
    # Node values of the fields: interval starts plus the end of the last interval.
    ik = np.concatenate([grid.stages.ik[0], grid.stages.ik[2][-1:]])
    zh = np.concatenate([grid.stages.zh[0], grid.stages.zh[2][-1:]])
    uh = np.concatenate([grid.stages.uh[0], grid.stages.uh[2][-1:]])
    u = uh + mb * ik
    if grid.extensible:
        ik0 = np.concatenate([grid.stages.ik0[0], grid.stages.ik0[2][-1:]])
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


def evaluate(grid: Grid, lam: float, D: np.ndarray, m: np.ndarray) -> Evaluation:
    D_end, m_end, dr, de, D2, m2 = rkmk_step(D[:-1], m[:-1], grid.stages, lam, grid.h,
                                             grid.extensible)
    c = np.concatenate([log_so3(np.swapaxes(D[1:], -1, -2) @ D_end), m_end - m[1:]], axis=-1)
    tip = lam * grid.m_tip - m[-1]
    scaled_c = c.copy()
    scaled_c[:, 3:] /= grid.m_ref
    scaled_tip = tip / grid.m_ref
    # Defects of all intervals add up along the rod, so their sum (not their maximum) bounds
    # the distance to the exact discrete solution: an L1 norm over the grid.
    residual = float(max(np.max(np.sum(np.abs(scaled_c), axis=0)), np.max(np.abs(scaled_tip))))
    merit = float(np.sum(scaled_c**2) + np.sum(scaled_tip**2))
    if not np.isfinite(merit):
        residual = merit = np.inf
        T = np.full((len(c), 6, 6), np.nan)
    else:
        T = transfer_approx(D2, m2, grid.stages, lam, grid.h, grid.extensible)
    return Evaluation(T, c, tip, dr, de, residual, merit)


def condense(T: np.ndarray, c: np.ndarray, tip_target: np.ndarray) -> np.ndarray:
    """Solve the linearised multiple-shooting system for ``q`` right-hand sides.

    Node corrections ``x_k = (xi_k, mu_k)`` obey ``x_{k+1} = T_k x_k + c_k`` with ``xi_0 = 0``
    (clamped frame) and ``mu_n = tip_target`` (tip moment). Prefix products of the augmented
    ``(6+q)``-square maps give every ``x_k`` as an affine function of the 3 shooting unknowns
    ``mu_0``; their 3x3 block is the single-shooting Jacobian ``d m(L) / d m(0)``.

    Args:
        T: ``(n, 6, 6)``; c: ``(n, 6, q)``; tip_target: ``(3, q)``.

    Returns:
        ``(n+1, 6, q)`` corrections.
    """
    n, q = len(T), c.shape[-1]
    M = np.zeros((n, 6 + q, 6 + q))
    M[:, :6, :6] = T
    M[:, :6, 6:] = c
    M[:, 6:, 6:] = np.eye(q)
    S = prefix_products(M, left=True)[:, :6, 3:]  # columns for mu_0 and the affine parts
    G = S[-1, 3:, :3]
    mu0 = np.linalg.solve(G, tip_target - S[-1, 3:, 3:])  # (3, q)
    x = np.empty((n + 1, 6, q))
    x[0, :3] = 0.0
    x[0, 3:] = mu0
    x[1:] = S[:, :, :3] @ mu0 + S[:, :, 3:]
    return x


def newton(grid: Grid, lam: float, D: np.ndarray, m: np.ndarray, tol: float, max_iter: int):
    """Newton with backtracking on the multiple-shooting residual at load factor ``lam``.

    Returns ``(ok, D, m, ev, iterations, best_residual)``.
    """
    ev = evaluate(grid, lam, D, m)
    history = [ev.residual]
    for it in range(max_iter + 1):
        if ev.residual <= tol:
            return True, D, m, ev, it, ev.residual
        # Healthy iterations contract by >= 100x (O(h^2) Jacobian error); no 10x gain over 4
        # iterations means the start is outside the basin: give up so the caller cuts the load
        # increment instead of wasting iterations.
        stalled = it >= 4 and history[-1] > 0.1 * history[-5]
        if it == max_iter or stalled or not np.isfinite(ev.merit):
            break
        try:
            x = condense(ev.T, ev.c[:, :, None], ev.tip[:, None])[:, :, 0]
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(x)):
            break
        alpha = 1.0
        # Backtracking on the squared residual; a full step is the rule near the solution.
        for _ in range(6):
            D_try = D @ exp_so3(alpha * x[:, :3])
            m_try = m + alpha * x[:, 3:]
            ev_try = evaluate(grid, lam, D_try, m_try)
            if ev_try.merit < ev.merit:
                break
            alpha *= 0.5
        else:
            break
        D, m, ev = D_try, m_try, ev_try
        history.append(ev.residual)
    return False, D, m, ev, it, min(history)


def _positions(base_position: np.ndarray, dr: np.ndarray) -> np.ndarray:
    return np.concatenate([base_position[None], base_position[None] + np.cumsum(dr, axis=0)])
