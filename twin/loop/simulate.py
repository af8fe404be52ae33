"""Check one activation on the MuJoCo twin: :func:`simulate` (``twin simulate`` as a library call).

Without an activation the scenario's inverse problem is solved first
(:func:`twin.control.solve`). The twin is built from the scenario's arm, ``[loads]``, ``[twin]``
and obstacles, settled at the activation, and compared with the intrinsic shape (``tip_model``)
and, when the arm touches no obstacle, with the loaded Kirchhoff rod (``tip_statics``,
:func:`twin.model.rod.equilibrium`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.control.solver import SolveResult, solve
from twin.errors import LoopError
from twin.loop.dynamic import Stability
from twin.loop.recording import RecordOptions, open_logger
from twin.loop.rest_checks import (
    Penetration,
    PenetrationWatch,
    rest_stability,
    unstable_rest_cause,
)
from twin.loop.verdicts import SIMULATE_VERDICTS, Verdict, message
from twin.model.activation import check_bounds
from twin.model.kinematics import intrinsic_shape
from twin.model.rod import equilibrium, gravity_number
from twin.model.statics import StaticsError
from twin.sim import (
    SettleResult,
    Twin,
    TwinUnstable,
    params_from_scenario,
    save_mjcf,
    settle,
    settle_options_from_scenario,
)
from twin.sim.build import drag_note
from twin.sim.defect import DefectCorrection, corrected_reset, statics_steps
from twin.spec.scenario import EndpointTerm, Scenario, load_scenario


def solver_metadata(sc: Scenario, sol=None, gamma=None) -> dict:
    """The recording's ``twin.solver`` record: solver settings and seed, and the solve's answer
    (no wall-clock times: recordings of the same run are byte-identical)."""
    out = {**dataclasses.asdict(sc.solver), "source": "solved" if sol is not None else "given"}
    if sol is not None:
        out.update(gamma=np.asarray(sol.gamma), cost=sol.cost, feasible=sol.feasible,
                   reached=sol.reached, message=sol.message, nfev=sol.nfev)
    elif gamma is not None:
        out["gamma"] = np.asarray(gamma)
    return out


def endpoint_target(sc: Scenario) -> np.ndarray | None:
    """The target of the objective's first term when it is an endpoint (drawn in recordings)."""
    term = sc.objective.terms[0] if sc.objective.terms else None
    return np.asarray(term.target, dtype=float) if isinstance(term, EndpointTerm) else None


def check_gamma(sc: Scenario, gamma) -> np.ndarray:
    """``gamma`` as ``(n_gamma,)`` for the scenario's arm, or a :class:`~twin.errors.LoopError`
    naming the sector count, or :class:`~twin.model.activation.ActivationOutOfBounds` outside
    the scenario's activation bounds (the twin's ``ctrlrange``: refused, never clamped)."""
    g = np.asarray(gamma, dtype=float)
    arm = sc.arm
    if g.shape != (arm.n_gamma,):
        raise LoopError(
            f"gamma: got {g.size} values, arm {arm.name!r} has {arm.n_gamma} sectors "
            f"({' + '.join(str(r.sectors.count) for r in arm.rings)}, rings innermost first)")
    return check_bounds(g, sc.constraints.gamma_min, sc.constraints.gamma_max,
                        source="the scenario's [constraints] gamma_min, gamma_max")


