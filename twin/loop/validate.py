"""Is the planned goal met on the twin? :func:`validate` (``twin validate`` as a library call).

Solves the scenario (:func:`twin.control.solve`; with ``under_loads`` also on the loaded statics,
:func:`twin.control.solve_loaded`), builds the quasi-static path from rest to the answer (the
obstacle-aware chain, or the loaded chain) and plays every waypoint in the MuJoCo twin under the
scenario's loads and obstacles (:func:`twin.sim.play_path`: one continuous simulation). Reports,
per waypoint, the tip of the intrinsic model and of the twin, their deviation (a fraction of
``L``) and the obstacle contacts; the goal is met when the last waypoint settles with every
position term of the objective within ``[twin] tolerance`` (a fraction of ``L``) of its target
(:func:`twin.control.objectives.term_errors` on the twin's pose: the one goal-error measure
every verdict uses, docs/physics.md Sec. 6).

When it is not met, the verdict names the first cause that applies (:data:`VERDICTS`): the twin
went unstable or did not settle; a waypoint settled inside an obstacle or passed through one
(``penetrated``, :mod:`twin.loop.rest_checks`: the spec's signed distance of every settled
pose); the path stops short of the goal; the goal is out of reach of
the plan's own model (the solve's error over the tolerance); the twin is held off by contact;
the loads move it off the plan (only when there is a load); or, with none of these, the twin
disagrees with the model (its discretisation). A goal met under a load is checked for the
stability of the twin's rest (:func:`twin.loop.dynamic.equilibrium_stability`): on an unstable
equilibrium (a perfectly straight column past buckling) the verdict is
``unstable_equilibrium``, never a success.

With ``duration`` the path is also played in physical time (:mod:`twin.loop.dynamic`) and
``max_speed`` searches the shortest duration within the tolerance.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from twin.control.loaded import solve_loaded
from twin.control.loaded_path import loaded_path
from twin.control.objectives import goal_error, plan_error, term_errors
from twin.control.path import obstacle_aware_path
from twin.control.problem import Problem
from twin.control.solver import solve
from twin.errors import SpecError
from twin.loop.dynamic import (
    MaxSpeed,
    Stability,
    TimedPlay,
    max_speed,
    play_timed,
)
from twin.loop.recording import RecordOptions, open_logger
from twin.loop.rest_checks import (
    Penetration,
    PenetrationWatch,
    rest_stability,
    unstable_rest_cause,
)
from twin.loop.simulate import endpoint_target, solver_metadata
from twin.loop.timed_record import record_timed_play
from twin.loop.trajectory import first_mode
from twin.loop.verdicts import VERDICTS, Verdict, message
from twin.model.kinematics import intrinsic_shape
from twin.sim import (
    ContactSummary,
    Twin,
    TwinUnstable,
    params_from_scenario,
    play_path,
    settle_options_from_scenario,
)
from twin.sim.objects import object_outcomes
from twin.spec.scenario import Scenario, load_scenario

Progress = Callable[[str], None]



@dataclass(frozen=True)
class Waypoint:
    """One waypoint of the played path."""

    s: float
    gamma: np.ndarray  # (n,)
    tip_model: np.ndarray  # (3,) intrinsic tip
    tip_twin: np.ndarray  # (3,) settled twin tip
    deviation: float  # |tip_twin - tip_model| / L
    contacts: ContactSummary
    settled: bool
    steps: int
    penetration: Penetration | None = None  # the settled arm inside / through an obstacle

    def to_dict(self) -> dict:
        d = {"s": self.s, "gamma": self.gamma, "tip_model": self.tip_model,
             "tip_twin": self.tip_twin, "deviation": self.deviation,
             "contacts": self.contacts.as_dict(), "settled": self.settled,
             "steps": self.steps}
        if self.penetration is not None:
            d["penetration"] = self.penetration.to_dict()
        return d


@dataclass(frozen=True, eq=False)
class ValidateResult:
    """What :func:`validate` found (the ``twin validate --json`` object is :meth:`to_dict`)."""

    scenario: Scenario
    goal: object  # the goal solve: SolveResult, or LoadedResult with under_loads
    path_method: str
    path_clear: bool
    segments: int
    waypoints: tuple[Waypoint, ...]  # empty when the twin went unstable
    goal_met: bool
    tip_error: float | None  # the worst position term's error / L at the last waypoint
    terms: tuple[dict, ...]  # each term's error at the last waypoint
    settled: bool
    sim_time: float  # simulated time of the whole path (the arm's time unit)
    error: str | None = None  # the instability, when there was one
    n_waypoints: int = 0
    recording: str | None = None
    wall_s: float = 0.0
    verdict: str = Verdict.MET  # a Verdict (its string in the JSON)
    cause: str = ""  # the verdict in words, one line
    model_error: float | None = None  # the plan's own goal error at the last waypoint / L
    path_at_goal: bool = True
    path_certified: bool = True  # clearance certified along the segments, not only at waypoints
    objects: tuple = ()  # twin.sim.objects.ObjectOutcome of each free object ([[objects]])
    stability: Stability | None = None  # of the last waypoint's settled state
    dynamic: TimedPlay | None = None  # the path played in `duration` (twin.loop.dynamic)
    max_speed: MaxSpeed | None = None  # the shortest duration within the tolerance
    host_options: tuple = ()  # twin.sim.host.HostOption: the host's options the twin changed

    @property
    def dynamic_ok(self) -> bool:
        """Whether the timed play and the max-speed search (when asked) passed their checks."""
        return ((self.dynamic is None or self.dynamic.ok)
                and (self.max_speed is None or self.max_speed.found))

    @property
    def objects_met(self) -> bool | None:
        """Every free object with a target ended within its tolerance (``None``: none has
        one)."""
        checked = [o.reached for o in self.objects if o.reached is not None]
        return all(checked) if checked else None

    @property
    def tolerance(self) -> float:
        return float(self.scenario.twin.tolerance)

    def to_dict(self) -> dict:
        g = self.goal
        d: dict = {
            "scenario": self.scenario.name, "arm": self.scenario.arm.name,
            "tolerance": self.tolerance, "segments": self.segments,
            "goal_solve": {"gamma": g.gamma, "cost": g.cost, "feasible": g.feasible,
                           "reached": g.reached, "message": g.message},
            "path": {"method": self.path_method, "clear": self.path_clear,
                     "waypoints": self.n_waypoints, "at_goal": self.path_at_goal,
                     "certified_segments": self.path_certified},
            "verdict": self.verdict, "cause": self.cause, "model_error": self.model_error}
        if self.host_options:
            d["host_options"] = [o._asdict() for o in self.host_options]
        if self.recording is not None:
            d["recording"] = self.recording
        if self.error is not None:
            d.update(goal_met=False, tip_error=None, error=self.error, waypoints=[],
                     time_s=self.wall_s, sim_time=self.sim_time, wall_s=self.wall_s)
            return d
        d.update(waypoints=[w.to_dict() for w in self.waypoints], goal_met=self.goal_met,
                 tip_error=self.tip_error, terms=list(self.terms), settled=self.settled,
                 time_s=self.wall_s, sim_time=self.sim_time, wall_s=self.wall_s)
        if self.stability is not None:
            d["stability"] = self.stability.to_dict()
        if self.dynamic is not None:
            d["dynamic"] = self.dynamic.to_dict()
        if self.max_speed is not None:
            d["max_speed"] = self.max_speed.to_dict()
        if self.objects:
            d.update(objects=[o.as_dict() for o in self.objects], objects_met=self.objects_met)
        return d


def plan_path(sc: Scenario, steps: int, under_loads: bool, progress: Progress):
    """The goal and the path to it: ``(problem, goal, path)``: what :func:`validate` plays,
    and the path a trajectory is planned along (:func:`twin.loop.tracking.plan_trajectory`)."""
    progress(f"solving {sc.name} ({sc.solver.starts} starts)")
    problem = Problem.from_scenario(sc)
    goal = solve(problem)
    progress(f"goal: {goal.message}; building the path ({steps} sub-problems)")
    if under_loads:
        goal = solve_loaded(sc, intrinsic=goal)
        path = loaded_path(sc, steps=steps, goal=goal)
    else:
        path = obstacle_aware_path(problem, steps=steps, goal=goal,
                                   samples=sc.path_settings.samples,
                                   max_refinements=sc.path_settings.max_refinements)
    progress(f"path: {len(path.s)} waypoints ({path.method})")
    return problem, goal, path


class Judgement(NamedTuple):
    """:func:`judge`'s result: the verdict and its cause in words (one line)."""

    verdict: Verdict
    cause: str


