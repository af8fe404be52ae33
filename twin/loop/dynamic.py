"""How fast can a path be played? (``twin validate --duration T`` / ``--max-speed``.)

:func:`play_timed` plays a quasi-static path in the twin in ``T`` of simulated time with the
arm's physical damping (docs/physics.md Sec. 11: the material's retardation time, the timestep
(11.3)), the activation driving the springs' rest positions
(:meth:`twin.sim.twin.Twin.drive_by_springs`, (11.5)) so that the arm follows it through its
inertia, and reports per waypoint the **dynamic deviation**: the tip's distance, over ``L``,
from the waypoint's quasi-static pose (the twin settled there under the same loads) at the
instant the activation passes the waypoint; and the largest deviation along the way, over the
waypoints and a stop window of two first bending periods after the end (against the last
quasi-static pose). :func:`max_speed` bisects on ``T`` for the shortest duration that keeps
the whole path within a tolerance.

Time law (11.6): the waypoint index ``u`` runs as ``u(t) = (K - 1) phi(t / T)`` with the
minimum-jerk ``phi(x) = 10 x^3 - 15 x^4 + 6 x^5`` (at rest at both ends, no jump in velocity or
acceleration), and the activation is the monotone cubic (PCHIP) interpolant of the waypoints'
activations in ``u`` (``C^1``; it never overshoots the waypoints, so it stays within the
bounds), applied at every step: the springs' rest (:meth:`twin.sim.twin.Twin.spring_state`) is
computed at :data:`SUBSTEPS` points per waypoint interval and a cubic spline through them
gives it at every step (exact at the grid points, ``C^2``: no kinks to excite vibrations).
The waypoint ``i`` is passed at ``t_i = T phi^-1(i / (K - 1))``; the tip there is interpolated
linearly between steps.

Quasi-static expansion (11.7): with stiffness-proportional damping ``D = tau K`` the deviation
from the moving equilibrium ``x_qs(t)`` is ``x - x_qs = -tau dx_qs/dt - K^-1 M d^2x_qs/dt^2 +
O(T^-3)``: a lag of ``tau`` (first order in ``1/T``) plus the inertia term, ``~ (tau1 / T)^2``.
For ``T >> tau1^2 / tau`` the lag dominates (deviation ``~ 1/T``); below it inertia does
(``~ 1/T^2``); both go to 0 as ``T`` grows.

Feedforward (11.9, ``feedforward=True``, ``--feedforward``): the activation trajectory of
:func:`twin.loop.trajectory.feedforward_trajectory` instead, the inverse of the arm's first
mode along the path; the waypoint ``i`` is passed when the expected path parameter ``p`` reaches
it. Both trajectories are judged alike (:func:`judge_play`); a play is :attr:`TimedPlay.ok`
when within the tolerance, at rest at the end (the residual ringing within the tolerance) and
within the activation bounds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from twin.loop.trajectory import (
    ILC_ITERATIONS,
    ITERATIONS,
    SUBSTEPS,
    Mode,
    Trajectory,
    first_mode,
    learn_command,
    learn_feedforward,
    phi,
    phi_inverse,
    play,
    quasi_static_trajectory,
)
from twin.sim import Twin, TwinParams, TwinUnstable
from twin.sim.params import time_scale
from twin.spec.arm import Arm

#: Stop window after the end of a timed play, in first bending periods ``2 pi tau1``.
STOP_PERIODS = 2.0
#: Default relative resolution of :func:`max_speed` (the bracket ``T_hi / T_lo - 1``).
RESOLUTION = 0.05


@dataclass(frozen=True)
class TimedWaypoint:
    """One waypoint of a timed play."""

    s: float
    time: float  # when the activation passes it (the arm's time unit)
    tip: np.ndarray  # (3,) the twin's tip then
    tip_quasi_static: np.ndarray  # (3,) the waypoint's quasi-static (settled) tip
    deviation: float  # |tip - tip_quasi_static| / L

    def to_dict(self) -> dict:
        return {"s": self.s, "time": self.time, "tip": self.tip,
                "tip_quasi_static": self.tip_quasi_static, "deviation": self.deviation}


@dataclass(frozen=True)
class TimedPlay:
    """What :func:`play_timed` found (the ``"dynamic"`` object of ``twin validate --json``)."""

    duration: float  # T, the arm's time unit
    time_unit: str  # "s" for an SI arm
    timestep: float
    retardation_time: float  # the material's tau (docs/physics.md (11.1))
    tau1: float  # first bending time scale (9.8)
    steps: int
    waypoints: tuple[TimedWaypoint, ...]
    stop_deviation: float  # largest over the stop window, against the last quasi-static tip
    max_deviation: float  # largest over the waypoints and the stop window
    tolerance: float
    within_tolerance: bool  # max_deviation <= tolerance, checked
    stop_window: float = 0.0  # how long after the end the stop deviation was watched
    method: str = "quasi_static"  # or "feedforward" (docs/physics.md Sec. 11.1)
    #: the largest tip speed over the last first bending period of the stop window, times
    #: tau1, over L: the amplitude of what still rings at the end (checked: at_rest when it is
    #: within the tolerance)
    residual: float = 0.0
    at_rest: bool = True
    #: the largest tip distance over L from the expected pose at every step (the quasi-static
    #: tips interpolated between the waypoints: a guide, not a verdict)
    max_path_deviation: float = 0.0
    contact_steps: int = 0  # steps with a contact of the arm (obstacle clearance, every step)
    #: no contact at any step, where the quasi-static waypoints had none (contacts_allowed
    #: False): every intermediate pose clear, checked on the twin's trajectory
    clear: bool = True
    #: the least clearance of the arm's surface to the obstacles over every step (length
    #: units, the spec's signed distance on the twin's nodes; None without obstacles) and the
    #: step and reference arc length where it was smallest; a play whose clearance goes below
    #: zero where the waypoints had none (contacts_allowed False) is not clear
    min_clearance: float | None = None
    min_clearance_step: int | None = None
    min_clearance_at: float | None = None
    #: the activation trajectory that was played and the twin's twin.loop.trajectory.Response
    trajectory: Trajectory | None = field(default=None, compare=False, repr=False)
    response: object = field(default=None, compare=False, repr=False)

    @property
    def ok(self) -> bool:
        """Within the tolerance, at rest at the end, clear of contacts where none were
        expected, the activation within its bounds."""
        return self.within_tolerance and self.at_rest and self.clear and (
            self.trajectory is None or self.trajectory.within_bounds)

    def to_dict(self) -> dict:
        d = {"duration": self.duration, "time_unit": self.time_unit,
             "timestep": self.timestep, "retardation_time": self.retardation_time,
             "tau1": self.tau1, "steps": self.steps,
             "waypoints": [w.to_dict() for w in self.waypoints],
             "stop_deviation": self.stop_deviation, "max_deviation": self.max_deviation,
             "tolerance": self.tolerance, "within_tolerance": self.within_tolerance,
             "stop_window": self.stop_window, "method": self.method,
             "residual": self.residual, "at_rest": self.at_rest,
             "max_path_deviation": self.max_path_deviation,
             "contact_steps": self.contact_steps, "clear": self.clear,
             "min_clearance": self.min_clearance, "min_clearance_step": self.min_clearance_step,
             "min_clearance_at": self.min_clearance_at}
        if self.trajectory is not None:
            d["trajectory"] = self.trajectory.to_dict()
        return d


def play_timed(arm: Arm, params: TwinParams, gammas, s, tips_quasi_static, duration: float, *,
               tolerance: float, settle_kw: dict | None = None,
               stop_periods: float = STOP_PERIODS,
               on_step: Callable[[Twin, int], None] | None = None,
               feedforward: bool | Mode = False,
               iterations: int = ITERATIONS, contacts_allowed: bool = True,
               learning: int = ILC_ITERATIONS) -> TimedPlay:
    """Play the path ``gammas (K, n)`` (path parameters ``s (K,)``, quasi-static tips
    ``(K, 3)``) in ``duration`` of simulated time with physical damping (module docstring).

    ``params`` are the twin's statics parameters (loads, segments, bounds); the physical ones
    follow from them and the arm (:func:`twin.sim.params.physical_params`). ``stop_periods``:
    the stop window after the end, in first bending periods. ``on_step(twin, k)`` is called
    after every step. ``feedforward``: play the feedforward trajectory
    (:func:`twin.loop.trajectory.feedforward_trajectory`, docs/physics.md (11.9)) instead of the
    quasi-static one, on the first mode ``feedforward`` (a :class:`Mode`) or, when ``True``,
    the mode of the linearised twin at the goal (:func:`twin.loop.trajectory.first_mode`),
    refined by ``iterations`` of learning on the twin
    (:func:`twin.loop.trajectory.learn_feedforward`), then ``learning`` iterations of learning
    the command itself on the twin (:func:`twin.loop.trajectory.learn_command`, (11.12); 0:
    none). ``contacts_allowed=False`` (the
    quasi-static waypoints touch nothing): a contact at any step is a collision on the way, and
    the play is not :attr:`TimedPlay.ok` (``clear`` False).

    Raises:
        SpecError: the arm has no ``retardation_time``.
        TwinUnstable: the run went unstable.
    """
    G = np.asarray(gammas, dtype=float)
    S = np.asarray(s, dtype=float)
    Q = np.asarray(tips_quasi_static, dtype=float)
    K = len(G)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0, got {duration!r}")
    if K < 2 or Q.shape != (K, 3) or S.shape != (K,):
        raise ValueError("need K >= 2 waypoints with s (K,) and quasi-static tips (K, 3)")
    tau1 = time_scale(arm, params)
    stop = stop_periods * 2 * math.pi * tau1
    if feedforward is False:
        traj = quasi_static_trajectory(arm, params, G, Q, duration, stop)
    else:
        mode = feedforward if isinstance(feedforward, Mode) else \
            first_mode(arm, params, G[-1], settle_kw)
        traj = learn_feedforward(arm, params, G, Q, duration, stop, mode, settle_kw=settle_kw,
                                 iterations=iterations)
        traj = learn_command(arm, params, Q, traj, iterations=learning, settle_kw=settle_kw)
    resp = play(arm, params, traj, settle_kw=settle_kw, on_step=on_step)
    return judge_play(arm, traj, resp, S, Q, tolerance, tau1, stop, contacts_allowed)


def judge_play(arm: Arm, traj: Trajectory, resp, S, Q, tolerance: float, tau1: float,
               stop: float, contacts_allowed: bool = True) -> TimedPlay:
    """The verdict on a played trajectory (module docstring): the dynamic deviation at the
    waypoints' times and over the stop window, the residual ringing at the end, the deviation
    from the expected pose at every step, the steps in contact."""
    L, h, times, tips = arm.length, traj.timestep, resp.times, resp.tips
    t_pass = traj.waypoint_times
    at = np.stack([np.interp(t_pass, times, tips[:, j]) for j in range(3)], axis=1)
    dev = np.linalg.norm(at - Q, axis=1) / L
    after = times >= traj.duration
    stop_dev = float(np.max(np.linalg.norm(tips[after] - Q[-1], axis=1)) / L)
    worst = max(float(np.max(dev)), stop_dev)
    last = times >= times[-1] - min(2 * math.pi * tau1, stop)
    residual = float(np.max(resp.tip_speed[last]) * tau1 / L)
    path_dev = float(np.max(np.linalg.norm(tips - traj.expected_tips, axis=1)) / L)
    gap = getattr(resp, "clearance", None)
    k_gap = None if gap is None else int(np.argmin(gap))
    touched = bool(np.any(resp.contacts)) or (gap is not None and float(gap[k_gap]) < 0)
    wps = tuple(TimedWaypoint(s=float(S[i]), time=float(t_pass[i]), tip=at[i],
                              tip_quasi_static=Q[i], deviation=float(dev[i]))
                for i in range(len(S)))
    return TimedPlay(duration=float(traj.duration), time_unit=_unit(arm), timestep=h,
                     retardation_time=float(arm.retardation_time), tau1=tau1,
                     steps=len(times) - 1, waypoints=wps, stop_deviation=stop_dev,
                     max_deviation=worst, tolerance=float(tolerance),
                     within_tolerance=bool(worst <= tolerance), stop_window=stop,
                     method=traj.method, residual=residual, at_rest=bool(residual <= tolerance),
                     max_path_deviation=path_dev,
                     contact_steps=int(np.count_nonzero(resp.contacts)),
                     clear=bool(contacts_allowed or not touched), trajectory=traj,
                     response=resp,
                     min_clearance=None if gap is None else float(gap[k_gap]),
                     min_clearance_step=k_gap,
                     min_clearance_at=None if gap is None else float(resp.clearance_at[k_gap]))


def _unit(arm: Arm) -> str:
    return "s" if arm.units.strip().upper() == "SI" else "arm time unit"


@dataclass(frozen=True)
class MaxSpeed:
    """What :func:`max_speed` found (the ``"max_speed"`` object of ``twin validate --json``)."""

    found: bool  # a bracket [fails, within] of the stated resolution was checked
    duration: float | None  # the shortest checked duration within the tolerance (T_hi)
    too_fast: float | None  # the longest checked duration beyond it (T_lo)
    resolution: float  # T_hi / T_lo - 1 reached (<= the requested one when found)
    tolerance: float
    runs: int
    time_unit: str
    trials: tuple[tuple[float, float], ...]  # (T, max_deviation) of every run, in order
    cause: str  # the verdict in words

    def to_dict(self) -> dict:
        return {"found": self.found, "duration": self.duration, "too_fast": self.too_fast,
                "resolution": self.resolution, "tolerance": self.tolerance, "runs": self.runs,
                "time_unit": self.time_unit,
                "trials": [{"duration": t, "max_deviation": d if math.isfinite(d) else None}
                           for t, d in self.trials],
                "cause": self.cause}


def max_speed(arm: Arm, params: TwinParams, gammas, s, tips_quasi_static, *, tolerance: float,
              resolution: float = RESOLUTION, start: float | None = None, max_runs: int = 24,
              settle_kw: dict | None = None,
              progress: Callable[[str], None] | None = None,
              feedforward: bool | Mode = False, contacts_allowed: bool = True,
              learning: int = ILC_ITERATIONS) -> MaxSpeed:
    """The shortest duration ``T`` at which :func:`play_timed` keeps the whole path within
    ``tolerance`` (a fraction of ``L``), by bisection on ``log T``: from ``start`` (default
    ``(K - 1)`` first bending periods) it doubles or halves until the verdict flips, then
    bisects until ``T_hi / T_lo <= 1 + resolution``. Both ends are checked runs; the answer is
    the bracket's upper end. (The deviation is not proven monotonic in ``T``: the bracket is
    what was checked, with every trial listed.) A trial passes when :attr:`TimedPlay.ok`.
    ``feedforward``: search the feedforward's durations (:func:`play_timed`), from half the
    first mode's period; the mode is found once (at the goal) for all trials."""
    K = len(np.asarray(gammas))
    say = progress or (lambda text: None)
    trials: list[tuple[float, float]] = []
    if feedforward is True:
        feedforward = first_mode(arm, params, np.asarray(gammas, dtype=float)[-1], settle_kw)
        say(f"max-speed: first mode at the goal: period {feedforward.period:.4g} {_unit(arm)},"
            f" damping ratio {feedforward.zeta:.3g}")
    if start is not None:
        T = start
    elif isinstance(feedforward, Mode):  # the feedforward's answer is below one period
        T = 0.5 * feedforward.period
    else:
        T = (K - 1) * 2 * math.pi * time_scale(arm, params)

    def ok(t):
        try:
            r = play_timed(arm, params, gammas, s, tips_quasi_static, t, tolerance=tolerance,
                           settle_kw=settle_kw, feedforward=feedforward,
                           contacts_allowed=contacts_allowed, learning=learning)
        except TwinUnstable as e:
            if feedforward is False:
                raise
            # an unbounded arm's command, far past the path, can drive the twin unstable:
            # too fast, not a broken search
            trials.append((t, math.inf))
            say(f"max-speed: T = {t:.4g} {_unit(arm)}: the twin went unstable ({e})")
            return False
        trials.append((t, r.max_deviation))
        extra = "" if r.ok or not r.within_tolerance else (
            ", activation past its bounds" if not r.trajectory.within_bounds
            else f", touched something on {r.contact_steps} steps" if not r.clear
            else f", still ringing ({r.residual:.3g} L)")
        say(f"max-speed: T = {t:.4g} {_unit(arm)}: max deviation {r.max_deviation:.3g} L"
            + extra)
        return r.ok

    lo = hi = None
    if ok(T):
        hi = T
        while lo is None and len(trials) < max_runs:
            T /= 2
            lo, hi = (None, T) if ok(T) else (T, hi)
    else:
        lo = T
        while hi is None and len(trials) < max_runs:
            T *= 2
            lo, hi = (T, None) if not ok(T) else (lo, T)
    while lo is not None and hi is not None and hi / lo > 1 + resolution \
            and len(trials) < max_runs:
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    found = lo is not None and hi is not None and hi / lo <= 1 + resolution
    res = hi / lo - 1 if lo is not None and hi is not None else math.inf
    if found:
        cause = (f"shortest duration within {tolerance:g} L: {hi:.4g} {_unit(arm)} (checked; "
                 f"{lo:.4g} exceeds it; resolution {res:.3g})")
    else:
        cause = (f"no bracket of resolution {resolution:g} within {max_runs} runs "
                 f"(within at {hi}, beyond at {lo})")
    return MaxSpeed(found=found, duration=hi, too_fast=lo, resolution=res,
                    tolerance=float(tolerance), runs=len(trials), time_unit=_unit(arm),
                    trials=tuple(trials), cause=cause)


