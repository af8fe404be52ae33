"""The closed loop playing a trajectory (``twin control --trajectory``; docs/control.md
"Playing a trajectory").

The quasi-static loop (:mod:`twin.loop.closed_loop`) waits for the plant to settle after every
command. Here the loop plays a planned :class:`twin.loop.trajectory.Trajectory` (the
quasi-static or the feedforward activation trajectory of docs/physics.md Sec. 11.1) on a plant
that moves in time (:meth:`twin.loop.plant.Plant.move`), in two phases:

1. **Tracking**, every control period ``dt`` from ``t = 0`` to the end of the trajectory (its
   motion and its stop window): the command is the trajectory's activation plus a correction,
   ``Gamma_k = clip(Gamma_ref(t_k) + delta_k)`` within the activation bounds; the plant moves
   there by ``t_k`` and is measured; the correction integrates the tip's deviation from the
   trajectory's expected tip ``q(t_k)``, through the model's exact sensitivity at the goal
   (``J = de/dGamma`` of the loaded statics, docs/physics.md Sec. 8.6):
   ``delta_{k+1} = delta_k - k_i dt J^+ (e(y_k) - e(q(t_k)))`` (``e`` the objective's residuals,
   linear in the tip). Anti-windup: a command cut by the bounds keeps only the correction that
   was applied. The integral gain defaults to ``k_i = zeta1 omega1`` of the arm's first mode
   (:func:`twin.loop.trajectory.first_mode`): on the plant ``omega1^2 / (s^2 + 2 zeta1 omega1 s
   + omega1^2)`` (the quasi-static gain ``J_plant J^+ ~ I``), integral action ``k_i / s`` has
   the loop gain ``k_i / (2 zeta1 omega1)`` at the mode's phase crossover, so ``k_i < 2 zeta1
   omega1`` is stable and the default keeps a gain margin of 2; the integral's time constant
   is then ``1 / (zeta1 omega1)``, several first periods for a lightly damped arm: the feedback
   during a fast play is slow, and the feedforward does the moving.
2. **Correcting at rest**, when the arm at the end of the play is not within tolerance of the
   goal: the quasi-static loop's correction (:meth:`twin.loop.closed_loop.Controller.update`,
   the output-offset Gauss-Newton step, the certified set, optional estimation), each new
   command reached by a linear ramp over one first period and held for
   :data:`HOLD_PERIODS` first periods while the plant is measured every ``dt``; one such move is
   one of ``settings.iterations`` measurements (the end of the play is the first).

Verdict, checked on the plant: the goal is met when every measurement over the last first
period of the last hold (or of the play's stop window) is within the tolerance less 3 sigma of
the noise (:attr:`Controller.threshold`): within tolerance and at rest (ringing included).

Determinism: the commands depend only on the trajectory, the settings and the measurements;
:func:`replay_play` re-runs the loop on recorded measurements and compares the commands bit
for bit (``twin replay``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from twin.errors import LoopError
from twin.loop.plant import Measurement
from twin.loop.trajectory import Mode, Trajectory

#: The default control period: the first mode's period over this.
PERIODS_PER_MODE = 50
#: A correction at rest is reached over this many first periods (a ramp: no jump to ring) ...
RAMP_PERIODS = 1.0
#: ... and held for this many while the plant is measured (the stop window of a timed play).
HOLD_PERIODS = 2.0
#: Phases of a tracking step.
PHASES = ("track", "hold")


@dataclass(frozen=True)
class PlaySettings:
    """The trajectory play's own settings, resolved (recorded; a replay uses them as they
    are): the control period ``period`` and the integral gain ``gain`` (1 / time unit), the
    first mode's period ``mode_period`` (the ramp, the hold and the verdict window)."""

    period: float
    gain: float
    mode_period: float

    def to_dict(self) -> dict:
        return {"period": self.period, "gain": self.gain, "mode_period": self.mode_period}