def judge(*, settled: bool, twin_error: float | None, tolerance: float, path_at_goal: bool,
          model_error: float | None, contacts: int, loaded: bool,
          diagnosis: str = "", planned_under_load: bool = False,
          penetrated: str = "") -> Judgement:
    """``(verdict, cause)`` of a played path: the first cause in :data:`VERDICTS` that applies
    (module docstring). Errors are fractions of ``L``; ``penetrated`` describes a waypoint
    that settled inside or through an obstacle (:mod:`twin.loop.rest_checks`)."""
    def e(x):
        return "n/a" if x is None else f"{x:.4g} L"

    V = Verdict
    values = dict(twin_error=e(twin_error), tolerance=tolerance, model_error=e(model_error))
    if not settled:
        return Judgement(V.NOT_SETTLED, message(V.NOT_SETTLED, "at" if diagnosis else "",
                                                diagnosis=diagnosis))
    if penetrated:
        return Judgement(V.PENETRATED, message(V.PENETRATED, detail=penetrated))
    if twin_error is None or twin_error <= tolerance:
        return Judgement(V.MET, message(V.MET, where=" under load" if loaded else "", **values))
    if not path_at_goal:
        verdict = V.STOPS_SHORT
    elif model_error is not None and model_error > tolerance:
        verdict = V.UNREACHABLE
    elif contacts:
        verdict = V.BLOCKED_BY_CONTACT
    elif loaded:
        verdict = V.MISSED_UNDER_LOAD
    else:
        verdict = V.TWIN_DISAGREES
    variant = "planned" if verdict == V.MISSED_UNDER_LOAD and planned_under_load else ""
    return Judgement(verdict, message(verdict, variant, contacts=contacts, **values))


