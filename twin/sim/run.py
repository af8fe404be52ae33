"""Run the twin: settle one activation, play a quasi-static path, settle a batch in parallel.

Settling (docs/physics.md Sec. 9 (9.9))
---------------------------------------
The twin is released from rest in the intrinsic shape of the activation and stepped under its
loads until it is at rest again. With node positions ``x`` recorded after every step (``h`` the
timestep), ``d1 = max |x_n - x_{n-1}|`` and ``d2 = max |x_n - 2 x_{n-1} + x_{n-2}|`` estimate
``|v| h`` and ``|a| h^2``. The arm counts as settled when, for ``patience`` consecutive steps,

* velocity / acceleration: ``(tau_v / h) d1 + (tau_a / h)^2 d2 <= tol L`` with
  ``tau_v = max(tau1, tau_d, h)``, ``tau_a = max(tau1, h)``. For a mode oscillating with
  amplitude ``X`` at ``omega >= 1/tau1`` the left side is at least ``X`` (``|v| tau1 + |a| tau1^2
  >= X (|sin| + |cos|)``), so a turning point cannot pass for rest; for an overdamped mode
  creeping at rate ``1 / tau_d`` it is the remaining distance;
* energy: kinetic energy ``<= M (tol L / tau_v)^2 / 2`` (the whole arm moving at the speed
  bound);
* activation (with activation dynamics): ``|act - ctrl| <= tol`` times the activation scale.

A run that has not settled after ``max_steps`` returns ``settled = False``; an unstable one raises
:class:`~twin.sim.errors.TwinUnstable`.

Diagnosis of a run that does not settle (docs/twin.md Sec. 4)
--------------------------------------------------------------
Every step already yields the motion measure above, the tip position and ``data.ncon``; per
block of ``B`` steps the run keeps the largest motion measure, the tip's bounding box and how
often the number of contacts changed (a few array operations per step, no extra pass). The
*window* is ``W = max(200, 50 tau_v / h)`` steps, ``B = min(W, max_steps) / 20``. The result of a
run that did not settle names the cause (``cause``, ``diagnosis``, and ``more_steps``), checked in
this order:

* ``"timestep"``, large motion that does not die out: over each of the last three windows the
  tip sweeps more than ``0.1 L``, and the largest motion measure of the last window is at least
  half that of the first. The usual cause is a timestep too large for the loads (MuJoCo's
  ``discrete`` integrator is implicit in the springs only; gravity and tip loads are explicit,
  :meth:`~twin.sim.twin.Twin.load_timestep_limit`), or too little damping.
* ``"activation"``: activation dynamics still filtering (``|act - ctrl| > tol``); ``more_steps``
  from the activation time constant.
* ``"contact_chatter"``: the number of contacts changed at least 10 times, and in at least 2% of
  the steps, over the last window.
* ``"creep"``: still converging; the decay rate of the block maxima over the last half of the run
  gives ``more_steps``, the steps still needed to reach ``tol`` (a run of fewer than three blocks
  is too short to judge and says so).
* ``"stalled"``: small motion that does not decay.

**Early stop.** Once ``3 W`` steps are done, every quarter window: if the tip swept more than
``0.1 L`` in each of the last three windows and the motion is not decaying fast enough to settle
within the remaining steps (the last window's largest motion measure ``E3`` is not below the
first one's ``E1``, or ``ln(E3 / tol) / ln(E1 / E3)`` times ``2 W`` exceeds the remaining
steps), the run stops with ``settled = False``, ``stopped_early = True`` and cause
``"timestep"``: a thrashing arm does not get better by stepping on (measured: fig2b at gravity
number 50 with ``h = 2 tau1`` thrashed for all of 60000 steps; now it stops after 600).
"""

from __future__ import annotations

import math
import time as _time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from enum import StrEnum
from typing import NamedTuple

import mujoco
import numpy as np

from twin.sim.constants import constants_matter
from twin.sim.contacts import ContactSummary, active_contacts, summarize
from twin.sim.twin import Twin
from twin.sim.warm import static_equilibrium
from twin.spec.scenario import TwinSettings

