"""The closed loop: the model inside a quasi-static controller of a plant that is not the model
(docs/control.md; ``twin control``).

Method. The controller plans under load (:func:`twin.control.loaded.solve_loaded`, as ``twin
validate --under-loads``), commands the plan, lets the plant settle and measures it
(:mod:`twin.loop.plant`). With the measured residual ``e_m`` of the objective (docs/physics.md
Sec. 6, the residuals of Eq. 8 read off the measured tip and markers) and the model's own
``e(Gamma)`` at the command, the plant is modelled as the model plus an output offset
``b = e_m - e(Gamma_k)`` (constant near the goal: the quasi-static plant's mismatch varies
slowly with ``Gamma``). The next command solves ``e(Gamma) + b = 0`` by bounded Gauss-Newton
steps (``scipy.optimize.lsq_linear`` within the activation bounds) through the loaded
statics' exact sensitivity ``de/dGamma`` (docs/physics.md Sec. 8.6,
:func:`twin.model.statics.statics_sensitivity`): a first step is ``dGamma = -(de/dGamma)^+
e_m``. Near the goal the error contracts by about ``|I - J_plant J_model^+|`` per measurement
(a 3 % gain error: by about 0.03).

Estimation (``estimate``: groups of :data:`ESTIMATE_GROUPS`). An extended Kalman filter over
the arm's parameters (Young's moduli, helix angles, sector gains, the calibrate spec keys of
docs/calibration.md; the payload; the tilt of gravity) with the measured positions (tip and
markers) as its measurement, the prior from the scenario's ``[monte_carlo]`` spreads, and the
measurement noise ``noise``. Its Jacobian ``df/dtheta`` is by forward differences of the loaded
statics (the parameters change the arm's spec, as in :mod:`twin.control.calibrate`). After
each update the controller's model is the estimated arm and loads, so both the offset and the
sensitivity of the next step are the estimated model's.

Safety. Every command is inside the *certified set*: within the activation bounds, the
curvature bound on ``u_hat`` and the extension limits, and (with obstacles) the loaded pose's
certified clearance (:func:`twin.control.loaded.loaded_report`) and the linear move from the
previous command certified clear (:func:`twin.control.path.clear_segment`, the planner's
segment certificate on the intrinsic shapes). A correction that leaves the set is halved
until it is inside (``cut_backs``), or not made at all.

Determinism. The commands depend only on the scenario, the options and the measurements, so a
recorded run's measurements fed to a new :class:`Controller` give the same commands, bit for
bit (``twin replay``, :func:`replay_commands`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import lsq_linear

from twin.control.loaded import LoadedProblem, loaded_report, solve_loaded
from twin.control.objectives import goal_error, objective_residuals, term_errors
from twin.control.path import clear_segment
from twin.control.problem import Kinematics, Problem
from twin.control.solver import solve
from twin.errors import LoopError
from twin.loop.estimation import (
    ESTIMATE_GROUPS,
    ESTIMATORS,
    RLS_FORGETTING,
    Estimated,
    estimate_parameters,
    estimated_system,
    filter_update,
    tilt_axes,
)
from twin.loop.plant import Measurement, Plant, PlantError
from twin.spec.scenario import Scenario

#: Default measurements (``--iterations``).
ITERATIONS = 6
#: Gauss-Newton steps on the offset model per measurement.
INNER_STEPS = 3
#: Halvings of a correction before it is given up (``2^-6``: 1.6 % of the step).
MAX_CUT_BACKS = 6
#: The cause of a run whose plan is not in the certified set starts with this (no command sent).
PLAN_NOT_CERTIFIED = "the planned command is not in the certified set, so nothing was sent: "
#: Relative step of the filter's forward differences (scaled parameters of order one).
FD_STEP = 1e-6
#: The noise the filter assumes when none is given, a fraction of L.
DEFAULT_NOISE = 1e-3
#: The goal counts as met when the measured error is within tolerance by this many standard
#: deviations of the stated noise (the error of a measured distance is about one component of
#: the noise: 3 sigma leaves 0.13 % of noise-made verdicts).
MET_SIGMAS = 3.0


def plan_command(sc: Scenario) -> np.ndarray:
    """The open-loop command: the scenario's goal solved on the loaded statics (from the
    intrinsic solve), as ``twin validate --under-loads`` plans it."""
    prob = Problem.from_scenario(sc)
    return np.asarray(solve_loaded(sc, intrinsic=solve(prob)).gamma, dtype=float)


@dataclass(frozen=True)
class ControlSettings:
    """Options of the loop (``twin control``'s flags)."""

    iterations: int = ITERATIONS  # measurements at most
    tolerance: float | None = None  # fraction of L; default the scenario's [twin] tolerance
    estimate: tuple[str, ...] = ()  # groups of ESTIMATE_GROUPS
    noise: float | None = None  # measurement noise the filter assumes (length); None: 1e-3 L
    markers: tuple[float, ...] = ()  # extra marker Z asked of the plant (recorded, estimated)
    estimator: str = "ekf"  # one of ESTIMATORS: the filter of the estimates

    def __post_init__(self):
        if self.estimator not in ESTIMATORS:
            raise LoopError(f"--estimator: got {self.estimator!r}, expected one of "
                            f"{', '.join(ESTIMATORS)}")
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise LoopError(f"--iterations: got {self.iterations!r}, expected an integer >= 1")
        if self.tolerance is not None and not self.tolerance > 0:
            raise LoopError(f"tolerance: got {self.tolerance!r}, expected > 0")
        if self.noise is not None and not (math.isfinite(self.noise) and self.noise >= 0):
            raise LoopError(f"--noise: got {self.noise!r}, expected a length >= 0")

    def to_dict(self) -> dict:
        return {"iterations": self.iterations, "tolerance": self.tolerance,
                "estimate": list(self.estimate), "noise": self.noise,
                "markers": list(self.markers), "estimator": self.estimator}


@dataclass(frozen=True, eq=False)
class ControlStep:
    """One command and its measurement."""

    gamma: np.ndarray  # the command sent
    measured: Measurement
    error: float  # measured goal error / L
    estimates: dict  # the filter's values after this measurement
    predicted: np.ndarray  # the controller's model tip at gamma, before this measurement
    cut_backs: int  # halvings the correction that made gamma needed (0: none)
    certified: bool  # gamma (and the move to it) inside the certified set
    controller_s: float  # the controller's work after this measurement (s, wall clock)
    controller_cpu_s: float = 0.0  # the same in process CPU time (s): what a busy machine
    #                                does not inflate

    def to_dict(self) -> dict:
        return {"gamma": self.gamma.tolist(), "measured": self.measured.to_dict(),
                "error": self.error, "estimates": dict(self.estimates),
                "predicted": self.predicted.tolist(), "cut_backs": self.cut_backs,
                "certified": self.certified, "controller_s": self.controller_s,
                "controller_cpu_s": self.controller_cpu_s}


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """What :func:`closed_loop` did; :meth:`to_dict` is ``twin control --json``."""

    goal_met: bool
    history: tuple[ControlStep, ...]
    gamma: np.ndarray  # the final command (the last one measured)
    planned: np.ndarray  # the open-loop command
    estimates: dict
    tolerance: float
    length: float
    cause: str
    time_s: float
    settings: ControlSettings = field(default_factory=ControlSettings)
    threshold: float | None = None  # measured error / L at which the goal counts as met
    #: a trajectory play's every control period (twin.loop.tracking.PlayRecord; None: the
    #: quasi-static loop)
    play: object = None

    @property
    def iterations(self) -> int:
        return len(self.history)

    @property
    def open_loop_error(self) -> float | None:
        return self.history[0].error if self.history else None

    @property
    def error(self) -> float | None:
        return self.history[-1].error if self.history else None

    @property
    def verdict(self) -> str:
        return "met" if self.goal_met else "not_met"

    @property
    def controller_s(self) -> np.ndarray:
        return np.array([s.controller_s for s in self.history])

    @property
    def controller_cpu_s(self) -> np.ndarray:
        return np.array([s.controller_cpu_s for s in self.history])

    def to_dict(self) -> dict:
        c, cpu = self.controller_s, self.controller_cpu_s
        return {"goal_met": self.goal_met, "iterations": self.iterations,
                "open_loop_error": self.open_loop_error, "error": self.error,
                "gamma": self.gamma.tolist(), "planned": self.planned.tolist(),
                "history": [s.to_dict() for s in self.history], "estimates": self.estimates,
                "verdict": self.verdict, "cause": self.cause, "tolerance": self.tolerance,
                "met_threshold": self.threshold,
                "controller_ms": {"max": 1e3 * float(c.max()) if c.size else None,
                                  "mean": 1e3 * float(c.mean()) if c.size else None,
                                  "cpu_max": 1e3 * float(cpu.max()) if c.size else None,
                                  "cpu_mean": 1e3 * float(cpu.mean()) if c.size else None},
                "settings": self.settings.to_dict(), "time_s": self.time_s,
                **({} if self.play is None else {"play": self.play.to_dict()})}


class Controller:
    """The controller of the module docstring, one measurement at a time:
    :attr:`command` is the next command; :meth:`update` takes its measurement and returns the
    next command (or ``None`` when the goal is met or the correction was cut back to
    nothing: :attr:`cause` says which)."""

    def __init__(self, sc: Scenario, settings: ControlSettings = ControlSettings(), *,
                 gamma0=None):
        self.sc, self.settings = sc, settings
        self.problem = Problem.from_scenario(sc)
        p = self.problem.plan
        self.L = sc.arm.length
        self.tolerance = (float(sc.twin.tolerance) if settings.tolerance is None
                          else float(settings.tolerance))
        if any(t.kind == "direction" for t in p.terms):
            self._need_orientation = True
        else:
            self._need_orientation = False
        at = sorted({float(z) for t in p.terms if t.kind != "direction" for z in p.Zs[t.index]
                     if abs(z - self.L) > 1e-12 * self.L})
        self.markers = tuple(sorted(set(at) | {float(z) for z in settings.markers}))
        for z in self.markers:
            if not 0.0 <= z <= self.L:
                raise LoopError(f"--markers: Z = {z:g} is outside [0, L = {self.L:g}]")
        self.params = estimate_parameters(sc, settings.estimate)
        self.x = np.zeros(len(self.params))
        self.P = np.diag([p.sd**2 for p in self.params])
        self.sigma = (DEFAULT_NOISE * self.L if settings.noise is None
                      else max(float(settings.noise), 1e-4 * self.L))
        #: the measured error at which the goal counts as met (fraction of L)
        self.threshold = self.tolerance - MET_SIGMAS * (settings.noise or 0.0) / self.L
        if self.threshold <= 0:
            raise LoopError(f"--noise {settings.noise:g}: {MET_SIGMAS:g} standard deviations "
                            f"of it exceed the tolerance {self.tolerance:g} L, so no measurement "
                            "can show that the goal is met")
        self.lp = LoadedProblem(self.problem, sc.loads)
        self.planned = np.asarray(plan_command(sc) if gamma0 is None else gamma0, dtype=float)
        if self.planned.shape != (self.problem.n,):
            raise LoopError(f"gamma0: got shape {self.planned.shape}, expected "
                            f"({self.problem.n},)")
        if gamma0 is not None and not (np.all(np.isfinite(self.planned))
                                       and np.all(self.planned >= self.problem.lower)
                                       and np.all(self.planned <= self.problem.upper)):
            # a given first command outside the declared bounds is a mistake in the input
            # (the planner's never is); any other uncertified plan is a verdict (not_met)
            raise LoopError(f"gamma0: {self.planned.tolist()} is not finite and within the "
                            f"activation bounds [{self.problem.lower.tolist()}, "
                            f"{self.problem.upper.tolist()}]")
        self.command = self.planned.copy()
        self.cut_backs = 0
        self.certified, self.why = self.certify(None, self.command)
        self.cause = ""
        self.goal_met = False

    # -- the model ------------------------------------------------------------------------

    @property
    def values(self) -> np.ndarray:
        """The estimated parameter values (nominal + scale x)."""
        return np.array([p.nominal + p.scale * x for p, x in zip(self.params, self.x,
                                                                 strict=True)])

    @property
    def estimates(self) -> dict:
        return {p.name: float(v) for p, v in zip(self.params, self.values, strict=True)}

    def _loaded(self, values) -> LoadedProblem:
        arm, loads = estimated_system(self.sc, self.params, values)
        problem = dataclasses.replace(self.problem, arm=arm) if arm is not self.sc.arm \
            else self.problem
        return LoadedProblem(problem, loads)

    def positions(self, st) -> np.ndarray:
        """Positions ``(1 + m, 3)`` of an equilibrium where the plant measures (tip, markers;
        cubic Hermite between nodes, as :class:`~twin.loop.plant.StaticsPlant`)."""
        from twin.control.calibrate import _hermite

        Z = np.asarray(self.markers, dtype=float)
        mk = _hermite(st, Z) if Z.size else np.zeros((0, 3))
        return np.vstack([st.r[-1][None], mk])

    def predict(self, lp: LoadedProblem, gamma) -> np.ndarray:
        """Positions ``(1 + m, 3)`` the model ``lp`` predicts for the measurement."""
        return self.positions(lp.statics(gamma))

    def _equilibrium(self, values, gamma, warm):
        """The loaded equilibrium of the arm with parameter ``values`` at ``gamma``, started
        from ``warm`` (a nearby arm's: a finite-difference neighbour needs no continuation)."""
        from twin.model.rod import rod_fields
        from twin.model.statics import solve_statics

        arm, loads = estimated_system(self.sc, self.params, values)
        return solve_statics(rod_fields(arm, gamma, loads, check=False), loads,
                             inextensible=arm.inextensible, n_steps=self.lp.n_steps,
                             load_steps=4, warm_start=warm)

    # -- measured residuals ---------------------------------------------------------------

    def residuals(self, m: Measurement) -> tuple[np.ndarray, float]:
        """The objective's residuals ``e_m`` and goal error / L of a measurement."""
        p = self.problem.plan
        r = np.full((len(p.Zs), 3), np.nan)
        d3 = np.full_like(r, np.nan)
        for t in p.terms:
            for i in t.index:
                z = float(p.Zs[i])
                if abs(z - self.L) <= 1e-12 * self.L:
                    r[i] = m.tip
                    if m.orientation is not None:
                        d3[i] = m.orientation[:, 2]
                else:
                    k = np.flatnonzero(np.abs(m.Z - z) <= 1e-9 * self.L)
                    if k.size == 0:
                        raise PlantError(f"the measurement has no marker at Z = {z:g}, which "
                                         "the objective needs")
                    r[i] = m.markers[k[0]]
        if self._need_orientation and m.orientation is None:
            raise PlantError("the objective has a direction term but the measurement has no "
                             "orientation")
        n = self.problem.n
        kin = Kinematics(gamma=np.full((1, n), np.nan), r=r[None], d3=d3[None],
                         zeta_hat=np.full((1, len(p.Zz)), np.nan),
                         u_hat=np.full((1, len(p.Zu), 3), np.nan), dzeta_hat=p.dzeta)
        e, _ = objective_residuals(p.terms, kin, jac=False)
        err = goal_error(term_errors(p.terms, kin, self.L))
        return e[0], (0.0 if err is None else float(err))

    # -- the certified set ----------------------------------------------------------------

    def certify(self, g0, g1) -> tuple[bool, str]:
        """Is ``g1`` in the certified set (module docstring), and the move from ``g0`` (if
        given) a certified segment? With the reason when not."""
        lp, prob = self.lp, self.problem
        g1 = np.asarray(g1, dtype=float)
        if np.any(g1 < prob.lower) or np.any(g1 > prob.upper):
            return False, "outside the activation bounds"
        ev = lp.evaluate(g1, jac=False)
        if ev.statics is None:
            return False, "no loaded equilibrium in the model"
        if not ev.feasible:
            return False, f"a constraint is violated by {ev.violation:.3g} (curvature, " \
                          "extension or clearance)"
        if prob.obstacles:
            rep = loaded_report(lp, g1, ev.statics)
            if rep["clearance"] < 0:
                return False, f"loaded pose clearance not certified ({rep['clearance']:.3g})"
            if g0 is not None and not clear_segment(prob, g0, g1):
                return False, "the move from the previous command is not certified clear"
        return True, ""

    # -- one measurement ------------------------------------------------------------------

    def _filter(self, gamma, m: Measurement) -> None:
        """One update of the parameters on measurement ``m``: the extended Kalman filter's
        (``estimator="ekf"``) or recursive least squares with forgetting (``"rls"``), both by
        :func:`twin.loop.estimation.filter_update` on the same linearisation."""
        if not self.params:
            return
        from twin.model.statics import StaticsError
        from twin.model.strains import NonPhysicalActivation

        y = np.vstack([m.tip[None], self._markers_of(m)]).reshape(-1)
        v0 = self.values
        H = np.empty((y.size, v0.size))
        try:
            st0 = self.lp.statics(gamma)  # self.lp is the model at v0
            f0 = self.positions(st0).reshape(-1)
            for j, p in enumerate(self.params):
                v = v0.copy()
                v[j] += p.scale * FD_STEP
                H[:, j] = (self.positions(self._equilibrium(v, gamma, st0)).reshape(-1)
                           - f0) / FD_STEP
        except (StaticsError, NonPhysicalActivation):
            return  # no update where the model has no equilibrium: keep the estimate
        lam = RLS_FORGETTING if self.settings.estimator == "rls" else 1.0
        self.x, self.P = filter_update(self.x, self.P, H, y - f0, self.sigma, lam)
        lower = np.array([(p.lower - p.nominal) / p.scale for p in self.params])
        self.x = np.maximum(self.x, lower)
        lp = self._loaded(self.values)
        lp.warm_starts.update(self.lp.warm_starts)  # a nearby arm's equilibria: no continuation
        self.lp = lp

    def _markers_of(self, m: Measurement) -> np.ndarray:
        out = np.empty((len(self.markers), 3))
        for k, z in enumerate(self.markers):
            i = np.flatnonzero(np.abs(m.Z - z) <= 1e-9 * self.L)
            if i.size == 0:
                raise PlantError(f"the measurement has no marker at Z = {z:g}")
            out[k] = m.markers[i[0]]
        return out

    def update(self, m: Measurement) -> np.ndarray | None:
        """Take the measurement of :attr:`command`; returns the next command or ``None``."""
        g = self.command
        e_m, err = self.residuals(m)
        if err <= self.threshold:
            self.goal_met = True
            self.cause = ""
            return None
        self._filter(g, m)
        lp, prob = self.lp, self.problem
        ev = lp.evaluate(g, jac=True)
        if ev.statics is None:
            self.cause = "the controller's model has no equilibrium at the command"
            return None
        b = e_m - ev.e  # the plant's output offset from the model, held constant
        x = g.copy()
        for i in range(INNER_STEPS):
            if i:
                ev = lp.evaluate(x, jac=True)
                if ev.statics is None:
                    break
            sol = lsq_linear(ev.de, -(ev.e + b), bounds=(prob.lower - x, prob.upper - x))
            x = np.clip(x + sol.x, prob.lower, prob.upper)
            if np.max(np.abs(sol.x)) <= 1e-12 * (1.0 + float(np.max(np.abs(x)))):
                break
        step = x - g
        for k in range(MAX_CUT_BACKS + 1):
            cand = g + step * 0.5**k
            ok, why = self.certify(g, cand)
            if ok:
                self.command, self.cut_backs, self.certified = cand, k, True
                return cand
        self.cause = (f"the correction leaves the certified set ({why}) even cut back "
                      f"{MAX_CUT_BACKS} times; measured error {err:.4g} L > tolerance "
                      f"{self.tolerance:g} L")
        return None


def _result(ctl: Controller, history: tuple, cause: str, t0: float,
            logger) -> ClosedLoopResult:
    met = bool(ctl.goal_met)
    out = ClosedLoopResult(goal_met=met, history=tuple(history),
                           gamma=history[-1].gamma if history else ctl.command.copy(),
                           planned=ctl.planned.copy(), estimates=ctl.estimates,
                           tolerance=ctl.tolerance, length=ctl.L, cause="" if met else cause,
                           time_s=time.perf_counter() - t0, settings=ctl.settings,
                           threshold=ctl.threshold)
    if logger is not None:
        logger.finish(out)
    return out


def closed_loop(sc: Scenario, plant: Plant | None,
                settings: ControlSettings = ControlSettings(), *, gamma0=None, logger=None,
                progress=None, controller: Controller | None = None, trajectory=None,
                period: float | None = None, gain: float | None = None) -> ClosedLoopResult:
    """Run the loop on ``plant`` (module docstring) until the measured goal error is within
    tolerance or ``settings.iterations`` measurements are spent. ``gamma0`` is the open-loop
    command (default :func:`plan_command`); ``controller`` a fresh :class:`Controller` of
    ``sc`` and ``settings`` already built (its plan is then ``gamma0``); ``logger`` (a
    :class:`twin.record.control_log.ControlLogger`) records every command, measurement and
    estimate; ``progress(k, step)`` is called after each measurement.

    A plan outside the certified set is a verdict: no command is sent (``plant`` is not
    touched and may be ``None``), the result has no measurement, ``goal_met`` is false and the
    cause starts with :data:`PLAN_NOT_CERTIFIED`. Mistakes in the input (a ``gamma0`` outside
    the bounds, markers outside the arm, a noise above the tolerance) raise a
    :class:`~twin.errors.LoopError`.

    ``trajectory`` (a :class:`twin.loop.tracking.PlannedTrajectory` from
    :func:`twin.loop.tracking.plan_trajectory`, or a :class:`twin.loop.trajectory.Trajectory`
    with its first mode): play it in closed loop on a plant that moves in time instead
    (:mod:`twin.loop.tracking`, docs/control.md "Playing a trajectory"): every control period
    ``period`` (default the first period / 50) the trajectory's activation plus an integral
    correction (gain ``gain``, default ``zeta1 omega1`` of the planned trajectory's mode at
    rest, or of a bare trajectory's own mode: a learned feedforward's is the mode at speed,
    more damped, and its ``zeta1 omega1`` can exceed the margin at rest), then corrections at
    rest; ``gamma0`` is then the trajectory's last activation, and the result's ``play`` holds
    every period."""
    t0 = time.perf_counter()
    if trajectory is not None:
        return _play(sc, plant, settings, trajectory, period, gain, controller, logger,
                     progress, t0)
    ctl = Controller(sc, settings, gamma0=gamma0) if controller is None else controller
    settings = ctl.settings
    if logger is not None:
        logger.start(ctl)
    if not ctl.certified:  # a verdict, not an input error: nothing is sent to the plant
        return _result(ctl, (), PLAN_NOT_CERTIFIED + ctl.why, t0, logger)
    history: list[ControlStep] = []
    cause = ""
    while True:
        g, cut_backs, certified = ctl.command, ctl.cut_backs, ctl.certified
        w_pred, c_pred = time.perf_counter(), time.process_time()
        predicted = ctl.predict(ctl.lp, g)[0]
        w_pred, c_pred = time.perf_counter() - w_pred, time.process_time() - c_pred
        try:
            m = plant.measure(g, ctl.markers)
        except PlantError as e:
            cause = f"plant: {e}"
            break
        w0, c0 = time.perf_counter(), time.process_time()
        nxt = None
        try:
            _, err = ctl.residuals(m)
            if not m.settled:  # not quasi-static: neither a verdict nor a correction from it
                cause = (f"plant: the arm did not settle at command {len(history) + 1} (the "
                         "loop is quasi-static: it measures an arm at rest)")
            elif err <= ctl.threshold:
                ctl.goal_met = True
            elif len(history) + 1 < settings.iterations:
                nxt = ctl.update(m)
        except PlantError as e:
            cause = f"plant: {e}"
            break
        work = time.perf_counter() - w0 + w_pred
        cpu = time.process_time() - c0 + c_pred
        step = ControlStep(gamma=g.copy(), measured=m, error=err, estimates=ctl.estimates,
                           predicted=predicted, cut_backs=cut_backs, certified=certified,
                           controller_s=work, controller_cpu_s=cpu)
        history.append(step)
        if logger is not None:
            logger.step(len(history), step, nxt)
        if progress is not None:
            progress(len(history), step)
        if ctl.goal_met or cause:
            break
        if nxt is None:
            cause = ctl.cause or (f"measurement budget spent: measured error {err:.4g} L > "
                                  f"{ctl.threshold:.4g} L (tolerance {ctl.tolerance:g} L less "
                                  f"{MET_SIGMAS:g} sigma of noise) after {len(history)} "
                                  "measurements")
            break
    return _result(ctl, tuple(history), cause, t0, logger)


def _play(sc, plant, settings, traj, period, gain, controller, logger, progress, t0):
    """:func:`closed_loop` with a trajectory (:mod:`twin.loop.tracking`)."""
    from twin.loop.tracking import PlannedTrajectory, Tracker, play_record, play_settings, schedule

    if isinstance(traj, PlannedTrajectory):  # the gain from the mode at rest
        ps, traj = traj.settings(period, gain), traj.trajectory
    else:
        ps = play_settings(traj, period, gain)
    ctl = Controller(sc, settings, gamma0=traj.activations[-1]) if controller is None \
        else controller
    tracker = Tracker(ctl, traj, ps, MAX_CUT_BACKS)
    if logger is not None:
        from twin.loop.timed_record import write_trajectory

        logger.start(ctl)
        logger.play(ps.to_dict())
        write_trajectory(logger.rec, traj, 0)
    markers = ctl.markers

    def measure(k, t, g):
        return plant.move(g, t, markers)

    try:
        steps, history, cause, rest, worst = schedule(tracker, measure, ctl.settings,
                                                      ControlStep, logger, progress)
    except PlantError as e:  # the play cannot go on: a verdict with what was measured
        raise LoopError(f"plant: {e}") from None
    res = _result(ctl, tuple(history), cause, t0, None)
    res = dataclasses.replace(res, planned=np.asarray(traj.activations[-1], dtype=float),
                              play=play_record(tracker, steps, history, rest, worst))
    if logger is not None:
        logger.finish(res)
    return res


def replay_play(sc: Scenario, settings: ControlSettings, traj, ps, measurements) -> list:
    """The commands :func:`closed_loop` with ``trajectory=traj`` sends on recorded
    ``measurements`` (one per control period, in order; ``ps`` the recorded
    :class:`twin.loop.tracking.PlaySettings`): what ``twin replay`` compares, bit for bit,
    with the recorded ones."""
    from twin.loop.tracking import Tracker, schedule

    tracker = Tracker(Controller(sc, settings, gamma0=traj.activations[-1]), traj, ps,
                      MAX_CUT_BACKS)
    meas = list(measurements)
    sent: list[np.ndarray] = []

    class _Spent(Exception):
        """The recording has no measurement of this command: the run ended before it."""

    def measure(k, t, g):
        sent.append(np.asarray(g, dtype=float).copy())
        if k >= len(meas):
            raise _Spent
        return meas[k]

    try:
        schedule(tracker, measure, settings, ControlStep)
    except _Spent:
        sent.pop()
    return sent


def replay_commands(sc: Scenario, settings: ControlSettings, planned, measurements) -> list:
    """The commands a new :class:`Controller` sends on recorded ``measurements`` (the first
    is ``planned``; none when it is not certified): what ``twin replay`` compares, bit for
    bit, with the recorded ones."""
    ctl = Controller(sc, settings, gamma0=planned)
    if not ctl.certified:  # as closed_loop: an uncertified plan is never sent
        return []
    out = [ctl.command.copy()]
    for k, m in enumerate(measurements):
        if k + 1 >= settings.iterations:
            break
        nxt = ctl.update(m)
        if nxt is None:
            break
        out.append(nxt.copy())
    return out




@dataclass(frozen=True)
class ControlReplay:
    """What :func:`replay_control_run` found (``twin replay`` of a control run)."""

    verified: bool  # every command re-computed bit for bit, and as many of them
    commands: int  # recorded
    replayed: int  # re-computed
    first_mismatch: int | None  # 1-based number of the first command that differs
    max_difference: float  # largest |difference| over the commands compared
    plan_verified: bool  # re-planning the scenario gives the recorded first command bitwise

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def replay_control_run(run) -> ControlReplay:
    """Re-run the controller of a recorded closed-loop run
    (:class:`twin.record.control_log.ControlRun`) on its recorded measurements and compare its
    commands with the recorded ones, bit for bit."""
    from twin.spec.scenario import scenario_from_dict

    sc = scenario_from_dict(run.scenario, source=f"{run.path} (twin.control scenario)")
    s = run.settings
    settings = ControlSettings(iterations=int(s["iterations"]), tolerance=s["tolerance"],
                               estimate=tuple(s["estimate"]), noise=s["noise"],
                               markers=tuple(s["markers"]),
                               estimator=s.get("estimator", "ekf"))  # older runs: the EKF
    meas = [Measurement.from_dict(m) for m in run.measurements]
    if run.play is not None:  # a trajectory play: every control period's command
        from twin.loop.timed_record import read_trajectory
        from twin.loop.tracking import PlaySettings

        traj = read_trajectory(run.recording)
        got = replay_play(sc, settings, traj, PlaySettings(**run.play), meas)
    else:
        got = replay_commands(sc, settings, run.planned, meas)
    rec = list(run.commands)
    n = min(len(got), len(rec))
    diff = [float(np.max(np.abs(a - b))) if a.shape == b.shape else math.inf
            for a, b in zip(got[:n], rec[:n], strict=True)]
    bad = [k for k in range(n) if not np.array_equal(got[k], rec[k])]
    plan_ok = bool(np.array_equal(plan_command(sc), run.planned))
    return ControlReplay(verified=not bad and len(got) == len(rec), commands=len(rec),
                         replayed=len(got), first_mismatch=bad[0] + 1 if bad else None,
                         max_difference=max(diff) if diff else 0.0, plan_verified=plan_ok)


__all__ = ["ESTIMATE_GROUPS", "PLAN_NOT_CERTIFIED", "ClosedLoopResult", "ControlSettings",
           "ControlStep", "ControlReplay", "Controller", "Estimated", "closed_loop",
           "estimate_parameters", "estimated_system", "plan_command", "replay_commands",
           "replay_control_run", "replay_play", "tilt_axes"]