def validate(
    scenario: Scenario | str | Path,
    *,
    steps: int | None = None,
    segments: int | None = None,
    under_loads: bool = False,
    record: RecordOptions | None = None,
    live=None,
    progress: Progress | None = None,
    duration: float | None = None,
    max_speed: bool = False,
    feedforward: bool = False,
) -> ValidateResult:
    """Plan the scenario, play the path in the twin, and judge the goal (module docstring).

    ``steps`` (path intervals) and ``segments`` override ``[path]`` and ``[twin]``;
    ``under_loads`` plans on the loaded statics; ``record`` writes the run to MCAP; ``progress``
    receives one line per stage and per waypoint. ``duration`` also plays the path in that
    much simulated time with physical damping and reports the dynamic deviation from the
    quasi-static waypoints (:func:`twin.loop.dynamic.play_timed`); ``max_speed`` searches the
    shortest such duration within ``[twin] tolerance`` (:func:`twin.loop.dynamic.max_speed`);
    both need the arm's ``retardation_time`` (SpecError before any work otherwise).
    ``feedforward`` plays (and searches) the feedforward trajectory instead of the quasi-static
    one: planned on the first mode, the mode fitted on the twin, the command then learned on
    the twin (:mod:`twin.loop.trajectory`, docs/physics.md Sec. 11.1-11.2).
    ``live`` (a :class:`~twin.record.live.LiveServer`) streams the run to Foxglove.
    """
    wall0 = time.perf_counter()
    say = progress or (lambda text: None)
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    arm, L = sc.arm, sc.arm.length
    check_dynamic(sc, duration, max_speed)
    steps = sc.path_settings.steps if steps is None else steps
    params = params_from_scenario(sc, **({} if segments is None else {"n_segments": segments}))
    opts = settle_options_from_scenario(sc)
    problem, goal, path = plan_path(sc, steps, under_loads, say)
    S, G = np.asarray(path.s, dtype=float), np.asarray(path.gamma, dtype=float)
    model_error = plan_error(problem, goal)
    base = dict(scenario=sc, goal=goal, path_method=path.method, path_clear=bool(path.clear),
                segments=params.n_segments, n_waypoints=len(S), model_error=model_error,
                path_at_goal=bool(path.at_goal), path_certified=bool(path.certified_segments))
    loaded = bool(sc.loads.any)
    twin = Twin(arm, params, G[0])
    base["host_options"] = twin.host_options
    logger = open_logger(record, "validate", sc.name, twin, endpoint_target(sc), live=live)
    count = {"i": -1, "t0": time.perf_counter()}

    def on_step(tw, k):
        if k == 0:
            count["i"] += 1
            i = count["i"]
            spent = time.perf_counter() - count["t0"]
            left = f", ~{spent / i * (len(S) - i):.0f} s left" if i and spent > 2 else ""
            say(f"waypoint {i + 1}/{len(S)} (s = {S[i]:.3f}){left}")
        if logger is not None:
            logger.on_step(tw, k)

    with logger or nullcontext():
        if logger is not None:
            base["recording"] = logger.path
            logger.describe(build_gamma=G[0], scenario=sc, solver=solver_metadata(sc, goal),
                            settle_options=opts)
            logger.expect_path(S)
            logger.expect_warm_start(True)
            logger.log("info", f"validate {sc.name} ({arm.name}): {len(S)} waypoints "
                       f"({path.method}), N = {params.n_segments}")
        watch = PenetrationWatch(twin, on_step)
        try:
            res = play_path(twin, G, on_step=watch, warm_start=True, **opts)
        except TwinUnstable as e:
            if logger is not None:
                logger.fail(str(e))
            return ValidateResult(waypoints=(), goal_met=False, tip_error=None, terms=(),
                                  settled=False, sim_time=twin.time, error=str(e),
                                  wall_s=time.perf_counter() - wall0,
                                  verdict=Verdict.UNSTABLE,
                                  cause=message(Verdict.UNSTABLE, error=e), **base)
        watch.close()
        pens = watch.waypoints if watch.watching else [None] * len(S)
        waypoints = []
        for s, g, w, pen in zip(S, G, res.waypoints, pens, strict=True):
            tip_model = intrinsic_shape(arm, g, np.array([0.0, L])).r[-1]
            waypoints.append(Waypoint(
                s=float(s), gamma=g, tip_model=tip_model, tip_twin=w.tip,
                deviation=float(np.linalg.norm(w.tip - tip_model)) / L, contacts=w.contacts,
                settled=w.settled, steps=w.steps,
                penetration=pen if w.settled else None))
        last = res.waypoints[-1]
        terms = term_errors(problem.plan.terms, problem.pose_kinematics(last.centerline,
                                                                        last.tip_frame), L)
        tip_error = goal_error(terms)
        tol = float(sc.twin.tolerance)
        verdict, cause = judge(settled=res.settled, twin_error=tip_error, tolerance=tol,
                               path_at_goal=path.at_goal, model_error=model_error,
                               contacts=last.contacts.count, loaded=loaded,
                               diagnosis=res.diagnosis, planned_under_load=under_loads,
                               penetrated=_penetrated(waypoints, arm))
        verdict, cause, stability = _refine(verdict, cause, twin, sc, path, res, under_loads,
                                            model_error)
        goal_met = verdict == Verdict.MET
        out = ValidateResult(stability=stability, waypoints=tuple(waypoints), goal_met=goal_met,
                             tip_error=tip_error, terms=tuple(terms), settled=res.settled,
                             sim_time=float(sum(w.sim_time for w in res.waypoints)),
                             wall_s=time.perf_counter() - wall0, verdict=verdict, cause=cause,
                             objects=object_outcomes(twin), **base)
        if (duration is not None or max_speed) and res.settled:
            out = _dynamic(out, params, G, S, res, duration, max_speed, opts, logger, say,
                           feedforward)
        if logger is not None:
            logger.settle_results(res.waypoints)
            logger.log("info" if goal_met else "warning", cause)
            logger.summary("twin.result", {"goal_met": goal_met, "tip_error": tip_error,
                                           "tolerance": tol, "waypoints": len(waypoints),
                                           "verdict": verdict})
    return out