def play_settings(traj: Trajectory, period: float | None = None,
                  gain: float | None = None) -> PlaySettings:
    """:class:`PlaySettings` of ``traj`` (its :attr:`~Trajectory.mode` is needed for the
    defaults, module docstring); a period or gain that is not a positive number (gain: >= 0)
    is a :class:`~twin.errors.LoopError`."""
    if traj.mode is None:
        raise LoopError("the trajectory has no first mode (twin.loop.trajectory.first_mode): "
                        "the control period and the integral gain default from it")
    w, z = traj.mode.omega, traj.mode.zeta
    T1 = 2 * math.pi / w
    if period is not None and not (math.isfinite(period) and period > 0):
        raise LoopError(f"--period: got {period!r}, expected a time > 0")
    if gain is not None and not (math.isfinite(gain) and gain >= 0):
        raise LoopError(f"--integral-gain: got {gain!r}, expected a rate >= 0")
    return PlaySettings(period=float(T1 / PERIODS_PER_MODE if period is None else period),
                        gain=float(z * w if gain is None else gain), mode_period=float(T1))


@dataclass(frozen=True, eq=False)
class TrackStep:
    """One control period: the command sent, the trajectory's reference and expected tip at
    ``t``, the measurement, the deviation ``|tip - expected| / L`` and the goal error / L."""

    k: int  # 0-based period number
    t: float
    phase: str  # "track" (the trajectory) or "hold" (a correction at rest)
    gamma: np.ndarray
    reference: np.ndarray
    expected_tip: np.ndarray
    measured: Measurement
    deviation: float
    error: float
    controller_cpu_s: float = 0.0  # the controller's work of this period (process CPU time)

    def to_dict(self) -> dict:
        return {"k": self.k, "t": self.t, "phase": self.phase, "gamma": self.gamma.tolist(),
                "reference": self.reference.tolist(),
                "expected_tip": self.expected_tip.tolist(), "tip": self.measured.tip.tolist(),
                "deviation": self.deviation, "error": self.error,
                "controller_cpu_s": self.controller_cpu_s}


@dataclass(frozen=True, eq=False)
class PlayRecord:
    """The play part of a :class:`~twin.loop.closed_loop.ClosedLoopResult` (its ``play``):
    every control period, the settings, the trajectory, and the verdict's pieces."""

    steps: tuple[TrackStep, ...]
    settings: PlaySettings
    trajectory: Trajectory
    end_error: float | None  # goal error / L at the end of the play (before any correction)
    max_deviation: float  # largest deviation from the expected tip during the play
    window_error: float | None  # largest goal error / L over the verdict window
    at_rest: bool  # the verdict window's spread of the tip within the threshold
    corrections: int = 0  # corrections at rest after the play

    def to_dict(self) -> dict:
        return {"trajectory": self.trajectory.to_dict(), **self.settings.to_dict(),
                "periods": len(self.steps), "end_error": self.end_error,
                "max_deviation": self.max_deviation, "window_error": self.window_error,
                "at_rest": self.at_rest, "corrections": self.corrections,
                "controller_cpu_ms_max": 1e3 * max((s.controller_cpu_s for s in self.steps),
                                                   default=0.0),
                "steps": [s.to_dict() for s in self.steps]}