# Diagnosis of runs that do not settle (module docstring).
_WINDOW_MIN = 200  # steps
_WINDOW_TAU = 50.0  # window length in tau_v: 50 tau_v damps a mode of damping time tau_v by e^50
_SWEEP = 0.1  # tip sweep per window (fraction of L) that counts as large motion
_BLOCKS = 20  # blocks per window
_MAX_BLOCKS = 4096  # then neighbouring blocks are merged (memory stays bounded)
_CHATTER_FLIPS = 10
_CHATTER_RATE = 0.02


@dataclass(frozen=True)
class SettleResult:
    """The twin at rest (or where it stopped) for one activation.

    Attributes:
        gamma: ``(n_gamma,)`` the commanded activation.
        tip: ``(3,)`` tip position, world.
        tip_frame: ``(3, 3)`` tip frame (columns ``d1 d2 d3``).
        centerline: ``(N+1, 3)`` clamp, joints, tip.
        segment_pos: ``(N, 3)`` segment origins; segment_quat: ``(N, 4)`` orientations
            ``(w, x, y, z)``.
        contacts: :class:`ContactSummary`.
        settled: whether the settle criteria were met (see module docstring).
        steps: steps taken in this run.
        sim_time: simulated time of this run (the arm's time unit).
        wall_s: wall-clock time of this run (s).
        motion: the last value of the velocity/acceleration measure divided by ``L`` (``<= tol``
            when settled).
        kinetic_energy: at the end.
        cause: why it did not settle, ``""`` when settled: ``"timestep"`` (large motion that
            does not die out, usually a timestep too large for the loads), ``"activation"``
            (activation dynamics not done), ``"contact_chatter"``, ``"creep"`` (still
            converging: more steps needed), ``"stalled"`` (small motion that does not decay);
            see the module docstring.
        diagnosis: the cause and the remedy in one or two sentences, with numbers (``""`` when
            settled).
        more_steps: for ``"creep"`` and ``"activation"``: about how many more steps it needs,
            from the observed decay rate (``None`` otherwise).
        stopped_early: the run was stopped before ``max_steps`` because it was thrashing.
        warnings: MuJoCo's warnings during the run (their text; MuJoCo writes no log file).
        warm_iterations: iterations of the static warm start (``settle(warm_start=True)``,
            :mod:`twin.sim.warm`); 0 when the run started from rest in the intrinsic shape.
        host_moving: in a host model, the host's joints still moving at the end (its own
            mechanisms: an undamped pendulum, a driven cart); they do not decide ``settled``,
            which is the arm's own motion in its mount's frame.
    """

    gamma: np.ndarray
    tip: np.ndarray
    tip_frame: np.ndarray
    centerline: np.ndarray
    segment_pos: np.ndarray
    segment_quat: np.ndarray
    contacts: ContactSummary
    settled: bool
    steps: int
    sim_time: float
    wall_s: float
    motion: float
    kinetic_energy: float
    cause: str = ""
    diagnosis: str = ""
    more_steps: int | None = None
    stopped_early: bool = False
    warnings: tuple[str, ...] = ()
    warm_iterations: int = 0
    host_moving: tuple[str, ...] = ()


@dataclass(frozen=True)
class PathResult:
    """A quasi-static path played in one continuous simulation.

    Attributes:
        waypoints: one :class:`SettleResult` per waypoint (their ``steps``/``sim_time`` are per
            waypoint).
        tips: ``(K, 3)`` settled tip positions.
        settled: all waypoints settled.
    """

    waypoints: tuple[SettleResult, ...]

    @property
    def tips(self) -> np.ndarray:
        return np.array([w.tip for w in self.waypoints])

    @property
    def settled(self) -> bool:
        return all(w.settled for w in self.waypoints)

    @property
    def diagnosis(self) -> str:
        """The first waypoint that did not settle (counted from 1, as the progress lines
        count them) and its diagnosis (``""`` if all settled)."""
        for i, w in enumerate(self.waypoints):
            if not w.settled:
                return f"waypoint {i + 1} of {len(self.waypoints)}: {w.diagnosis}"
        return ""


def contact_summary(twin: Twin) -> ContactSummary:
    """Active arm/obstacle contacts of the current ``data`` (after :meth:`Twin.forward`)."""
    return summarize(active_contacts(twin.model, twin.data))