@dataclass(frozen=True, eq=False)
class SimulateResult:
    """What :func:`simulate` found (the ``twin simulate --json`` object is :meth:`to_dict`)."""

    scenario: Scenario
    gamma: np.ndarray  # (n,)
    solve: SolveResult | None  # the inverse solve, when the activation was not given
    segments: int
    gravity_number: float
    representation: str
    timestep: float
    tip_model: np.ndarray  # (3,) intrinsic tip
    settle: SettleResult | None  # None when the twin went unstable
    error: str | None = None  # the instability, when there was one
    tip_statics: np.ndarray | None = None  # loaded Kirchhoff rod (no contact)
    statics_error: str | None = None
    statics_stable: bool | None = None  # the statics' stability verdict (Jacobi test)
    statics_note: str = ""  # e.g. it left an unstable branch for the stable neighbour
    recording: str | None = None
    mjcf: str | None = None
    wall_s: float = 0.0
    stability: Stability | None = None  # of the settled rest (under loads)
    penetration: Penetration | None = None  # the arm inside / through an obstacle
    verdict: str = "settled"  # one of SIMULATE_VERDICTS
    verdict_cause: str = ""  # the verdict in words, one line (empty when settled)
    host_options: tuple = ()  # twin.sim.host.HostOption: the host's options the twin changed
    drag_note: str = ""  # the twin's viscous drag is not slender-body theory's (build.drag_note)
    correction: DefectCorrection | None = None  # [twin] defect_correction (twin.sim.defect)

    @property
    def settled(self) -> bool:
        """The twin came to rest (the settle's own test; :attr:`verdict` says whether that
        rest is one: not inside an obstacle, not unstable)."""
        return self.settle is not None and self.settle.settled

    @property
    def ok(self) -> bool:
        """The verdict is ``settled``: at rest, clear of the obstacles, stable."""
        return self.verdict == "settled"

    @property
    def target(self) -> np.ndarray | None:
        return endpoint_target(self.scenario)

    def to_dict(self) -> dict:
        sc, L = self.scenario, self.scenario.arm.length
        d: dict = {"scenario": sc.name, "arm": sc.arm.name,
                   "source": "solved" if self.solve is not None else "given"}
        if self.solve is not None:
            s = self.solve
            d["solve"] = {"cost": s.cost, "feasible": s.feasible, "reached": s.reached,
                          "time_s": s.time_s, "message": s.message}
        if self.mjcf is not None:
            d["mjcf"] = self.mjcf
        d.update(gamma=self.gamma, segments=self.segments, gravity_number=self.gravity_number,
                 representation=self.representation, timestep=self.timestep,
                 tip_model=self.tip_model)
        if self.recording is not None:
            d["recording"] = self.recording
        res = self.settle
        d.update(verdict=self.verdict, verdict_cause=self.verdict_cause)
        if self.host_options:
            d["host_options"] = [o._asdict() for o in self.host_options]
        if self.drag_note:
            d["drag_note"] = self.drag_note
        d["defect_correction"] = self._correction_dict()
        if res is None:
            d.update(settled=False, error=self.error, tip_twin=None, tip_statics=None,
                     time_s=self.wall_s, wall_s=self.wall_s)
            return d
        if self.stability is not None:
            d["stability"] = self.stability.to_dict()
        if self.penetration is not None:
            d["penetration"] = self.penetration.to_dict()
        if res.host_moving:
            d["host_moving"] = list(res.host_moving)
        d.update(tip_twin=res.tip, contacts=res.contacts.as_dict(), settled=res.settled,
                 steps=res.steps, warm_iterations=res.warm_iterations, time_s=self.wall_s,
                 sim_time=res.sim_time,
                 wall_s=self.wall_s, diagnosis=res.diagnosis, cause=res.cause,
                 mujoco_warnings=list(res.warnings),
                 statics_stable=self.statics_stable, statics_note=self.statics_note,
                 sag_over_L=float(np.linalg.norm(res.tip - self.tip_model)) / L,
                 tip_statics=self.tip_statics)
        if self.statics_error is not None:
            d["statics_error"] = self.statics_error
        if self.tip_statics is not None:
            gap = float(np.linalg.norm(res.tip - self.tip_statics)) / L
            d["twin_vs_statics_over_L"] = gap
            d["twin_vs_statics_within_tolerance"] = bool(gap <= sc.twin.tolerance)
        if self.target is not None:
            err = float(np.linalg.norm(res.tip - self.target)) / L
            d.update(target=self.target, target_error_model_over_L=float(
                np.linalg.norm(self.tip_model - self.target)) / L, target_error_twin_over_L=err,
                reached_under_load=bool(err <= sc.twin.tolerance))
        return d

    def _correction_dict(self) -> dict | None:
        """The ``defect_correction`` object: its steps, residual (over ``L``) and the
        *uncorrected* chain's tip vs the statics it was built from (over ``L``), the
        independent measure of the twin's discretisation (docs/twin.md, "Heavy arms")."""
        c = self.correction
        if c is None:
            return None
        L = self.scenario.arm.length
        tip = c.target.nodes[-1]
        return {"steps": c.iterations, "residual_over_L": c.residual,
                "statics_steps": c.n_steps, "size_rad": c.size,
                "uncorrected_twin_vs_statics_over_L":
                    float(np.linalg.norm(c.uncorrected_nodes[-1] - tip)) / L}