class Tracker:
    """The loop's deterministic core (module docstring): :meth:`plan_moves` lists the next
    command times, :meth:`command` the command of a period, :meth:`observe` takes its
    measurement. No plant here: :func:`play_closed_loop` drives a plant, :func:`replay_play`
    recorded measurements."""

    def __init__(self, ctl, traj: Trajectory, ps: PlaySettings, max_cut_backs: int = 6):
        self.ctl, self.traj, self.ps = ctl, traj, ps  # ctl: twin.loop.closed_loop.Controller
        self.max_cut_backs = int(max_cut_backs)
        goal = np.asarray(traj.activations[-1], dtype=float)
        ev = ctl.lp.evaluate(goal, jac=True)
        if ev.statics is None:
            raise LoopError("the controller's model has no equilibrium at the trajectory's "
                            "last activation")
        self.Jp = np.linalg.pinv(ev.de)
        self.delta = np.zeros(ctl.problem.n)
        self.end = float(traj.times[-1])
        self.n_track = max(1, int(math.ceil(self.end / ps.period - 1e-9)))
        self.L = ctl.L

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The trajectory's activation and expected tip at ``t`` (the goal's after its end)."""
        tr = self.traj
        q = np.array([np.interp(t, tr.times, tr.expected_tips[:, j]) for j in range(3)])
        return tr.activation_at(t), q

    def command(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(command, reference, expected tip)`` at ``t`` in the tracking phase."""
        ref, q = self.reference(t)
        lo, hi = self.ctl.problem.lower, self.ctl.problem.upper
        g = np.clip(ref + self.delta, lo, hi)
        self.delta = g - ref  # anti-windup: only what was applied
        return g, ref, q

    def observe(self, m: Measurement, q: np.ndarray) -> tuple[float, float]:
        """Integrate the measurement's deviation from ``q``; ``(deviation / L, error / L)``."""
        e_m, err = self.ctl.residuals(m)
        e_q, _ = self.ctl.residuals(Measurement(tip=q, t=m.t, Z=m.Z, markers=m.markers,
                                                orientation=m.orientation))
        self.delta = self.delta - self.ps.gain * self.ps.period * (self.Jp @ (e_m - e_q))
        return float(np.linalg.norm(m.tip - q)) / self.L, err

    def cut_back(self, g) -> np.ndarray:
        """The command ``g`` (the goal plus the tracking's correction) with its correction
        halved until it is in the certified set (the goal alone, which the planner certified,
        after ``max_cut_backs`` halvings, the quasi-static loop's)."""
        goal = np.asarray(self.traj.activations[-1], dtype=float)
        for k in range(1, self.max_cut_backs + 1):
            cand = goal + (g - goal) * 0.5**k
            if self.ctl.certify(None, cand)[0]:
                self.ctl.cut_backs = k
                return cand
        self.ctl.cut_backs = self.max_cut_backs + 1
        return goal.copy()

    def track_times(self) -> np.ndarray:
        """The tracking phase's command times ``dt, 2 dt, ..., end`` (the first command, the
        trajectory's start, is at ``t = 0``)."""
        t = self.ps.period * np.arange(self.n_track + 1)
        t[-1] = self.end
        return t

    def hold_times(self, t0: float) -> np.ndarray:
        """The command times of one correction at rest starting at ``t0``."""
        n = int(math.ceil((RAMP_PERIODS + HOLD_PERIODS) * self.ps.mode_period / self.ps.period))
        return t0 + self.ps.period * np.arange(1, n + 1)

    def ramp(self, g0, g1, t0: float, t: float) -> np.ndarray:
        """The ramp from ``g0`` to ``g1`` over :data:`RAMP_PERIODS`, then ``g1``."""
        w = min(1.0, (t - t0) / (RAMP_PERIODS * self.ps.mode_period))
        return g1.copy() if w >= 1.0 else g0 + w * (g1 - g0)

    def window(self, steps: list) -> list:
        """The verdict window: the steps over the last first period."""
        t_end = steps[-1].t
        return [s for s in steps if s.t >= t_end - self.ps.mode_period - 1e-12]

    def judge(self, steps: list) -> tuple[bool, float, bool]:
        """``(met, largest error, at rest)`` over the verdict window (module docstring)."""
        win = self.window(steps)
        worst = max(s.error for s in win)
        tips = np.array([s.measured.tip for s in win])
        spread = float(np.max(np.linalg.norm(tips - tips.mean(axis=0), axis=1))) / self.L
        th = self.ctl.threshold
        return bool(worst <= th), float(worst), bool(spread <= th)