def _result(twin: Twin, gamma, settled, steps, t0, wall0, motion, *, since, verdict=None,
            stopped_early=False, warm=0, tol=None) -> SettleResult:
    twin.forward()
    pos, quat = twin.segment_poses()
    cause, diagnosis, more = verdict if verdict is not None else ("", "", None)
    warned = twin.mujoco_warnings(since)
    if warned:
        diagnosis = (diagnosis + " " if diagnosis else "") + f"MuJoCo warned: {warned[0]}"
    # results are the arm's, in its frame (the mount's in a host: twin.sim.host)
    (tip, frame), nodes = twin.arm_tip_pose(), twin.arm_nodes()
    if twin.hosted:
        pos, quat = twin.to_arm_frame(pos), _rotate_quats(twin.arm_frame()[1].T, quat)
    return SettleResult(
        gamma=np.array(gamma, dtype=float), tip=tip, tip_frame=frame,
        centerline=nodes, segment_pos=pos, segment_quat=quat,
        contacts=contact_summary(twin), settled=bool(settled), steps=int(steps),
        sim_time=float(twin.time - t0), wall_s=_time.perf_counter() - wall0,
        motion=float(motion),
        kinetic_energy=twin.kinetic_energy(),
        cause=cause, diagnosis=diagnosis, more_steps=more, stopped_early=bool(stopped_early),
        warnings=warned, warm_iterations=int(warm), host_moving=_host_moving(twin, tol),
    )


def _host_moving(twin: Twin, tol: float | None) -> tuple[str, ...]:
    """The host's joints still moving at the end of a settle, faster than the settle's own
    speed bound ``tol L / tau_v`` (slides; ``tol / tau_v`` for rotations)."""
    if not twin.hosted or tol is None:
        return ()
    h = twin.timestep
    tau_v = max(twin.tau1, twin.damping_time, h)
    return twin.host_motion(tol * twin.arm.length / tau_v, tol / tau_v)


def _rotate_quats(R: np.ndarray, quat: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    out = np.empty_like(quat)
    for i, qi in enumerate(quat):
        mujoco.mju_mulQuat(out[i], q, qi)
    return out


def settle(
    twin: Twin,
    gamma=None,
    *,
    max_steps: int = TwinSettings.settle_max_steps,
    tol: float = TwinSettings.settle_speed,
    patience: int = 3,
    reset: bool = True,
    on_step: Callable[[Twin, int], None] | None = None,
    warm_start: bool = False,
) -> SettleResult:
    """Settle the twin at activation ``gamma (n_gamma,)`` (default: its current ``ctrl``).

    Args:
        twin: the twin (its state is advanced).
        gamma: commanded activation, written to ``data.ctrl``.
        max_steps: give up (``settled = False``) after this many steps (default: ``[twin]
            settle_max_steps``).
        tol: settle tolerance as a fraction of ``L`` (see module docstring; default ``[twin]
            settle_speed``).
        patience: consecutive steps the criteria must hold.
        reset: start from rest in the intrinsic shape of ``gamma`` (``True``), or continue from
            the current state (``False``, as in :func:`play_path`).
        on_step: called as ``on_step(twin, k)`` once the activation is applied (``k = 0``) and
            after every step ``k = 1, 2, ...`` (e.g. a recorder). It must not change the state
            (``qpos``, ``qvel``, ``act``, ``ctrl``); it may call ``twin.forward()``.
        warm_start: with ``reset``, start from the chain's static equilibrium
            (:func:`twin.sim.warm.static_equilibrium`) instead of the intrinsic shape, so the
            steps only confirm rest (~5 instead of ~32 at ``N = 40``). Only in a model where no
            constraint can become active (no obstacles); otherwise, or if that iteration does
            not converge, the run starts from the intrinsic shape as without it. The settled
            state agrees with the cold start's within the settle tolerance.

    A reset of a model whose stepping cannot read ``mj_setConst``'s constants skips that call
    (:mod:`twin.sim.constants`; bitwise the same run, ~6 ms less at ``N = 40``).

    Returns:
        :class:`SettleResult`. If it did not settle, ``cause``, ``diagnosis`` and
        ``more_steps`` say why and what to change; a thrashing run stops before ``max_steps``
        (``stopped_early``; module docstring). MuJoCo's warnings are in ``warnings``.

    Raises:
        TwinUnstable: the run went unstable (the message says when and what to change).
        NonPhysicalActivation: ``gamma`` gives ``zeta_hat <= 0``.
    """
    if not (isinstance(max_steps, (int, np.integer)) and max_steps >= 1):
        raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol!r}")
    wall0 = _time.perf_counter()
    g = np.array(twin.ctrl) if gamma is None else twin.check_bounds(gamma)
    # MuJoCo's warnings of the whole run go to the twin, not to MUJOCO_LOG.TXT (errors.py),
    # and from there into the result.
    with twin.capture_warnings():
        return _settle(twin, g, max_steps, tol, patience, reset, on_step, wall0, warm_start)