_SUMMARY_KEYS = ("tip_model", "tip_twin", "tip_statics", "settled", "steps", "sag_over_L",
                 "target_error_twin_over_L", "reached_under_load", "verdict")



#: Settle steps between two progress calls.
PROGRESS_EVERY = 100


def _on_step(logger, progress, max_steps: int):
    """The settle's per-step callback: the recorder's, plus progress every few steps."""
    if progress is None:
        return logger.on_step if logger is not None else None

    def on_step(tw, k):
        if logger is not None:
            logger.on_step(tw, k)
        if k % PROGRESS_EVERY == 0:
            progress(k, max_steps)

    return on_step


def simulate(
    scenario: Scenario | str | Path,
    gamma=None,
    *,
    segments: int | None = None,
    max_steps: int | None = None,
    statics: bool = True,
    record: RecordOptions | None = None,
    live=None,
    mjcf: str | Path | None = None,
    progress: Callable[[float, float], None] | None = None,
    warm_start: bool = True,
) -> SimulateResult:
    """Settle the scenario's twin at ``gamma (n,)`` (default: the inverse solve's answer).

    ``segments``, ``max_steps`` override ``[twin]``; ``statics=False`` skips the loaded-statics
    reference; ``record`` writes the run to MCAP; ``mjcf`` saves the twin's model;
    ``live`` (a :class:`~twin.record.live.LiveServer`) streams the run to Foxglove;
    ``progress(step, max_steps)`` is called every :data:`PROGRESS_EVERY` steps;
    ``warm_start`` starts the settle from the chain's static equilibrium
    (:func:`twin.sim.run.settle`; it falls back to the intrinsic shape by itself where that
    does not apply, e.g. with obstacles) and records so, for the replay.
    """
    wall0 = time.perf_counter()
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    arm = sc.arm
    # the twin's parameters first: a bad combination (e.g. defect_correction with free
    # objects) is refused before the solve
    params = params_from_scenario(sc, **({} if segments is None else {"n_segments": segments}))
    sol = None
    if gamma is None:
        sol = solve(sc)
        g = np.asarray(sol.gamma, dtype=float)
    else:
        g = check_gamma(sc, gamma)
    opts = settle_options_from_scenario(sc)
    if max_steps is not None:
        opts["max_steps"] = max_steps
    tip_model = intrinsic_shape(arm, g, np.array([0.0, arm.length])).r[-1]
    twin = Twin(arm, params, g)
    base = dict(scenario=sc, gamma=g, solve=sol, segments=params.n_segments,
                gravity_number=gravity_number(arm, sc.loads),
                representation=twin.representation, timestep=twin.timestep,
                tip_model=tip_model, mjcf=None if mjcf is None else save_mjcf(twin.spec, mjcf),
                host_options=twin.host_options, drag_note=drag_note(arm, params))
    logger = open_logger(record, "simulate", sc.name, twin, endpoint_target(sc), live=live)
    with logger or nullcontext():
        if logger is not None:
            base["recording"] = logger.path
            logger.describe(build_gamma=g, scenario=sc, solver=solver_metadata(sc, sol, g),
                            settle_options=opts)
            logger.expect_warm_start(warm_start and not params.defect_correction)
            logger.log("info", f"simulate {sc.name} ({arm.name}), N = {params.n_segments}, "
                       f"gravity number {base['gravity_number']:.6g}")
            if base["drag_note"]:
                logger.log("warning", base["drag_note"])
        ref = corr = None
        if params.defect_correction:
            ref, corr = _correct(twin, g)
            base["correction"] = corr
            if logger is not None:
                logger.expect_defect_correction()
                logger.log("info", f"defect correction: {corr.iterations} steps, residual "
                           f"{corr.residual:.3g} L")
        watch = PenetrationWatch(twin, _on_step(logger, progress, opts["max_steps"]))
        try:
            # corrected: the settle starts from the corrected rest's equilibrium (no reset)
            res = settle(twin, g, on_step=watch, warm_start=warm_start,
                         reset=corr is None, **opts)
        except TwinUnstable as e:
            if logger is not None:
                logger.fail(str(e))
            return SimulateResult(settle=None, error=str(e),
                                  wall_s=time.perf_counter() - wall0, verdict=Verdict.UNSTABLE,
                                  verdict_cause=message(Verdict.UNSTABLE, error=e), **base)
        if logger is not None:
            logger.settle_results([res])
        pen = watch.verdict() if res.settled else None
        stability = rest_stability(twin, sc.loads) if res.settled and pen is None else None
        tip_statics = statics_error = stable = None
        note = ""
        if res.contacts.count == 0 and statics:
            try:
                # corrected: the statics the correction was built from (the same rod)
                ref = ref if ref is not None else equilibrium(arm, g, sc.loads)
            except StaticsError as e:  # e.g. beyond a buckling load: report, do not fail
                statics_error = str(e)
                if logger is not None:
                    logger.log("warning", f"loaded statics not available: {e}")
            else:
                tip_statics = ref.r[-1]
                stable, note = ref.stable, ref.note
                if logger is not None:
                    logger.statics(ref.r)
                    if note:
                        logger.log("warning", f"loaded statics: {note}")
        verdict, why = _verdict(res, pen, stability, ref, arm)
        if logger is not None and why:
            logger.log("warning", why)
        out = SimulateResult(settle=res, tip_statics=tip_statics, statics_error=statics_error,
                             statics_stable=stable, statics_note=note,
                             wall_s=time.perf_counter() - wall0, stability=stability,
                             penetration=pen, verdict=verdict, verdict_cause=why, **base)
        if logger is not None:
            data = out.to_dict()
            logger.summary("twin.result", {k: data[k] for k in _SUMMARY_KEYS if k in data})
    return out