def _penetrated(waypoints, arm) -> str:
    """The first waypoint that settled inside or through an obstacle, in words ("": none)."""
    for i, w in enumerate(waypoints):
        if w.penetration is not None:
            return (f"waypoint {i + 1}/{len(waypoints)} (s = {w.s:.3g}): "
                    + w.penetration.describe(arm.outer_radius, arm.length))
    return ""


def _refine(verdict, cause, twin, sc, path, res, under_loads, model_error):
    """``(verdict, cause, stability)``: a success is only reported on a stable rest (checked
    when met under a load; unloaded, the elastic energy is positive definite); a loaded plan
    missed says why (:func:`_branch_departure`)."""
    stability = rest_stability(twin, sc.loads) if verdict == Verdict.MET else None
    if stability is not None and not stability.stable:
        verdict, cause = _unstable_rest(stability, cause)
    if verdict in (Verdict.MISSED_UNDER_LOAD, Verdict.UNREACHABLE) and under_loads:
        cause += _branch_departure(sc, path, [w.tip for w in res.waypoints],
                                   float(sc.twin.tolerance), model_error)
    return verdict, cause, stability


def _unstable_rest(stab: Stability, goal: str) -> Judgement:
    """The verdict when the twin settled on an unstable equilibrium: whatever the goal error
    says, the arm would not rest there (docs/physics.md Sec. 8.5, 11)."""
    return Judgement(Verdict.UNSTABLE_EQUILIBRIUM, unstable_rest_cause(
        stab, "at the last waypoint", f"not a verdict on the goal ({goal})"))