@dataclass(frozen=True)
class Stability:
    """Whether the twin's current state is a stable equilibrium, and how fast a disturbance
    grows per step (``growth``, 1 or less when stable). A settled twin with
    ``growth > 1 + STABILITY_MARGIN`` rests on an unstable equilibrium (e.g. a perfectly
    straight column past buckling, which no perturbation happened to disturb). ``method``
    says how it was decided (:func:`equilibrium_stability`)."""

    stable: bool
    growth: float
    growing_modes: int
    method: str = "transition"

    def to_dict(self) -> dict:
        return {"stable": self.stable, "growth": self.growth,
                "growing_modes": self.growing_modes, "method": self.method}


#: Growth per step above 1 that counts as unstable (finite-difference noise is ~1e-8).
STABILITY_MARGIN = 1e-4
#: Ways to decide stability; ``auto`` is ``stiffness`` without contacts, else ``transition``.
STABILITY_METHODS = ("auto", "stiffness", "transition")


def equilibrium_stability(twin: Twin, method: str = "auto") -> Stability:
    """:class:`Stability` of the twin's current state (not changed).

    ``transition``: the eigenvalue moduli of one step's linearised transition (MuJoCo's
    forward-difference ``mjd_transitionFD``, ``2 nv`` steps, a ``2 nv`` nonsymmetric
    eigenproblem): any forces, contacts included. ``stiffness``: the tangent stiffness
    ``K = -df/dq`` at rest (:func:`twin.sim.warm.tangent_stiffness`: ``2 nv`` O(N) static-force
    evaluations) and the generalised eigenproblem ``K v = lambda M v``, skipped when a Cholesky
    factorisation shows ``K`` positive definite (then every ``lambda > 0``); with conservative
    position forces
    (joint springs, gravity, buoyancy and payloads as constant forces) and positive damping the
    rest is stable iff ``K`` is positive definite (Kelvin-Tait-Chetaev; docs/physics.md Sec. 11),
    and a mode with ``lambda < 0`` grows like ``exp(sqrt(-lambda) t)`` when undamped, the
    ``growth`` reported (an upper bound: damping slows it). O(N^2) plus, on an unstable rest,
    the O(N^3) eigenproblem. Contact
    and friction forces are not conservative and applied forces (buoyancy) are not part of
    the inverse dynamics, so ``auto`` uses ``transition`` when the twin touches anything or
    carries an applied force."""
    import mujoco

    if method not in STABILITY_METHODS:
        raise ValueError(f"method must be one of {STABILITY_METHODS}, got {method!r}")
    m, d = twin.model, twin.data
    # mj_inverse leaves out applied forces (the twin's buoyancy is xfrc_applied): their
    # stiffness would be missing from K, so only the transition sees them
    applied = bool(np.any(d.xfrc_applied) or np.any(d.qfrc_applied))
    if method == "stiffness" and (applied or d.ncon > 0):
        raise ValueError("the stiffness test needs a twin free of contacts and applied forces")
    if method == "transition" or (method == "auto" and (d.ncon > 0 or applied)):
        nx = 2 * m.nv + m.na
        A = np.zeros((nx, nx))
        with twin.capture_warnings():
            mujoco.mjd_transitionFD(m, d, 1e-6, False, A, None, None, None)
        mod = np.abs(np.linalg.eigvals(A))
        grow = int(np.sum(mod > 1 + STABILITY_MARGIN))
        return Stability(stable=grow == 0, growth=float(np.max(mod)), growing_modes=grow)
    from scipy.linalg import cho_factor, eigh

    from twin.sim.warm import tangent_stiffness

    with twin.capture_warnings():
        K = tangent_stiffness(m, d)
    K = 0.5 * (K + K.T)  # symmetric at an equilibrium
    try:  # positive definite: every lambda > 0, the result below is (stable, growth 1, 0 modes)
        cho_factor(K, check_finite=True)
        return Stability(stable=True, growth=1.0, growing_modes=0, method="stiffness")
    except np.linalg.LinAlgError:
        pass
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    lam = eigh(K, M, eigvals_only=True)
    rate = np.sqrt(np.maximum(-lam, 0.0)) * m.opt.timestep  # growth exponent per step
    grow = int(np.sum(rate > math.log1p(STABILITY_MARGIN)))
    return Stability(stable=grow == 0, growth=float(np.exp(rate.max())), growing_modes=grow,
                     method="stiffness")


__all__ = ["MaxSpeed", "Mode", "RESOLUTION", "STABILITY_MARGIN", "STABILITY_METHODS",
           "STOP_PERIODS", "SUBSTEPS", "Stability", "TimedPlay", "TimedWaypoint",
           "equilibrium_stability", "judge_play", "max_speed", "phi", "phi_inverse",
           "play_timed"]