def _correct(twin: Twin, g: np.ndarray):
    """``(statics, correction)``: the loaded statics of ``twin`` at ``g`` on the correction's
    grid and the defect correction from it (:mod:`twin.sim.defect`), written into ``twin`` (at
    rest on its loaded equilibrium). The same computation :func:`twin.record.replay.replay`
    repeats at a corrected reset (:func:`twin.sim.defect.corrected_reset`), so the replay is
    bitwise."""
    try:
        ref = equilibrium(twin.arm, g, twin.params.loads,
                          n_steps=statics_steps(twin.n_segments))
    except StaticsError as e:
        raise LoopError(f"[twin] defect_correction: the loaded statics are not available: "
                        f"{e}") from None
    try:
        return ref, corrected_reset(twin, g, ref)
    except ValueError as e:
        raise LoopError(f"[twin] defect_correction: {e}") from None


def _verdict(res: SettleResult, pen: Penetration | None, stability: Stability | None, ref,
             arm) -> tuple[str, str]:
    """``(verdict, cause)`` of a settle (:data:`SIMULATE_VERDICTS`); ``ref`` the loaded
    statics' equilibrium (``None``: not computed), which names the stable neighbour of an
    unstable rest."""
    V = Verdict
    if not res.settled:
        return V.NOT_SETTLED, message(V.NOT_SETTLED, "at" if res.diagnosis else "",
                                      diagnosis=res.diagnosis)
    if pen is not None:
        return V.PENETRATED, message(V.PENETRATED, detail=pen.describe(arm.outer_radius,
                                                                         arm.length))
    if stability is not None and not stability.stable:
        neighbour = "the loaded statics found no stable neighbour"
        if ref is not None and ref.stable:
            gap = float(np.linalg.norm(ref.r[-1] - res.tip)) / arm.length
            neighbour = (f"its stable neighbour (loaded statics): tip "
                         f"{np.array2string(np.asarray(ref.r[-1]), precision=4)}, {gap:.3g} L "
                         "from the twin's rest")
        return V.UNSTABLE_EQUILIBRIUM, unstable_rest_cause(stability, "", neighbour)
    return V.SETTLED, ""


__all__ = ["SIMULATE_VERDICTS", "SimulateResult", "check_gamma", "endpoint_target", "simulate",
           "solver_metadata"]
