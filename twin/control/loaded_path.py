"""Quasi-static paths under load (docs/physics.md Sec. 8, paper Sec. III-A): every waypoint is
the load-aware answer (:func:`twin.control.loaded.solve_loaded`) of a sub-goal on the way from
the loaded rest pose to the goal, warm-started from the waypoint before it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from twin.control.constraints import FEASIBILITY_TOLERANCE
from twin.control.loaded import LoadedProblem, LoadedResult, as_loaded, solve_loaded
from twin.control.problem import Problem
from twin.spec.loads import Loads
from twin.spec.scenario import (
    ConfigurationTerm,
    EndpointTerm,
    Objective,
    PathSettings,
    Scenario,
)


@dataclass(frozen=True, eq=False)
class LoadedPath:
    """Waypoints solved under load; ``played`` is the twin run when one was asked for."""

    s: np.ndarray  # (K+1,)
    gamma: np.ndarray  # (K+1, n)
    results: tuple[LoadedResult | None, ...]  # per waypoint (None for the start)
    tips: np.ndarray  # (K+1, 3) loaded statics tips
    goal: LoadedResult
    clear: bool  # every waypoint's loaded pose clears the obstacles (certified per pose)
    method: str = "loaded chain"
    #: the clearance is certified at the waypoints only, not along the segments between them
    certified_segments = False
    #: the last waypoint is the goal solve itself
    at_goal = True

    def to_dict(self) -> dict:
        return {"s": self.s.tolist(), "gamma": self.gamma.tolist(), "tips": self.tips.tolist(),
                "clear": self.clear, "method": self.method,
                "goal": self.goal.to_dict()}


def _sub_objective(prob: Problem, start_targets: list, s: float) -> Objective:
    terms = []
    for term, t, st in zip(prob.objective.terms, prob.plan.terms, start_targets, strict=True):
        if t.kind == "direction":
            terms.append(term)
            continue
        pts = (1 - s) * st + s * t.target
        if isinstance(term, EndpointTerm):
            terms.append(dataclasses.replace(term, target=tuple(pts[0])))
        elif isinstance(term, ConfigurationTerm):
            terms.append(dataclasses.replace(term, points=tuple(map(tuple, pts))))
    return Objective(terms=tuple(terms))


def loaded_path(
    target: Scenario | Problem | LoadedProblem,
    *,
    loads: Loads | None = None,
    steps: int = PathSettings.steps,
    goal: LoadedResult | None = None,
    gamma_start=None,
) -> LoadedPath:
    """A quasi-static path under load: sub-goals move every position target on the straight
    line from where the loaded start pose has it to the goal; each waypoint ``s = k / steps`` is
    solved under the full load (:func:`solve_loaded`, no continuation) warm-started from the
    previous one, the last one is the goal itself (``goal``, default :func:`solve_loaded`).
    (:func:`twin.loop.validate` plays the waypoints in the twin.)"""
    lp = as_loaded(target, loads)
    prob = lp.problem
    goal = goal if goal is not None else solve_loaded(lp)
    start = np.clip(np.zeros(prob.n) if gamma_start is None else
                    np.asarray(gamma_start, dtype=float), prob.lower, prob.upper)
    st0 = lp.statics(start, 1.0)
    kin = lp._kinematics(start, st0, None)
    start_targets = [kin.r[0, t.index] for t in prob.plan.terms]
    G, R, tips = [start], [None], [st0.r[-1].copy()]
    x = start
    for k in range(1, steps):
        s = k / steps
        sub = LoadedProblem(prob.with_objective(_sub_objective(prob, start_targets, s)),
                            lp.loads, min_steps=lp.n_steps)
        sub.warm_starts = dict(lp.warm_starts)
        # warm start: the previous waypoint moved a share of the way towards the goal
        x0 = x + (goal.gamma - x) / (steps - k + 1)
        r = solve_loaded(sub, x0=x0, continuation=False)
        lp.warm_starts[1.0] = sub.warm_starts.get(1.0, lp.warm_starts.get(1.0))
        x = r.gamma
        G.append(x)
        R.append(r)
        tips.append(r.endpoint)
    G.append(goal.gamma)
    R.append(goal)
    tips.append(goal.endpoint)
    clear = all(r is None or r.constraints.get("clearance", 0.0) >= -FEASIBILITY_TOLERANCE
                for r in R)
    G = np.array(G)
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(G, axis=0), axis=1))])
    s_arr = d / d[-1] if d[-1] > 0 else np.linspace(0.0, 1.0, len(d))
    return LoadedPath(s=s_arr, gamma=G, results=tuple(R), tips=np.array(tips), goal=goal,
                      clear=bool(clear))


__all__ = ["LoadedPath", "loaded_path"]