TRAJECTORIES = ("feedforward", "quasi-static")


class PlannedTrajectory(NamedTuple):
    """:func:`plan_trajectory`'s result: the trajectory, and the first mode of the linearised
    twin at rest at the goal (the feedforward's own ``mode`` is the one learned at speed)."""

    trajectory: Trajectory
    mode: Mode

    def settings(self, period: float | None = None, gain: float | None = None
                 ) -> PlaySettings:
        """:func:`play_settings` with the gain from the mode at rest (the small-amplitude,
        least damped case, where the margin of the module docstring is smallest)."""
        m = self.mode
        return play_settings(self.trajectory, period,
                             m.zeta * m.omega if gain is None else gain)


def plan_trajectory(sc, method: str, duration: float, *, segments: int | None = None,
                    steps: int | None = None, progress=None) -> PlannedTrajectory:
    """An activation trajectory along the path ``twin validate SCENARIO --under-loads
    --duration T`` plays (docs/physics.md Sec. 11.1), on the controller's model (the
    scenario): the goal solved under load and the loaded path to it
    (:func:`twin.loop.validate.plan_path`; ``steps`` intervals, default ``[path] steps``), the
    path's waypoints settled in the twin (their tips are the expected poses), then the
    quasi-static trajectory (11.6) or the feedforward (11.9) with its mode fitted on the twin
    (:func:`twin.loop.trajectory.learn_feedforward`; the learning of the command itself,
    Sec. 11.2, which ``validate --feedforward`` adds, is not run here), with the stop window of
    :data:`twin.loop.dynamic.STOP_PERIODS` first periods; with the twin's first mode at rest at
    the goal (:func:`twin.loop.trajectory.first_mode`), which is also the quasi-static
    trajectory's ``mode``."""
    import dataclasses

    from twin.loop.dynamic import STOP_PERIODS
    from twin.loop.trajectory import first_mode, learn_feedforward, quasi_static_trajectory
    from twin.loop.validate import check_dynamic, plan_path
    from twin.sim import Twin, params_from_scenario, settle_options_from_scenario
    from twin.sim.params import time_scale
    from twin.sim.run import play_path

    if method not in TRAJECTORIES:
        raise LoopError(f"--trajectory: got {method!r}, expected one of "
                        f"{', '.join(TRAJECTORIES)}")
    check_dynamic(sc, duration, False)
    say = progress or (lambda text: None)
    params = params_from_scenario(sc, **({} if segments is None else {"n_segments": segments}))
    opts = settle_options_from_scenario(sc)
    _, _, path = plan_path(sc, sc.path_settings.steps if steps is None else steps, True, say)
    G = np.asarray(path.gamma, dtype=float)
    say(f"settling the path's {len(G)} waypoints in the twin")
    res = play_path(Twin(sc.arm, params, G[0]), G, warm_start=True, **opts)
    if not res.settled:
        raise LoopError(f"the path's waypoints do not settle in the twin: {res.diagnosis}")
    Q = np.array([w.tip for w in res.waypoints])
    mode = first_mode(sc.arm, params, G[-1], opts)
    stop = STOP_PERIODS * 2 * math.pi * time_scale(sc.arm, params)
    say(f"{method} trajectory in {duration:g} (first mode: period {mode.period:.4g}, "
        f"damping ratio {mode.zeta:.3g})")
    if method == "quasi-static":
        traj = dataclasses.replace(quasi_static_trajectory(sc.arm, params, G, Q, duration,
                                                           stop), mode=mode)
    else:
        traj = learn_feedforward(sc.arm, params, G, Q, duration, stop, mode, settle_kw=opts)
    return PlannedTrajectory(traj, mode)