def reset_twin(twin: Twin, gamma, *, warm_start: bool = False) -> int:
    """Reset ``twin`` to rest in the intrinsic shape of ``gamma (n_gamma,)`` and, with
    ``warm_start`` in a model where no constraint can become active, move it to the chain's
    static equilibrium (:func:`twin.sim.warm.static_equilibrium`). Returns the warm start's
    iterations, 0 when it started cold (not asked for, a model with constraints, or the
    iteration refused: the state is then the intrinsic shape's, bit for bit). What
    :func:`settle` does on ``reset``, and what ``twin replay`` does at a recorded reset
    (deterministic: the same decision and the same state).

    After an equilibrium found, only the state (``qpos``, ``qvel``, ``ctrl``, ``act``) is
    current: the reset's ``mj_forward`` is skipped, since the iteration computes its own
    kinematics and the next step or ``mj_forward`` recomputes everything from the state (the
    same bits: tested); it was one of the settle's seven ``mj_forward`` passes, each
    factorising the chain's dense mass matrix (twice under the discrete integrator). A refused
    warm start leaves the data consistent (:func:`static_equilibrium` restores them)."""
    free = not constants_matter(twin.model)
    warm = warm_start and free
    twin.reset(gamma, set_const=not free, forward=not warm)
    return (static_equilibrium(twin) or 0) if warm else 0


def _settle(twin, g, max_steps, tol, patience, reset, on_step, wall0, warm_start):
    warm = 0
    if reset:
        warm = reset_twin(twin, g, warm_start=warm_start)
        if warm and on_step is not None:  # a hook sees consistent data; the steps
            twin.forward()  # recompute it anyway (the same run either way: tested)
    else:
        twin.set_ctrl(g)
    since = twin.warning_mark()
    t0 = twin.time
    if on_step is not None:
        on_step(twin, 0)
    h = twin.timestep
    L = twin.arm.length
    tau1, tau_d = twin.tau1, twin.damping_time
    cv = max(tau1, tau_d, h) / h
    ca = (max(tau1, h) / h) ** 2
    # speed bound tol L / tau_v on the arm's own mass (a host's bodies are judged apart)
    ke_max = 0.5 * twin.arm_mass * (tol * L / (cv * h)) ** 2
    act_tol = tol * max(1.0, float(np.max(np.abs(g))))
    target = twin.clip_to_bounds(g)
    window = max(_WINDOW_MIN, math.ceil(_WINDOW_TAU * cv))
    watch = _Watch(window, max_steps)
    hist: deque[np.ndarray] = deque(maxlen=3)
    streak, motion, steps = 0, np.inf, 0
    # the arm's own motion: in a host, in the mount's frame (a carriage or a pendulum that
    # carries the arm is the host's mechanism, reported apart: SettleResult.host_moving)
    nodes = twin.arm_nodes
    for steps in range(1, max_steps + 1):
        twin.step()
        hist.append(nodes())
        if on_step is not None:
            on_step(twin, steps)
        if len(hist) < 3:
            continue
        x0, x1, x2 = hist
        d1 = float(np.max(np.abs(x2 - x1)))
        d2 = float(np.max(np.abs(x2 - 2 * x1 + x0)))
        motion = (cv * d1 + ca * d2) / L
        ok = motion <= tol and twin.kinetic_energy() <= ke_max
        if ok and twin.has_activation_dynamics:
            ok = float(np.max(np.abs(twin.activation() - target))) <= act_tol
        streak = streak + 1 if ok else 0
        if streak >= patience:
            return _result(twin, g, True, steps, t0, wall0, motion, since=since, warm=warm,
                           tol=tol)
        # the early-stop test every 5 blocks (a quarter window): ~1 us per step
        if (watch.add(steps, motion, x2[-1], twin.data.ncon) and steps >= 3 * window
                and len(watch.ends) % 5 == 0):
            thrash = watch.thrashing(L, tol, max_steps - steps)
            if thrash is not None:
                verdict = _diagnose(twin, watch, steps, motion, tol, act_tol, target, thrash)
                return _result(twin, g, False, steps, t0, wall0, motion, since=since,
                               verdict=verdict, stopped_early=True, warm=warm, tol=tol)
    thrash = watch.thrashing(L, tol, None)
    verdict = _diagnose(twin, watch, steps, motion, tol, act_tol, target, thrash)
    return _result(twin, g, False, steps, t0, wall0, motion, since=since, verdict=verdict,
                   warm=warm, tol=tol)


