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
"""

from __future__ import annotations

import time as _time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from twin.model.activation import check_activation
from twin.sim.contacts import ContactSummary, active_contacts, summarize
from twin.sim.twin import Twin
from twin.spec.scenario import TwinSettings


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


def contact_summary(twin: Twin) -> ContactSummary:
    """Active arm/obstacle contacts of the current ``data`` (after :meth:`Twin.forward`)."""
    return summarize(active_contacts(twin.model, twin.data))


def _result(twin: Twin, gamma, settled, steps, t0, wall0, motion) -> SettleResult:
    twin.forward()
    pos, quat = twin.segment_poses()
    return SettleResult(
        gamma=np.array(gamma, dtype=float), tip=twin.tip_position(), tip_frame=twin.tip_frame(),
        centerline=twin.node_positions(), segment_pos=pos, segment_quat=quat,
        contacts=contact_summary(twin), settled=bool(settled), steps=int(steps),
        sim_time=float(twin.time - t0), wall_s=_time.perf_counter() - wall0,
        motion=float(motion),
        kinetic_energy=float(twin.data.energy[1]),
    )


def settle(
    twin: Twin,
    gamma=None,
    *,
    max_steps: int = TwinSettings.settle_max_steps,
    tol: float = TwinSettings.settle_speed,
    patience: int = 3,
    reset: bool = True,
    on_step: Callable[[Twin, int], None] | None = None,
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

    Raises:
        TwinUnstable: the run went unstable (the message says when and what to change).
        NonPhysicalActivation: ``gamma`` gives ``zeta_hat <= 0``.
    """
    if not (isinstance(max_steps, (int, np.integer)) and max_steps >= 1):
        raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol!r}")
    wall0 = _time.perf_counter()
    g = np.array(twin.data.ctrl) if gamma is None else check_activation(twin.arm, gamma)
    if reset:
        twin.reset(g)
    else:
        twin.set_ctrl(g)
    t0 = twin.time
    if on_step is not None:
        on_step(twin, 0)
    h = twin.timestep
    L = twin.arm.length
    tau1, tau_d = twin.tau1, twin.damping_time
    cv = max(tau1, tau_d, h) / h
    ca = (max(tau1, h) / h) ** 2
    ke_max = 0.5 * twin.total_mass * (tol * L / (cv * h)) ** 2  # speed bound tol L / tau_v
    act_tol = tol * max(1.0, float(np.max(np.abs(g))))
    target = twin.clip_to_bounds(g)
    hist: deque[np.ndarray] = deque(maxlen=3)
    streak, motion, steps = 0, np.inf, 0
    for steps in range(1, max_steps + 1):
        twin.step()
        hist.append(twin.node_positions())
        if on_step is not None:
            on_step(twin, steps)
        if len(hist) < 3:
            continue
        x0, x1, x2 = hist
        d1 = float(np.max(np.abs(x2 - x1)))
        d2 = float(np.max(np.abs(x2 - 2 * x1 + x0)))
        motion = (cv * d1 + ca * d2) / L
        ok = motion <= tol and float(twin.data.energy[1]) <= ke_max
        if ok and twin.has_activation_dynamics:
            ok = float(np.max(np.abs(twin.activation() - target))) <= act_tol
        streak = streak + 1 if ok else 0
        if streak >= patience:
            return _result(twin, g, True, steps, t0, wall0, motion)
    return _result(twin, g, False, steps, t0, wall0, motion)


def play_path(twin: Twin, gammas, *, reset: bool = True, **settle_kw) -> PathResult:
    """Settle each waypoint of a quasi-static path ``gammas (K, n_gamma)`` in turn, in one
    continuous simulation (the state carries over from one waypoint to the next).

    ``reset`` starts from rest at the first waypoint; ``settle_kw`` go to :func:`settle`.
    """
    G = np.asarray(gammas, dtype=float)
    if G.ndim != 2 or G.shape[1] != twin.n_gamma:
        raise ValueError(f"gammas must have shape (K, {twin.n_gamma}), got {G.shape}")
    out = []
    for i, g in enumerate(G):
        out.append(settle(twin, g, reset=reset and i == 0, **settle_kw))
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
