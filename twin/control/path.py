"""Quasi-static paths from the rest pose to a goal activation (paper Sec. III-A).

* :func:`scaling_path`: ``Gamma(s) = s Gamma_G``, ``s in [0, 1]``; reports where it collides.
* :func:`obstacle_aware_path`: the fix the paper proposes. A chain of sub-problems whose goals
  interpolate from the start pose to the goal (every position target moves on the straight line
  from where the start pose has it to where the goal wants it; direction targets on the great
  circle), each solved with the full constraint set including the obstacles and warm-started
  from the previous waypoint. Between waypoints the activation moves linearly; a segment that
  cannot be certified clear is split by a new sub-problem at its middle.

How "every pose clears" is guaranteed (not just sampled). For one pose, the clearance of the
whole body is bounded below on a uniform ``Z`` grid (:func:`twin.control.clearance.body_clearance`:
constant centerline speed ``|zeta_hat|`` and 1-Lipschitz signed distances). Along a segment
``Gamma(t) = Gamma_a + t (Gamma_b - Gamma_a)``, ``t in [0, 1]``, every centerline point moves at
a speed bounded by

    |dr(Z)/dt| <= |dzeta| Z + zeta_max (|dzeta| u_max + zeta_max du_max) Z^2 / 2 =: Lambda

(from ``dr(Z) = int_0^Z [D dv + (D domega) x (r(Z) - r(s))] ds`` with ``|r(Z) - r(s)| <= zeta
(Z - s)``, ``domega = dzeta u + zeta du``; ``zeta``, ``|u|`` are convex along the segment, so
their maxima are at its ends; ``du = u(Gamma_b - Gamma_a)`` is constant; on a tapered arm every
factor is replaced by its maximum over ``Z``, :func:`twin.model.strains.u_hat_bound`). So a
pose at ``t``
has clearance at least ``certified(t_i) - Lambda |t - t_i|`` for any checked pose ``t_i``; the
checker bisects until each interval is certified, or a sampled pose is found inside an obstacle
(a witnessed collision), or the refinement budget ends (reported as uncertified).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from twin.control.clearance import body_clearance
from twin.control.objectives import goal_error
from twin.control.problem import Problem
from twin.control.solver import SolveResult, solve
from twin.model.activation import fourier_coefficients, model_input
from twin.model.helix import helix
from twin.model.kinematics import intrinsic_shape
from twin.model.strains import gamma_constants, strain_field, u_hat_bound
from twin.spec.scenario import (
    ConfigurationTerm,
    DirectionTerm,
    EndpointTerm,
    Objective,
    PathSettings,
)

#: Uniform Z samples per pose for path checks (margin |zeta_hat| L / 400).
PATH_Z_SAMPLES = 201
#: Uniform Z samples for poses whose certificate fails on the coarse grid.
DENSE_Z_SAMPLES = 2001
#: SLSQP iterations of an intermediate sub-goal's solve (the last sub-problem gets the
#: scenario's ``max_iterations``). Against an obstacle, inside the trust region, SLSQP can
#: wander for all of its 200 iterations while the cost changes by 1e-5 (Fig. 3(c)); the
#: waypoint only has to be feasible and its segment certified clear.
SUBGOAL_ITERATIONS = 30
#: Bisection depth and pose budget of the clearance certificate along one segment.
MAX_BISECTIONS = 16
MAX_POSES = 4096


@dataclass(frozen=True, eq=False)
class PathCheck:
    """Clearance of a piecewise-linear activation path ``Gamma(s)``."""

    s: np.ndarray  # (k,) checked path parameters
    clearance: np.ndarray  # (k,) sampled min(phi - R0) of each checked pose
    certified: np.ndarray  # (k,) certified lower bound on each pose's body clearance
    clear: bool  # certified: every pose for every s in [0, 1] clears every obstacle
    collides: bool  # witnessed: some checked pose intersects an obstacle
    collisions: tuple[tuple[float, float], ...]  # s-intervals of colliding checked poses

    @property
    def min_clearance(self) -> float:
        return float(np.min(self.clearance)) if self.clearance.size else float("inf")

    def to_dict(self) -> dict:
        return {"clear": self.clear, "collides": self.collides,
                "collisions": [list(c) for c in self.collisions],
                "min_clearance": self.min_clearance, "checked_poses": int(self.s.size)}


@dataclass(frozen=True, eq=False)
class QuasiStaticPath:
    """Waypoints of a quasi-static path and its clearance certificate."""

    s: np.ndarray  # (K+1,) waypoint parameters, 0 ... 1
    gamma: np.ndarray  # (K+1, n) waypoint activations (linear in between)
    clear: bool  # every pose along the path clears every obstacle (certified)
    check: PathCheck
    scaling: PathCheck  # the plain scaling path s * Gamma_goal, for comparison
    goal: SolveResult  # the goal solve the path ends at (or was compared with)
    waypoints: tuple[SolveResult | None, ...]  # sub-problem answers (None where not solved)
    method: str  # "chain" or "scaling"
    subgoals: np.ndarray | None = None  # (K+1,) how far along start -> goal each sub-goal was
    reached: bool = False  # the path ends at a pose that reaches the goal (target met)
    at_goal: bool = False  # the path ends at the goal solve's pose, or one no worse
    end_error: float | None = None  # goal error of the last pose / L (objectives.term_errors)
    goal_error: float | None = None  # goal error of the goal solve / L

    #: ``clear`` is certified for every pose along the segments, not only at the waypoints
    certified_segments = True

    @property
    def stops_short(self) -> bool:
        """The path does not end at its goal (``at_goal`` is False)."""
        return not self.at_goal

    def to_dict(self) -> dict:
        return {
            "method": self.method, "s": self.s.tolist(), "gamma": self.gamma.tolist(),
            "subgoals": None if self.subgoals is None else self.subgoals.tolist(),
            "clear": self.clear, "reached": self.reached, "at_goal": self.at_goal,
            "stops_short": self.stops_short, "end_error": self.end_error,
            "goal_error": self.goal_error,
            "check": self.check.to_dict(),
            "scaling": self.scaling.to_dict(),
            "goal": {"gamma": self.goal.gamma.tolist(), "cost": self.goal.cost,
                     "feasible": self.goal.feasible, "reached": self.goal.reached},
        }


# ---------------------------------------------------------------------------------------------
# clearance of poses and segments


def pose_clearance(problem: Problem, gamma: np.ndarray, *, samples: int = PATH_Z_SAMPLES):
    """Sampled and certified body clearance ``(k,)`` of poses ``gamma (k, n)`` on ``samples``
    uniform ``Z``."""
    arm = problem.arm
    gamma = np.atleast_2d(gamma)
    if not problem.obstacles:
        inf = np.full(len(gamma), np.inf)
        return inf, inf
    Z = np.linspace(0.0, arm.length, samples)
    if problem.plan.closed:
        r, _, zeta, _, _ = helix(gamma_constants(arm), model_input(arm, gamma), Z, frames=False)
    else:
        shape = intrinsic_shape(arm, gamma, Z, check=False, strains=False)
        r, zeta = shape.r, shape.zeta_hat
    return body_clearance(problem.obstacles, r, zeta, arm.outer_radius,
                          arm.length / (samples - 1))


def _u_bound(arm, gamma: np.ndarray) -> np.ndarray:
    """Bound on ``max_Z |u_hat(Z)|`` ``(...)`` for ``gamma (..., n)`` (convex in gamma)."""
    field = strain_field(arm)
    return np.max(u_hat_bound(field, fourier_coefficients(arm, gamma)), axis=-1)


def segment_speed(problem: Problem, g0: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """``Lambda``: a bound on how fast any centerline point moves per unit of the segment
    parameter ``t`` of ``Gamma(t) = g0 + t (g1 - g0)`` (module docstring); ``g0, g1 (..., n)``
    give ``(...)``."""
    arm = problem.arm
    L = arm.length
    dz = problem.plan.dzeta  # (n, nz): on the plan's zeta grid, take the maxima over Z
    g0 = np.asarray(g0, dtype=float)
    g1 = np.asarray(g1, dtype=float)
    delta = g1 - g0
    dzeta = np.max(np.abs(delta @ dz), axis=-1)
    zmax = np.max(np.maximum(np.abs(1.0 + g0 @ dz), np.abs(1.0 + g1 @ dz)), axis=-1)
    umax = np.maximum(_u_bound(arm, g0), _u_bound(arm, g1))
    du = _u_bound(arm, delta)
    return dzeta * L + zmax * (dzeta * umax + zmax * du) * L * L / 2


def _check_segment(problem: Problem, g0, g1, samples: int, *, verdict_only: bool = False):
    """Certify one linear segment: returns ``t``, sampled and certified clearances, and the
    verdicts ``(clear, collides)``. ``verdict_only``: stop bisecting as soon as a pose's own
    dense certificate fails (the segment then cannot be certified: ``clear`` is the same,
    ``collides`` and the samples are only what was seen so far)."""
    def poses(t):
        return g0 + t[:, None] * (g1 - g0)

    t = np.linspace(0.0, 1.0, samples)
    c, cert = pose_clearance(problem, poses(t))
    dense_done = np.zeros(t.size, bool)
    for _ in range(MAX_BISECTIONS):
        if np.any(c < 0):
            break
        # a pose whose own certificate fails needs a finer Z grid, not a finer s grid
        redo = (cert < 0) & ~dense_done
        if np.any(redo):
            c[redo], cert[redo] = pose_clearance(problem, poses(t[redo]), samples=DENSE_Z_SAMPLES)
            dense_done[redo] = True
        if verdict_only and np.any(dense_done & (cert < 0)):
            break  # min(cert) - Lambda / 2 < 0 next to this pose, whatever the bisection finds
        lam = segment_speed(problem, poses(t[:-1]), poses(t[1:]))  # per unit t of each piece
        bound = np.minimum(cert[:-1], cert[1:]) - lam / 2
        bad = np.flatnonzero((bound < 0) & (cert[:-1] >= 0) & (cert[1:] >= 0))
        if bad.size == 0 or t.size + bad.size > MAX_POSES:
            break
        tm = 0.5 * (t[bad] + t[bad + 1])
        cm, certm = pose_clearance(problem, poses(tm))
        order = np.argsort(np.concatenate([t, tm]), kind="stable")
        t = np.concatenate([t, tm])[order]
        c = np.concatenate([c, cm])[order]
        cert = np.concatenate([cert, certm])[order]
        dense_done = np.concatenate([dense_done, np.zeros(tm.size, bool)])[order]
    collides = bool(np.any(c < 0))
    lam = segment_speed(problem, poses(t[:-1]), poses(t[1:]))
    clear = (not collides) and bool(np.all(np.minimum(cert[:-1], cert[1:]) - lam / 2 >= 0))
    return t, c, cert, clear, collides


def check_path(problem: Problem, s: np.ndarray, gamma: np.ndarray, *,
               samples: int = 16) -> PathCheck:
    """Certify the piecewise-linear path through waypoints ``(s_k, gamma_k)``, ``gamma (K+1, n)``.

    Each segment is checked at ``samples`` uniform poses, then bisected where the certificate
    fails (at most :data:`MAX_BISECTIONS` levels and :data:`MAX_POSES` poses per segment);
    poses whose own ``Z`` certificate fails are re-checked on :data:`DENSE_Z_SAMPLES` points."""
    s = np.asarray(s, dtype=float)
    gamma = np.asarray(gamma, dtype=float)
    all_s, all_c, all_cert = [], [], []
    clear, collides = True, False
    for k in range(len(s) - 1):
        if not problem.obstacles:
            t = np.array([0.0, 1.0])
            c = cert = np.full(2, np.inf)
        else:
            t, c, cert, seg_clear, seg_collides = _check_segment(problem, gamma[k],
                                                                 gamma[k + 1], samples)
            clear &= seg_clear
            collides |= seg_collides
        ss = s[k] + t * (s[k + 1] - s[k])
        keep = slice(None) if k == 0 else slice(1, None)
        all_s.append(ss[keep])
        all_c.append(c[keep])
        all_cert.append(cert[keep])
    S = np.concatenate(all_s)
    C = np.concatenate(all_c)
    return PathCheck(s=S, clearance=C, certified=np.concatenate(all_cert), clear=bool(clear),
                     collides=bool(collides), collisions=_intervals(S, C < 0))


def _intervals(s: np.ndarray, mask: np.ndarray) -> tuple[tuple[float, float], ...]:
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = s[i]
        if not m and start is not None:
            out.append((float(start), float(s[i - 1])))
            start = None
    if start is not None:
        out.append((float(start), float(s[-1])))
    return tuple(out)


# ---------------------------------------------------------------------------------------------
# paths


def scaling_path(problem: Problem, gamma_goal, *, samples: int = 201) -> PathCheck:
    """Check ``Gamma(s) = s Gamma_G`` (paper Sec. III-A) at ``samples`` uniform ``s`` (then
    certified by bisection)."""
    g = np.asarray(gamma_goal, dtype=float)
    return check_path(problem, np.array([0.0, 1.0]), np.stack([np.zeros_like(g), g]),
                      samples=samples)


def _interpolated(problem: Problem, start: np.ndarray, s: float, ref=None) -> Objective:
    """The objective whose targets are ``s`` of the way from the start pose's to the goal's:
    on straight lines (``ref=None``), or where the reference pose ``ref`` (the scaled goal
    activation) has them."""
    arm = problem.arm
    if ref is not None:
        return _targets_of(problem, ref)
    terms = []
    for term in problem.objective.terms:
        if isinstance(term, EndpointTerm):
            p0 = intrinsic_shape(arm, start, np.array([arm.length]), check=False,
                                 strains=False).r[-1]
            tgt = (1 - s) * p0 + s * np.asarray(term.target)
            terms.append(EndpointTerm(target=tuple(tgt), weight=term.weight))
        elif isinstance(term, ConfigurationTerm):
            Z = np.asarray(term.at, dtype=float)
            order = np.argsort(Z)
            p0 = np.empty((len(Z), 3))
            p0[order] = intrinsic_shape(arm, start, Z[order], check=False, strains=False).r
            pts = (1 - s) * p0 + s * np.asarray(term.points)
            terms.append(ConfigurationTerm(points=tuple(map(tuple, pts)), at=term.at,
                                           weights=term.weights, weight=term.weight))
        elif isinstance(term, DirectionTerm):
            d0 = intrinsic_shape(arm, start, np.array([arm.length]), check=False,
                                 strains=False).D[-1, :, 2]
            d1 = np.asarray(term.direction)
            angle = np.arccos(np.clip(d0 @ d1, -1, 1))
            if angle < 1e-12:
                d = d1
            else:
                d = (np.sin((1 - s) * angle) * d0 + np.sin(s * angle) * d1) / np.sin(angle)
            terms.append(DirectionTerm(direction=tuple(d / np.linalg.norm(d)),
                                       weight=term.weight))
    return Objective(terms=tuple(terms))


def _targets_of(problem: Problem, gamma: np.ndarray) -> Objective:
    """The objective with every target replaced by where the pose ``gamma`` has it."""
    arm = problem.arm
    tip = intrinsic_shape(arm, gamma, np.array([arm.length]), check=False, strains=False)
    terms = []
    for term in problem.objective.terms:
        if isinstance(term, EndpointTerm):
            terms.append(EndpointTerm(target=tuple(tip.r[-1]), weight=term.weight))
        elif isinstance(term, ConfigurationTerm):
            Z = np.asarray(term.at, dtype=float)
            order = np.argsort(Z)
            p = np.empty((len(Z), 3))
            p[order] = intrinsic_shape(arm, gamma, Z[order], check=False, strains=False).r
            terms.append(ConfigurationTerm(points=tuple(map(tuple, p)), at=term.at,
                                           weights=term.weights, weight=term.weight))
        else:
            terms.append(DirectionTerm(direction=tuple(tip.D[-1, :, 2]), weight=term.weight))
    return Objective(terms=tuple(terms))


def obstacle_aware_path(
    problem: Problem,
    *,
    steps: int = PathSettings.steps,
    gamma_start=None,
    goal: SolveResult | None = None,
    samples: int = PathSettings.samples,
    max_refinements: int = PathSettings.max_refinements,
    interpolation: str = "scaling",
    progress: Callable[[float, float], None] | None = None,
) -> QuasiStaticPath:
    """The chain of sub-problems of paper Sec. III-A (module docstring).

    ``steps`` sub-problems at ``s = k / steps`` (defaults: ``[path]``,
    :class:`~twin.spec.scenario.PathSettings`); ``gamma_start`` defaults to the
    rest pose ``0`` (clipped to the bounds); ``goal`` is the goal solve (default:
    :func:`solve` of ``problem``). The sub-goal at ``s`` is where the pose
    ``start + s (Gamma_G - start)`` puts each target (``interpolation="scaling"``: the chain
    follows the scaling path and deviates from it only where the obstacles force it to, so it
    stays on the goal's side of them) or the straight line between the start's and the goal's
    targets (``"linear"``). The last sub-problem is ``problem`` itself.

    A chain can stall against an obstacle or settle in another local optimum; then the chain
    from the goal back to the start is tried (it starts on the goal's side), and then both with
    the other interpolation. The first chain that is certified clear and ends at the goal is
    returned; if none does, the forward chain is, with ``at_goal = False`` and its
    ``end_error``: the path stops short, and says by how much. ``progress(done, 4)`` is called
    after each chain tried.
    """
    if interpolation not in ("scaling", "linear"):
        raise ValueError(f"interpolation must be 'scaling' or 'linear', got {interpolation!r}")
    steps, samples, max_refinements = int(steps), int(samples), int(max_refinements)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    lo, hi = problem.lower, problem.upper
    start = np.clip(np.zeros(problem.n) if gamma_start is None
                    else np.asarray(gamma_start, dtype=float), lo, hi)
    goal = goal if goal is not None else solve(problem)
    scaling = scaling_path(problem, goal.gamma)
    kw = dict(steps=steps, samples=samples, max_refinements=max_refinements)
    order = [interpolation, "linear" if interpolation == "scaling" else "scaling"]
    attempts = [(how, back) for how in order for back in (False, True)]
    first, chosen = None, None
    for k, (how, back) in enumerate(attempts):
        chain = (_backward(problem, start, goal, interpolation=how, **kw) if back else
                 _forward(problem, start, goal, interpolation=how, **kw))
        first = first or chain
        if progress is not None:
            progress(k + 1, len(attempts))
        if chain.clear and chain.at_goal:
            chosen = chain
            break
    chosen = chosen or first
    g_arr = chosen.gamma
    # path parameter: cumulative activation change, so s = 0.25 ... are evenly spread poses
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(g_arr, axis=0), axis=1))])
    s_arr = d / d[-1] if d[-1] > 0 else np.linspace(0.0, 1.0, len(d))
    check = check_path(problem, s_arr, g_arr, samples=samples)
    end_error = goal_error(problem.goal_errors(g_arr[-1]))
    return QuasiStaticPath(s=s_arr, gamma=g_arr, clear=check.clear, check=check, scaling=scaling,
                           goal=goal, waypoints=chosen.results, method=chosen.method,
                           subgoals=chosen.subgoals, reached=bool(chosen.reached),
                           at_goal=bool(chosen.at_goal), end_error=end_error,
                           goal_error=goal_error(problem.goal_errors(goal.gamma)))


def _forward(problem: Problem, start, goal: SolveResult, *, interpolation, **kw) -> _Chain:
    """The chain from the start to the goal. It is at the goal when it converged to a pose as
    good as the goal solve's (both reach the target, or its cost is no worse); its last
    waypoint is then replaced by the goal solve's own pose when the step there is certified
    clear (the two differ by the solver's tolerance, or are two exact hits of the target)."""
    c = _chain(problem, start, goal.gamma, problem.objective, interpolation=interpolation, **kw)
    good = c.finished and ((goal.reached and c.reached)
                           or c.cost <= goal.cost + 1e-9 * max(1.0, goal.cost))
    method = "chain" if interpolation == "scaling" else "chain (linear)"
    if good and len(c.gamma) > 1 and clear_segment(problem, c.gamma[-2], goal.gamma,
                                                   kw["samples"]):
        g = np.vstack([c.gamma[:-1], goal.gamma])
        return dataclasses.replace(c, gamma=g, at_goal=True, reached=goal.reached,
                                   cost=goal.cost, method=method)
    return dataclasses.replace(c, at_goal=good, method=method)


def _backward(problem: Problem, start, goal: SolveResult, *, interpolation, **kw) -> _Chain:
    """The chain from the goal back to the start, reversed: it starts on the goal's side of
    the obstacles, which a forward chain may never reach. It ends exactly at the goal."""
    span = float(np.max(problem.upper - problem.lower))
    tol = 1e-6 * max(1.0, span)
    back = _chain(problem, goal.gamma, start, _targets_of(problem, start),
                  interpolation=interpolation, **kw)
    g = back.gamma
    if float(np.max(np.abs(g[-1] - start))) > tol and clear_segment(
            problem, g[-1], start, kw["samples"]):
        g = np.vstack([g, start])
    ok = float(np.max(np.abs(g[-1] - start))) <= tol
    if ok:
        g = np.vstack([g[:-1], start])  # end exactly at the start
    subgoals = 1.0 - np.concatenate([back.subgoals, [1.0] * (len(g) - len(back.subgoals))])
    method = "chain (from the goal back" + (")" if interpolation == "scaling" else ", linear)")
    return _Chain(gamma=g[::-1].copy(), subgoals=subgoals[::-1], results=(None,) * len(g),
                  clear=bool(back.clear and ok), reached=goal.reached, finished=ok,
                  cost=goal.cost, at_goal=ok, method=method)


@dataclass(frozen=True, eq=False)
class _Chain:
    gamma: np.ndarray  # (K+1, n)
    subgoals: np.ndarray  # (K+1,)
    results: tuple
    clear: bool
    reached: bool  # the last pose reaches the final sub-problem's goal
    finished: bool  # the last sub-problem converged
    cost: float  # its cost
    at_goal: bool = False  # ends at the goal solve's pose or one no worse
    method: str = "chain"


def clear_segment(problem: Problem, g0, g1, samples: int = 16) -> bool:
    """Is every pose of the linear segment ``g0 -> g1`` certified clear? (The verdict of
    :func:`check_path` on it.)"""
    if not problem.obstacles:
        return True
    return _check_segment(problem, np.asarray(g0, dtype=float), np.asarray(g1, dtype=float),
                          samples, verdict_only=True)[3]


def _chain(problem: Problem, start, end, final: Objective, *, steps, samples, max_refinements,
           interpolation) -> _Chain:
    """March from ``start`` towards the pose ``end`` through sub-problems; the last one has
    the objective ``final``. Each step is trust-region limited, its sub-solve feasible and its
    segment certified clear; a step that is not is halved (sub-goal and trust radius)."""
    span = float(np.max(problem.upper - problem.lower))
    trust = max(0.05 * span, 1.5 * float(np.max(np.abs(end - start))) / steps)
    final_problem = problem.with_objective(final)

    def sub_solve(s: float, warm: np.ndarray, radius: float) -> SolveResult:
        if s >= 1.0:
            sub = final_problem
        else:
            ref = start + s * (end - start) if interpolation == "scaling" else None
            sub = problem.with_objective(_interpolated(final_problem, start, s, ref))
        # trust region: the next waypoint stays within `radius` of this one, so that the
        # chain cannot jump to the far side of an obstacle between two waypoints
        lo = np.maximum(problem.lower, warm - radius)
        hi = np.minimum(problem.upper, warm + radius)
        sub = dataclasses.replace(sub, constraints=dataclasses.replace(
            sub.constraints, gamma_min=tuple(lo), gamma_max=tuple(hi)))
        if s < 1.0 and sub.settings.max_iterations > SUBGOAL_ITERATIONS:
            # a sub-goal's pose is a waypoint, not an answer: a short solve that ends
            # feasible will do (its segment is certified next); else the full solve
            res = solve(dataclasses.replace(sub, settings=dataclasses.replace(
                sub.settings, max_iterations=SUBGOAL_ITERATIONS)), method="gradient",
                starts=1, x0=warm)
            if res.feasible:
                return res
        return solve(sub, method="gradient", starts=1, x0=warm)

    goals, g_list, w_list = [0.0], [np.asarray(start, dtype=float)], [None]
    s_cur, g_cur = 0.0, g_list[0]
    budget = 6 * steps + 4 * max_refinements
    finished, all_clear, res = False, True, None
    while budget > 0 and not finished:
        s_next = min(1.0, (np.floor(s_cur * steps + 1e-9) + 1) / steps)
        radius = trust
        ok = False
        for _ in range(max_refinements + 1):
            budget -= 1
            res = sub_solve(s_next, g_cur, radius)
            # a waypoint honours every constraint (the certificate checks only the obstacles,
            # and exactly, not the curvature bound or the solver's clearance margin)
            if res.feasible and clear_segment(problem, g_cur, res.gamma, samples):
                ok = True
                break
            s_next, radius = 0.5 * (s_cur + s_next), radius / 2  # split the step
        all_clear &= ok
        moved = float(np.max(np.abs(res.gamma - g_cur)))
        goals.append(s_next)
        g_list.append(res.gamma)
        w_list.append(res)
        s_cur, g_cur = s_next, res.gamma
        if not ok:
            break
        # at s = 1 keep stepping (inside the trust region) until the final problem converges
        finished = s_next >= 1.0 and moved < 1e-6 * max(1.0, span)
    if finished and len(g_list) > 2:
        goals.pop(), g_list.pop(), w_list.pop()  # the converged repeat adds nothing
    reached = bool(finished and res is not None and res.reached)
    return _Chain(gamma=np.stack(g_list), subgoals=np.array(goals), results=tuple(w_list),
                  clear=bool(all_clear), reached=reached, finished=bool(finished),
                  cost=float(res.cost) if res is not None else float("inf"))


__all__ = ["PathCheck", "QuasiStaticPath", "check_path", "obstacle_aware_path", "pose_clearance",
           "scaling_path", "segment_speed"]
