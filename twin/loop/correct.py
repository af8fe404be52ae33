"""The twin in the loop: correct a plan on the residual between the settled twin and the goal.

The twin's discrete rod is not the continuous one the load-aware planner uses
(:mod:`twin.control.loaded`), so its settled pose misses the goal by the discretisation error
(and by whatever else the twin models: contact, ...). :func:`correct_in_twin` iterates the
activations on that residual with a Broyden update seeded by the statics Jacobian until the
twin meets the goal within tolerance or stops improving. Every iteration is a settle of the
twin, recorded by a :class:`~twin.record.run_log.RunLogger` when one is given.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from twin.control.loaded import LoadedProblem, as_loaded
from twin.control.objectives import goal_error, objective_residuals, term_errors
from twin.control.problem import Problem
from twin.sim.run import SettleResult, settle
from twin.spec.loads import Loads
from twin.spec.scenario import Scenario


@dataclass(frozen=True, eq=False)
class CorrectionStep:
    gamma: np.ndarray
    tip: np.ndarray  # settled twin tip
    error: float  # max position-term error / L of the settled twin
    accepted: bool
    settled: bool


@dataclass(frozen=True, eq=False)
class CorrectionResult:
    """The answer of :func:`correct_in_twin`: the best activation found and its twin pose."""

    gamma: np.ndarray
    error: float  # max position-term error / L at gamma (settled twin)
    error_start: float  # the same at the starting activation
    met: bool  # error <= tolerance
    iterations: int  # twin settles after the first
    steps: tuple[CorrectionStep, ...]
    settle: SettleResult  # the twin at gamma
    message: str
    wall_s: float

    def to_dict(self) -> dict:
        return {"gamma": self.gamma.tolist(), "error": self.error,
                "error_start": self.error_start, "met": self.met,
                "iterations": self.iterations, "message": self.message, "wall_s": self.wall_s,
                "steps": [{"gamma": s.gamma.tolist(), "tip": s.tip.tolist(), "error": s.error,
                           "accepted": s.accepted, "settled": s.settled} for s in self.steps]}


def twin_residuals(problem: Problem, centerline: np.ndarray, tip_frame: np.ndarray):
    """Objective residuals ``e`` of a twin pose (as
    :func:`twin.control.objectives.objective_residuals`) and the worst position-term error as a
    fraction of ``L`` (:func:`~twin.control.objectives.term_errors`)."""
    kin = problem.pose_kinematics(centerline, tip_frame)
    e, _ = objective_residuals(problem.plan.terms, kin, jac=False)
    worst = goal_error(term_errors(problem.plan.terms, kin, problem.arm.length))
    return e[0], 0.0 if worst is None else worst


def correct_in_twin(
    target: LoadedProblem | Problem | Scenario,
    twin,
    gamma0,
    *,
    loads: Loads | None = None,
    tolerance: float | None = None,
    max_iterations: int = 8,
    logger=None,
    settle_kw: dict | None = None,
) -> CorrectionResult:
    """Iterate the activations on the residual between the settled twin and the goal.

    Newton-like steps ``B dGamma = -e`` with the Broyden (rank-one) update of ``B``, seeded by
    the loaded-statics Jacobian ``de/dGamma`` at ``gamma0``; each step is a bounded least-squares
    step (activation bounds) and is halved until the candidate satisfies the scenario's
    constraints on its loaded statics pose (curvature, extension, obstacles). Stops when the twin
    meets the goal within ``tolerance`` (fraction of ``L``; default the scenario's ``[twin]
    tolerance`` for a scenario, else ``1e-3``), when two iterations in a row do not improve the
    error, or after ``max_iterations`` settles. Every settle goes through ``logger.on_step``
    (a :class:`~twin.record.run_log.RunLogger`) with a log line per iteration and a
    ``twin.correction`` summary record.
    """
    wall0 = time.perf_counter()
    if tolerance is None:
        tolerance = float(target.twin.tolerance) if isinstance(target, Scenario) else 1e-3
    lp = as_loaded(target, loads)
    prob = lp.problem
    kw = dict(settle_kw or {})
    on_step = logger.on_step if logger is not None else None

    def run(g):
        res = settle(twin, g, on_step=on_step, **kw)
        e, err = twin_residuals(prob, res.centerline, res.tip_frame)
        return res, e, err

    g = np.clip(np.asarray(gamma0, dtype=float), prob.lower, prob.upper)
    res, e, err = run(g)
    steps = [CorrectionStep(g.copy(), res.tip.copy(), err, True, res.settled)]
    if logger is not None:
        logger.log("info", f"correction 0: twin error {err:.4g} L at gamma "
                   f"{np.array2string(g, precision=6, separator=', ')}")
    err0 = err
    best = (g.copy(), res, e, err)
    _, B = lp.residual_jacobian(g)
    B = B.copy()
    misses, it = 0, 0
    span = prob.upper - prob.lower
    while err > tolerance and it < max_iterations and misses < 2:
        it += 1
        gb, _, eb, _ = best
        sol = lsq_linear(B, -eb, bounds=(prob.lower - gb, prob.upper - gb))
        dg = sol.x
        for _ in range(6):  # keep the candidate feasible on its loaded statics pose
            ev = lp.evaluate(gb + dg, 1.0, jac=False)
            if ev.feasible:
                break
            dg = 0.5 * dg
        cand = np.clip(gb + dg, prob.lower, prob.upper)
        if np.max(np.abs(cand - gb)) <= 1e-12 * (1 + float(np.max(span))):
            break
        res, e, err = run(cand)
        s = cand - gb
        B += np.outer(e - eb - B @ s, s) / float(s @ s)  # Broyden ("good") update
        accepted = err < best[3]
        steps.append(CorrectionStep(cand.copy(), res.tip.copy(), err, accepted, res.settled))
        if logger is not None:
            logger.log("info" if accepted else "warning",
                       f"correction {it}: twin error {err:.4g} L "
                       f"({'accepted' if accepted else 'rejected'}) at gamma "
                       f"{np.array2string(cand, precision=6, separator=', ')}")
        if accepted:
            misses = 0 if err < 0.9 * best[3] else misses + 1
            best = (cand.copy(), res, e, err)
        else:
            misses += 1
        err = best[3]
    g, res, _, err = best
    met = bool(err <= tolerance)
    message = (f"twin meets the goal: error {err:.4g} L <= {tolerance:g} L" if met else
               f"twin error {err:.4g} L > tolerance {tolerance:g} L after {it} corrections "
               f"(stopped improving)" if misses >= 2 else
               f"twin error {err:.4g} L > tolerance {tolerance:g} L after {it} corrections")
    out = CorrectionResult(gamma=g.copy(), error=err, error_start=err0, met=met, iterations=it,
                           steps=tuple(steps), settle=res, message=message,
                           wall_s=time.perf_counter() - wall0)
    if logger is not None:
        logger.log("info" if met else "warning", f"correction: {message}")
        logger.summary("twin.correction", {"met": met, "error": err, "error_start": err0,
                                           "iterations": it, "tolerance": tolerance,
                                           "gamma": g.tolist()})
    return out


__all__ = ["CorrectionResult", "CorrectionStep", "correct_in_twin", "twin_residuals"]