def _branch_departure(sc: Scenario, path, tips, tol: float, model_error) -> str:
    """Why a loaded plan is missed (issue 14 item 5): whether the loaded solve met the goal
    only on an unstable equilibrium (its optimiser's warm-started statics on one branch, the
    stability-checked equilibrium at its answer, which it is judged on, on another); the first
    waypoint whose settled twin tip is more than ``tol`` (a fraction of ``L``) from the loaded
    statics' tip there; whether the path's start is past buckling."""
    from twin.model.rod import equilibrium

    L = sc.arm.length
    out = ""
    message = getattr(path.goal, "message", "")
    if "UNSTABLE" in message:  # the loaded solve judged its answer on the stable branch
        out += (f"; the loaded solve: {message} (two branches at the same activation, "
                "multistable past buckling)")
    gaps = np.linalg.norm(np.asarray(tips) - np.asarray(path.tips), axis=1) / L
    first = int(np.argmax(gaps > tol)) if np.any(gaps > tol) else None
    start = equilibrium(sc.arm, np.asarray(path.gamma[0]), sc.loads)
    if first is not None:
        out = (f"; the twin leaves the plan's branch at s = {path.s[first]:.3g} (waypoint "
               f"{first + 1}/{len(gaps)}: {gaps[first]:.3g} L from the loaded statics' pose)")
    if start.left_unstable_branch or not start.stable:
        out += ("; the path starts past buckling: the statics leave an unstable equilibrium "
                "at s = 0 for a buckled neighbour, and the twin falls to one of its own")
    return out


def check_dynamic(sc: Scenario, duration, max_speed: bool) -> None:
    """Refuse a timed play up front: a duration that is not a positive number, or an arm
    without a retardation time (docs/physics.md Sec. 11)."""
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise SpecError("--duration", f"got {duration!r}, expected a duration > 0")
    if (duration is not None or max_speed) and sc.arm.retardation_time is None:
        raise SpecError("arm.retardation_time", f"the arm {sc.arm.name!r} has none: playing a "
                        "path in physical time needs the material's Kelvin-Voigt retardation "
                        "time (docs/physics.md Sec. 11)")


def _dynamic(out: ValidateResult, params, G, S, res, duration, want_max: bool, opts, logger,
             say, feedforward: bool = False) -> ValidateResult:
    """The timed play and the max-speed search on the quasi-static waypoints' tips; both go
    into the recording as metadata (``twin.dynamic``, ``twin.max_speed``)."""
    arm, tol = out.scenario.arm, out.tolerance
    tips = np.array([w.tip for w in res.waypoints])
    dyn = ms = None
    ff = first_mode(arm, params, G[-1], opts) if feedforward else False
    # a contact on the way where no waypoint touches anything is a collision
    free = dict(contacts_allowed=any(w.contacts.count > 0 for w in res.waypoints))
    if duration is not None:
        say(f"playing the path in {duration:g} {_unit_of(arm)} with physical damping"
            + (" (feedforward)" if feedforward else ""))
        dyn = play_timed(arm, params, G, S, tips, duration, tolerance=tol, settle_kw=opts,
                         feedforward=ff, **free)
        say(f"dynamic deviation: max {dyn.max_deviation:.3g} L (tolerance {tol:g} L)")
    if want_max:
        ms = max_speed(arm, params, G, S, tips, tolerance=tol, settle_kw=opts, progress=say,
                       feedforward=ff, **free)
        say(ms.cause)
    if logger is not None:
        if dyn is not None:
            logger.summary("twin.dynamic", dyn.to_dict())
            record_timed_play(logger, dyn)
        if ms is not None:
            logger.summary("twin.max_speed", ms.to_dict())
    return dataclasses.replace(out, dynamic=dyn, max_speed=ms)


def _unit_of(arm) -> str:
    return "s" if arm.units.strip().upper() == "SI" else "arm time units"


__all__ = ["VERDICTS", "Judgement", "ValidateResult", "Waypoint", "check_dynamic", "judge",
           "plan_path", "validate"]