def schedule(tracker: Tracker, measure, settings, step_type, logger=None, progress=None):
    """The loop (module docstring) on ``measure(k, t, gamma) -> Measurement`` (a plant's move,
    or a recorded measurement); ``step_type`` builds the measurements at rest
    (:class:`twin.loop.closed_loop.ControlStep`). Returns ``(steps, history, cause, at_rest,
    worst)``; ``tracker.ctl.goal_met`` is the verdict."""
    ctl = tracker.ctl
    steps: list[TrackStep] = []
    history: list = []

    def one(t, g, ref, q, phase, work):
        m = measure(len(steps), float(t), g)
        w0 = time.process_time()
        if phase == "track":
            dev, err = tracker.observe(m, q)
        else:
            _, err = ctl.residuals(m)
            dev = float(np.linalg.norm(m.tip - q)) / tracker.L
        st = TrackStep(k=len(steps), t=float(t), phase=phase, gamma=g.copy(),
                       reference=ref.copy(), expected_tip=q.copy(), measured=m, deviation=dev,
                       error=err, controller_cpu_s=work + time.process_time() - w0)
        steps.append(st)
        if logger is not None:
            logger.track(st)

    for t in tracker.track_times():
        w0 = time.process_time()
        g, ref, q = tracker.command(float(t))
        one(t, g, ref, q, "track", time.process_time() - w0)
    cause, cut_backs = "", 0
    while True:
        w0, c0 = time.perf_counter(), time.process_time()
        met, worst, rest = tracker.judge(steps)
        last = steps[-1]
        g = last.gamma
        ctl.command = g.copy()
        ctl.goal_met = met and rest
        nxt = None
        if not ctl.goal_met and len(history) + 1 < settings.iterations:
            if last.error <= ctl.threshold:  # within tolerance now, not over the window: wait
                nxt = g.copy()
            elif not ctl.certify(None, g)[0]:  # the tracking's correction left the set: first
                nxt = tracker.cut_back(g)      # back into it (the quasi-static loop's start)
            else:
                nxt = ctl.update(last.measured)
                ctl.goal_met = False
        predicted = ctl.predict(ctl.lp, g)[0]  # the model's tip at the command, at rest
        step = step_type(gamma=g.copy(), measured=last.measured, error=last.error,
                         estimates=ctl.estimates, predicted=predicted,
                         cut_backs=cut_backs, certified=ctl.certify(None, g)[0],
                         controller_s=time.perf_counter() - w0,
                         controller_cpu_s=time.process_time() - c0)
        cut_backs = ctl.cut_backs if nxt is not None else 0
        history.append(step)
        if logger is not None:
            logger.step(len(history), step, nxt)
        if progress is not None:
            progress(len(history), step)
        if ctl.goal_met:
            break
        if nxt is None:
            cause = ctl.cause or (
                f"measurement budget spent: over the last first period the measured error "
                f"reached {worst:.4g} L" + ("" if rest else " (the arm still moving)")
                + f" > {ctl.threshold:.4g} L after {len(history)} measurement(s) at rest")
            break
        t0, q = last.t, tracker.reference(tracker.end)[1]
        for t in tracker.hold_times(t0):
            one(t, tracker.ramp(g, nxt, t0, float(t)), nxt, q, "hold", 0.0)
    return steps, history, cause, rest, worst


def play_record(tracker: Tracker, steps, history, rest, worst) -> PlayRecord:
    """The :class:`PlayRecord` of a finished :func:`schedule`."""
    track = [s for s in steps if s.phase == "track"]
    return PlayRecord(steps=tuple(steps), settings=tracker.ps, trajectory=tracker.traj,
                      end_error=track[-1].error if track else None,
                      max_deviation=max(s.deviation for s in track) if track else 0.0,
                      window_error=worst, at_rest=rest, corrections=max(len(history) - 1, 0))


__all__ = ["HOLD_PERIODS", "PERIODS_PER_MODE", "PHASES", "TRAJECTORIES", "PlannedTrajectory",
           "PlayRecord", "PlaySettings", "RAMP_PERIODS", "TrackStep", "Tracker",
           "plan_trajectory", "play_record", "play_settings", "schedule"]