class _Watch:
    """What a run that does not settle is diagnosed from (module docstring): per block of steps
    the largest motion measure, the tip's bounding box and the changes of the contact count.
    Constant work per step; at most ``_MAX_BLOCKS`` blocks (neighbours are merged)."""

    def __init__(self, window: int, max_steps: int):
        self.window = window
        self.block = max(1, min(window, max_steps) // _BLOCKS)
        self.ends: list[int] = []
        self.peaks: list[float] = []
        self.boxes: list[np.ndarray] = []  # (2, 3) tip min, max
        self.flips: list[int] = []
        self.ncon: int | None = None
        self._open()

    def _open(self) -> None:
        self.n, self.peak, self.nflips = 0, 0.0, 0
        self.lo, self.hi = [math.inf] * 3, [-math.inf] * 3

    def add(self, step: int, motion: float, tip: np.ndarray, ncon: int) -> bool:
        """Record one step; ``True`` when it closed a block. Plain Python on floats: cheaper
        than numpy calls on a 3-vector (~2 us per step in all)."""
        if motion > self.peak:
            self.peak = motion
        lo, hi = self.lo, self.hi
        for i, x in enumerate(tip.tolist()):
            if x < lo[i]:
                lo[i] = x
            if x > hi[i]:
                hi[i] = x
        if ncon != self.ncon:
            self.nflips += self.ncon is not None
            self.ncon = ncon
        self.n += 1
        if self.n < self.block:
            return False
        self.ends.append(step)
        self.peaks.append(self.peak)
        self.boxes.append(np.array([lo, hi]))
        self.flips.append(self.nflips)
        self._open()
        if len(self.ends) > _MAX_BLOCKS:  # merge pairs: twice the block length
            self.ends = _pairs(self.ends, lambda a, b: b)
            self.peaks = _pairs(self.peaks, max)
            self.boxes = _pairs(self.boxes, lambda a, b: np.stack([np.minimum(a[0], b[0]),
                                                                   np.maximum(a[1], b[1])]))
            self.flips = _pairs(self.flips, lambda a, b: a + b)
            self.block *= 2
        return True

    def since(self, steps: int) -> slice:
        """The blocks that end within the last ``steps`` recorded steps."""
        if not self.ends:
            return slice(0, 0)
        first = int(np.searchsorted(np.asarray(self.ends), self.ends[-1] - steps, side="right"))
        return slice(first, len(self.ends))

    def thrashing(self, L: float, tol: float, remaining: int | None):
        """``(sweep / L, E1, E3, span)`` if the last three windows (or, for a shorter run, its
        thirds) show large motion that does not die out (module docstring), else ``None``.
        ``remaining``: steps left (early stop), ``None`` at the end of the run."""
        span = min(3 * self.window, self.ends[-1] - self.ends[0] + self.block) if self.ends else 0
        sel = self.since(span)
        ends = np.asarray(self.ends[sel])
        if len(ends) < 3:
            return None
        part = np.minimum((3 * (ends - ends[0]) // max(ends[-1] - ends[0] + 1, 1)), 2)
        peaks, boxes = np.asarray(self.peaks[sel]), np.asarray(self.boxes[sel])
        E, sweep = np.zeros(3), np.zeros(3)
        for i in range(3):
            mine = part == i
            if not np.any(mine):
                return None
            E[i] = peaks[mine].max()
            sweep[i] = float(np.max(boxes[mine, 1].max(axis=0) - boxes[mine, 0].min(axis=0)))
        if sweep.min() < _SWEEP * L:
            return None
        if remaining is None:
            slow = E[2] >= 0.5 * E[0]
        else:
            rate = math.log(E[0] / E[2]) / (2 * span / 3) if E[2] < E[0] else 0.0
            slow = rate <= 0.0 or math.log(max(E[2], tol) / tol) / rate > remaining
        return (float(sweep.min()) / L, float(E[0]), float(E[2]), int(span)) if slow else None


def _pairs(items: list, join) -> list:
    """Neighbouring pairs joined (``join(a, b)``), an odd last item kept."""
    k = len(items) // 2 * 2
    return [join(items[i], items[i + 1]) for i in range(0, k, 2)] + items[k:]


class SettleCause(StrEnum):
    """Why a run did not settle (module docstring); the values are ``SettleResult.cause`` and
    the JSON's strings (``""``: it settled)."""

    SETTLED = ""
    TIMESTEP = "timestep"
    ACTIVATION = "activation"
    CONTACT_CHATTER = "contact_chatter"
    CREEP = "creep"
    STALLED = "stalled"


class Diagnosis(NamedTuple):
    """Why a run did not settle: the cause, the cause and remedy in words with numbers, and
    for ``creep`` and ``activation`` about how many more steps it needs."""

    cause: SettleCause
    diagnosis: str
    more_steps: int | None


def _diagnose(twin: Twin, watch: _Watch, steps, motion, tol, act_tol, target,
              thrash) -> Diagnosis:
    """The :class:`Diagnosis` of a run that did not settle after ``steps`` (module
    docstring)."""
    C = SettleCause
    h, tau1, tau_d = twin.timestep, twin.tau1, twin.damping_time
    now = f"h = {h:.3g} = {h / tau1:.3g} tau1, tau1 = {tau1:.3g}, damping tau_d = {tau_d:.3g}"
    limit = twin.load_timestep_limit()
    if thrash is not None:
        sweep, E1, E3, span = thrash
        trend = ("does not decay" if E3 >= E1 else f"decays too slowly to settle (its largest "
                 f"motion fell only {E1 / E3:.3g}-fold over {2 * span // 3} steps)")
        if h > 0.5 * limit:
            fix = (f"the timestep is too large for these loads (now {now}): reduce it below "
                   f"about {0.5 * limit:.3g} = {0.5 * limit / tau1:.2g} tau1 (half the explicit "
                   f"limit 2 / omega_load of gravity and tip loads) or raise the damping")
        else:
            fix = (f"too little damping for these loads ({now}): raise the damping or check "
                   "the loads (near buckling?)")
        return Diagnosis(C.TIMESTEP, f"large motion that {trend}: the tip sweeps {sweep:.2g} L "
                         f"in each of the last {span} steps (motion measure {E3:.2g} L); {fix}",
                         None)
    if twin.has_activation_dynamics:
        gap = float(np.max(np.abs(twin.activation() - target)))
        if gap > act_tol:
            tau_a = float(twin.params.activation_timeconst)
            more = math.ceil(tau_a * math.log(gap / act_tol) / h)
            return Diagnosis(C.ACTIVATION, f"activation dynamics not done: |act - ctrl| = "
                             f"{gap:.3g} > {act_tol:.3g} with activation_timeconst {tau_a:.3g}; "
                             f"about {more} more steps (raise max_steps) or a shorter activation "
                             "time constant", more)
    if len(watch.ends) < 3:  # a decay rate needs 3 blocks (the measure needs 3 positions)
        return Diagnosis(C.CREEP, f"stopped after {steps} steps, too few to judge the motion: "
                         "raise max_steps", None)
    last = watch.since(watch.window)
    flips = int(np.sum(watch.flips[last]))
    covered = watch.ends[-1] - watch.ends[last.start] + watch.block
    if flips >= _CHATTER_FLIPS and flips >= _CHATTER_RATE * covered:
        ct = float(twin.params.contact_timeconst or 2 * h)
        return Diagnosis(C.CONTACT_CHATTER, f"contact chatter: the number of contacts changed "
                         f"{flips} times in the last {covered} steps ({now}): reduce the timestep "
                         f"or soften the contact (contact_timeconst, now {ct:.3g}; "
                         "contact_solimp)", None)
    more = _more_steps(watch, motion, tol)
    if more is not None:
        return Diagnosis(C.CREEP, f"still converging: motion {motion:.2g} L > tol {tol:.2g} L, "
                         f"decaying steadily; about {more} more steps needed (raise max_steps, "
                         f"now {steps})", more)
    fix = "reduce the timestep" if h > 0.5 * limit else "raise the damping"
    return Diagnosis(C.STALLED, f"not converging: motion stays near {motion:.2g} L (tol "
                     f"{tol:.2g} L) without decaying ({now}): {fix}, or check the loads (near "
                     "buckling?)", None)


def _more_steps(watch: _Watch, motion: float, tol: float) -> int | None:
    """Steps still needed to bring ``motion`` down to ``tol`` at the decay rate of the block
    maxima over the last half of the run (``None`` if they do not decay)."""
    n = len(watch.ends)
    if n < 3 or not (motion > 0 and np.isfinite(motion)):
        return None
    sel = slice(n - max(3, n // 2), n)
    x = np.asarray(watch.ends[sel], dtype=float)
    y = np.log(np.maximum(np.asarray(watch.peaks[sel]), 1e-300))
    slope = float(np.polyfit(x, y, 1)[0])
    if not slope < 0:
        return None
    return max(1, math.ceil(math.log(max(motion, tol) / tol) / -slope))


def play_path(twin: Twin, gammas, *, reset: bool = True, warm_start: bool = False,
              **settle_kw) -> PathResult:
    """Settle each waypoint of a quasi-static path ``gammas (K, n_gamma)`` in turn, in one
    continuous simulation (the state carries over from one waypoint to the next).

    ``reset`` starts from rest at the first waypoint, ``warm_start`` from its static
    equilibrium there (:func:`settle`); ``settle_kw`` go to :func:`settle`.
    """
    G = np.asarray(gammas, dtype=float)
    if G.ndim != 2 or G.shape[1] != twin.n_gamma:
        raise ValueError(f"gammas must have shape (K, {twin.n_gamma}), got {G.shape}")
    out = []
    for i, g in enumerate(G):
        first = reset and i == 0
        out.append(settle(twin, g, reset=first, warm_start=warm_start and first, **settle_kw))
    return PathResult(waypoints=tuple(out))


def settle_batch(twin: Twin, gammas, *, nthread: int = 2, **settle_kw) -> list[SettleResult]:
    """Settle many activations ``gammas (B, n_gamma)``, each from rest, on ``nthread`` threads.

    Each thread runs :func:`settle` (``reset=True``) on its own clone of ``twin`` (a copy of the
    model and its own data) over a contiguous block of the batch; MuJoCo releases the GIL while
    it steps. The results are bitwise identical to ``[settle(twin, g) for g in gammas]``
    (checked by the tests). ``twin`` itself is not stepped.
    """
    G = np.asarray(gammas, dtype=float)
    if G.ndim != 2 or G.shape[1] != twin.n_gamma:
        raise ValueError(f"gammas must have shape (B, {twin.n_gamma}), got {G.shape}")
    if not (isinstance(nthread, (int, np.integer)) and nthread >= 1):
        raise ValueError(f"nthread must be an integer >= 1, got {nthread!r}")
    settle_kw.pop("reset", None)
    nthread = min(int(nthread), len(G)) or 1
    blocks = np.array_split(np.arange(len(G)), nthread)

    def work(idx):
        clone = twin.clone()
        return [settle(clone, G[i], **settle_kw) for i in idx]

    if nthread == 1:
        return work(blocks[0])
    with ThreadPoolExecutor(max_workers=nthread) as ex:
        parts = list(ex.map(work, blocks))
    return [r for part in parts for r in part]
