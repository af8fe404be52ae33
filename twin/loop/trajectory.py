"""Activation trajectories in physical time (``twin validate --duration T --feedforward``):
the quasi-static play of a path and a feedforward that moves the arm fast and still arrives.

docs/physics.md Sec. 11.1. A :class:`Trajectory` is a library object: the times, the
activation at every step, and the expected pose (tip) at every step; :func:`play` runs one on the
physical twin (the activation driving the springs' rest, (11.5)) and returns the
:class:`Response`. A closed-loop controller plays the same object (its ``activations`` at its
``times``, :meth:`Trajectory.activation_at`).

Both trajectories move the activation along the certified path, ``gamma(t) = Gamma(v(t))``:
``Gamma`` the monotone cubic (PCHIP) interpolant of the waypoints' activations in the waypoint
index, continued linearly past the ends (only the feedforward goes there, and only as far as the
activation bounds allow), ``v(t)`` the **commanded** path parameter. The expected pose is the
quasi-static pose at the **expected** path parameter ``p(t)``.

* quasi-static (11.6): ``v = p = (K - 1) phi(t / T)``, the minimum-jerk law.
* feedforward (11.9): the inverse of the arm's first bending mode along the path,
  ``v = p + (2 zeta1 / omega1) p' + p'' / omega1^2``, with ``omega1, zeta1`` the slowest
  oscillatory pole of the linearised twin at the goal (:func:`first_mode`: MuJoCo's
  ``mjd_transitionFD``, so inertia, payload, Kelvin-Voigt damping, the step's own damping,
  drag and gravity are all in it), and ``p`` a rest-to-rest polynomial time law chosen so that
  ``v`` never leaves the activation bounds (:func:`feedforward_law`).
* learned (11.12-11.14, :func:`learn_command`): that command corrected on the twin by
  iterative learning control on a lifted model measured on the twin, each step minimising the
  verdict's own measure with a line search on the twin, within the bounds (Sec. 11.2).
* below the start, where the path begins on a bound, the path's mirror brakes the arm by
  bending it the other way (11.15, :class:`PathActivation`); :func:`minimum_time` is the first
  mode's bang-bang bound for a bounded command (11.16).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

from twin.sim import Twin, TwinParams, settle
from twin.sim.params import physical_params, physical_timestep, time_scale
from twin.sim.rest import rest_configuration
from twin.spec.arm import Arm

#: Rest configurations computed per unit of the path parameter; in between, the springs' rest
#: is a cubic spline through them (docs/physics.md (11.6); rest_configuration is the costly part).
SUBSTEPS = 4
#: How far past either end of the path the feedforward may command, in path lengths (the
#: activation bounds may stop it sooner).
OVERSHOOT = 3.0
#: The program's first range of the command with the brake (:func:`feedforward_trajectory`,
#: (11.15)), path fractions: two path lengths below the start, one past the goal (measured on
#: si_octopus_water, N = 20, T = 0.29-0.324 s: the best or as good as the best of four
#: ranges, scripts/octopus_search.py).
BRAKE_ROOM = (-2.0, 2.0)
#: Knots of the feedforward's command on [0, T] (:func:`optimal_command`).
KNOTS = 60
#: Learning iterations on the twin (:func:`learn_feedforward`).
ITERATIONS = 2
#: The learning fits the mode to the response up to this many periods after the end.
FIT_PERIODS = 0.5
#: Iterative learning of the command on the twin (:func:`learn_command`, (11.12)-(11.14)):
#: plays after the lifted model's, the learning gain (halved along a step that does not help),
#: the Tikhonov regularisation relative to the lifted model's gain (:func:`verdict_step`: per
#: row; small steps, where the lifted model holds: measured on held_out_two_ring_water)
ILC_ITERATIONS = 20
ILC_GAIN = 1.0
ILC_REGULARISATION = 3.0
#: hats of the learned correction over [0, T], and the probe that measures the lifted model
#: (path fractions of the command)
ILC_BASIS = 12
ILC_PROBE = 0.05
#: what each learning step minimises on the lifted model: the verdict's largest measure
#: (:func:`verdict_step`, (11.14)) or the weighted RMS error (:func:`command_step`, (11.12))
ILC_OBJECTIVE = "verdict"


def phi(x):
    """The minimum-jerk time law ``10 x^3 - 15 x^4 + 6 x^5`` on ``[0, 1]`` (11.6)."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x * x)


def phi_inverse(y) -> np.ndarray:
    """``x`` with ``phi(x) = y`` by bisection (``phi`` is increasing on ``[0, 1]``; exact at
    the ends, to ~``eps^(1/3)`` next to them where ``phi`` is flat to third order)."""
    y = np.clip(np.asarray(y, dtype=float), 0.0, 1.0)
    if y.ndim == 0:
        return phi_inverse(y[None])[0]
    lo, hi = np.zeros_like(y), np.ones_like(y)
    for _ in range(60):
        mid = (lo + hi) / 2
        below = phi(mid) < y
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return np.where(y >= 1.0, 1.0, np.where(y <= 0.0, 0.0, (lo + hi) / 2))


# ---------------------------------------------------------------------------------------------
# the path's activation Gamma(v), continued past its ends


def _bounds(params: TwinParams, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The activation bounds ``(lo, hi)``, each ``(m,)`` (infinite when unbounded)."""
    b = params.bounds(m)
    return b if b is not None else (np.full(m, -np.inf), np.full(m, np.inf))


class PathActivation:
    """``Gamma(v)``: the PCHIP of the waypoints' activations ``G (K, m)`` in the waypoint index
    ``v`` on ``[0, K - 1]``, continued along its end tangents outside (``C^1``), and the range
    ``[v_lo, v_hi]`` of ``v`` on which it stays within the bounds ``[lo, hi]`` (at most
    :data:`OVERSHOOT` path lengths past either end).

    With ``rings`` (the arm's ``ring_slices``) and no room before the start along the tangent
    (``v_lo = 0``: the start on a bound), ``v < 0`` is the path's **mirror** instead
    (docs/physics.md (11.15)): per ring ``2 G_0 - Gamma(-v)`` plus the one value on every sector
    of the ring that brings it back within the upper bound (a ring's common value moves only
    its stretch and twist, not its bending, (11.11)), so the bending is the start's minus the
    path's change at ``-v``: the arm bends the other way, which brakes it where letting the
    sectors go cannot (the paths start on the bound ``gamma_max = 0``). ``v_brake <= 0``: how
    far below the start that stays within the bounds (at most :data:`OVERSHOOT` path lengths;
    ``v_lo`` without the mirror)."""

    def __init__(self, G, lo, hi, rings=None):
        self.G = np.asarray(G, dtype=float)
        K = len(self.G)
        self.interp = PchipInterpolator(np.arange(K), self.G, axis=0)
        d = self.interp.derivative()
        self.slope0, self.slope1 = d(0.0), d(K - 1.0)
        self.lo, self.hi = lo, hi
        self.v_lo = -self._room(self.G[0], -self.slope0, OVERSHOOT * (K - 1))
        self.v_hi = K - 1 + self._room(self.G[-1], self.slope1, OVERSHOOT * (K - 1))
        #: past ``v_hi`` some sectors are held at their bound (the clip) while the others
        #: go on along the tangent, up to ``v_max`` (all held, or the cap): still more bending,
        #: within the bounds, which the learning (11.12) may use
        self.v_max = K - 1 + self._room(self.G[-1], self.slope1, OVERSHOOT * (K - 1), max)
        # the mirror only where the tangent has no room before the start (on a bound)
        self.rings = None if rings is None or self.v_lo < 0 else tuple(rings)
        self.v_brake = self.v_lo if self.rings is None else \
            -self._mirror_room(OVERSHOOT * (K - 1))

    def _room(self, g, slope, cap: float, first=min) -> float:
        """How far ``g + w slope`` stays within the bounds for ``w >= 0`` (at most ``cap``):
        every component (``first = min``) or any (``max``)."""
        reach = [cap if si == 0 else (hi - gi) / si if si > 0 else (lo - gi) / si
                 for gi, si, lo, hi in zip(g, slope, self.lo, self.hi, strict=True)]
        return max(min(first(reach), cap), 0.0)

    def _mirror(self, w) -> np.ndarray:
        """The mirror at ``v = -w`` (``w >= 0``), before any clip: per ring ``2 G_0 -
        Gamma(w)`` shifted down by one value until no sector is above its upper bound."""
        x = 2 * self.G[0] - self._path(np.asarray(w, dtype=float))
        for sl in self.rings:
            over = np.max(x[..., sl] - self.hi[sl], axis=-1)
            x[..., sl] -= np.maximum(over, 0.0)[..., None]
        return x

    def _mirror_room(self, cap: float) -> float:
        """The largest ``w <= cap`` up to which the mirror stays within the lower bounds (the
        upper ones hold by construction): sampled, then bisected."""
        def inside(w):
            return bool(np.all(self._mirror(np.array([w]))[0] >= self.lo - 1e-12))

        if not inside(0.0):
            return 0.0
        grid = np.linspace(0.0, cap, 257)
        ok = np.all(self._mirror(grid) >= self.lo - 1e-12, axis=1)
        bad = np.flatnonzero(~ok)
        if bad.size == 0:
            return float(cap)
        a, b = float(grid[bad[0] - 1]), float(grid[bad[0]])
        for _ in range(50):
            a, b = ((a + b) / 2, b) if inside((a + b) / 2) else (a, (a + b) / 2)
        return a

    def _path(self, v) -> np.ndarray:
        K = len(self.G)
        inside = self.interp(np.clip(v, 0.0, K - 1.0))
        before = self.G[0] + np.multiply.outer(v, self.slope0)
        after = self.G[-1] + np.multiply.outer(v - (K - 1), self.slope1)
        out = np.where((v < 0)[..., None], before, np.where((v > K - 1)[..., None], after,
                                                             inside))
        # PCHIP stays within the bounds; past v_hi the clip holds the sectors at their bounds
        return np.clip(out, self.lo, self.hi)

    def __call__(self, v) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        out = self._path(v)
        if self.rings is not None and np.any(v < 0):
            below = v < 0
            out = np.where(below[..., None], self._mirror(np.where(below, -v, 0.0)), out)
        return np.clip(out, self.lo, self.hi)


def decoupled(arm: Arm, g_bend: np.ndarray, g_mean: np.ndarray, lo, hi) -> np.ndarray:
    """Activations ``(n, m)`` with the bending of ``g_bend`` and, as far as the bounds allow,
    each ring's mean of ``g_mean`` (docs/physics.md (11.11)): adding one value to every sector
    of a ring (equally spaced sectors) changes only its Fourier mean ``a0``, i.e. the stretch
    and twist, not the bending ``a1, b1``. The feedforward drives the slow bending ahead of the
    pose (``g_bend = Gamma(v)``) while the fast twist and stretch, which follow their rest at
    once, stay with the expected pose (``g_mean = Gamma(p)``); a ring whose shift would leave
    the bounds is shifted only as far as they allow."""
    out = np.array(g_bend, dtype=float)
    for sl in arm.ring_slices:
        gb = out[:, sl]
        delta = np.mean(np.asarray(g_mean)[:, sl], axis=1) - np.mean(gb, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(delta[:, None] > 0, (hi[sl] - gb) / delta[:, None],
                            np.where(delta[:, None] < 0, (lo[sl] - gb) / delta[:, None],
                                     np.inf))
        lam = np.clip(np.min(room, axis=1), 0.0, 1.0)
        out[:, sl] = np.clip(gb + (lam * delta)[:, None], lo[sl], hi[sl])
    return out


# ---------------------------------------------------------------------------------------------
# the arm's first mode


@dataclass(frozen=True)
class Mode:
    """The slowest oscillatory pole of the linearised physical twin at rest: angular frequency
    ``omega`` (rad per time unit) and damping ratio ``zeta`` (docs/physics.md (11.9))."""

    omega: float
    zeta: float
    method: str = "transition"

    @property
    def period(self) -> float:
        return 2 * math.pi / self.omega

    def to_dict(self) -> dict:
        return {"omega": self.omega, "zeta": self.zeta, "period": self.period,
                "method": self.method}


def start_at_rest(arm: Arm, params: TwinParams, phys: TwinParams, g0: np.ndarray,
                  settle_kw: dict) -> Twin:
    """The physical twin at rest in the quasi-static (loaded) equilibrium of ``g0``: settled
    with the statics damping, the state copied over (same build, same layout), driven by the
    springs (docs/physics.md (11.5))."""
    statics = Twin(arm, params, g0)
    res = settle(statics, g0, **settle_kw)
    if not res.settled:
        raise RuntimeError(f"the path's first waypoint does not settle: {res.diagnosis}")
    tw = Twin(arm, phys, g0)
    tw.data.qpos[:] = statics.data.qpos
    tw.data.qvel[:] = 0.0
    tw.forward()
    tw.drive_by_springs(True)
    return tw


def first_mode(arm: Arm, params: TwinParams, gamma, settle_kw: dict | None = None) -> Mode:
    """:class:`Mode` of the physical twin (:func:`twin.sim.params.physical_params`) at rest in
    the loaded equilibrium of ``gamma``: the eigenvalues ``mu`` of one step's linearised
    transition (``mjd_transitionFD``, ``2 nv`` steps), mapped to continuous poles
    ``s = log(mu) / h``; the oscillatory one of least ``|s|`` gives ``omega = |s|``,
    ``zeta = -Re s / |s|``. Everything the twin does enters: inertia and payload, the
    Kelvin-Voigt and the step's damping, drag, gravity and buoyancy."""
    import mujoco

    g = np.asarray(gamma, dtype=float)
    tw = start_at_rest(arm, params, physical_params(arm, params), g, dict(settle_kw or {}))
    m, d = tw.model, tw.data
    nx = 2 * m.nv + m.na
    A = np.zeros((nx, nx))
    with tw.capture_warnings():
        mujoco.mjd_transitionFD(m, d, 1e-6, False, A, None, None, None)
    mu = np.linalg.eigvals(A).astype(complex)
    s = np.log(mu[np.abs(mu) > 0]) / tw.timestep
    osc = s[s.imag > 1e-9 * np.abs(s)]
    if osc.size == 0:
        raise RuntimeError("the linearised twin has no oscillatory mode")
    z = osc[np.argmin(np.abs(osc))]
    return Mode(omega=float(abs(z)), zeta=float(-z.real / abs(z)))


# ---------------------------------------------------------------------------------------------
# trajectories


@dataclass(frozen=True, eq=False)  # arrays: compare by identity
class Trajectory:
    """An activation trajectory on the twin's physical timestep (docs/physics.md Sec. 11.1).

    ``times (n + 1,)``: ``k h``; ``activations (n + 1, m)``: the activation applied during the
    step that ends at ``times[k]`` (``[0]`` the start, at rest); ``expected_tips (n + 1, 3)``:
    the pose the arm should have then (the quasi-static tips at ``expected``, PCHIP in the
    waypoint index between the waypoints); ``commanded``/``expected`` ``(n + 1,)``: the path
    parameters ``v(t)`` and ``p(t)``; ``waypoint_times (K,)``: when ``p`` passes each
    waypoint. ``duration`` the motion's ``T``; after it the activation is the goal's (the stop
    window). Frozen; the arrays are not copied."""

    times: np.ndarray
    activations: np.ndarray
    expected_tips: np.ndarray
    commanded: np.ndarray
    expected: np.ndarray
    waypoint_times: np.ndarray
    gammas: np.ndarray  # (K, m) the path's activations
    duration: float
    timestep: float
    method: str  # "quasi_static" or "feedforward"
    mode: Mode | None = None
    within_bounds: bool = True  # the commanded v stayed where Gamma is within the bounds
    knots: np.ndarray | None = None  # the feedforward's command at its knots (path fraction)
    iteration: int = 0  # the learning iteration it comes from (learn_feedforward)
    #: the plays of the command's learning on the twin (learn_command), empty without it
    learning: tuple = ()
    #: the range ``(lo, hi)`` of the command (path fractions) the program of 11.1 found it in
    #: (below 0: the brake, (11.15)); the learning's starts there too; ``None``: no command
    room: tuple | None = None

    def activation_at(self, t: float) -> np.ndarray:
        """The activation at time ``t`` (linear between steps, the goal's after the end)."""
        return np.array([np.interp(t, self.times, a) for a in self.activations.T])

    def to_dict(self) -> dict:
        """The summary (not the arrays): the ``"trajectory"`` object of ``--json``."""
        return {"method": self.method, "duration": self.duration, "timestep": self.timestep,
                "steps": len(self.times) - 1, "mode": None if self.mode is None
                else self.mode.to_dict(),
                "commanded_range": [float(self.commanded.min()), float(self.commanded.max())],
                "activation_range": [self.activations.min(axis=0).tolist(),
                                     self.activations.max(axis=0).tolist()],
                "within_bounds": self.within_bounds, "iteration": self.iteration,
                "learning": [p.to_dict() for p in self.learning]}


def _steps(arm: Arm, params: TwinParams, duration: float, stop: float) -> tuple[float, int]:
    h = physical_timestep(arm, params)
    return h, int(math.ceil((duration + stop) / h))


def _build(arm, params, G, Q, duration, stop, v, p, t_pass, method, mode=None,
           within=True) -> Trajectory:
    G = np.asarray(G, dtype=float)
    K = len(G)
    h, n = _steps(arm, params, duration, stop)
    bounds = _bounds(params, G.shape[1])
    gam = PathActivation(G, *bounds, arm.ring_slices)
    acts = gam(v) if method == "quasi_static" else decoupled(arm, gam(v), gam(p), *bounds)
    tips = PchipInterpolator(np.arange(K), np.asarray(Q, dtype=float), axis=0)
    within = within and bool(np.all(v >= min(gam.v_lo, gam.v_brake) - 1e-9)
                             and np.all(v <= max(gam.v_hi, gam.v_max) + 1e-9))
    return Trajectory(times=h * np.arange(n + 1), activations=acts,
                      expected_tips=tips(np.clip(p, 0, K - 1)), commanded=v, expected=p,
                      waypoint_times=np.asarray(t_pass, float), gammas=G,
                      duration=float(duration), timestep=h, method=method, mode=mode,
                      within_bounds=within)


def quasi_static_trajectory(arm: Arm, params: TwinParams, G, Q, duration: float,
                            stop: float) -> Trajectory:
    """The quasi-static play (11.6): ``v = p = (K - 1) phi(t / T)``; ``Q (K, 3)`` the
    waypoints' quasi-static tips, ``stop`` the time after ``T`` to hold the goal."""
    K = len(G)
    h, n = _steps(arm, params, duration, stop)
    k = np.arange(n + 1)
    v = (K - 1) * phi(np.minimum(k * h, duration) / duration)
    t_pass = duration * phi_inverse(np.arange(K) / (K - 1))
    return _build(arm, params, G, Q, duration, stop, v, v, t_pass, "quasi_static")


def _first_order_hold(mode: Mode, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exact step of the mode ``p'' + 2 zeta omega p' + omega^2 p = omega^2 v`` over
    ``dt`` with ``v`` linear in between (first-order hold): ``z1 = Phi z0 + g0 v0 + g1 v1``,
    ``z = (p, p')`` (the matrix exponential of the system augmented with ``v`` and its
    slope)."""
    from scipy.linalg import expm

    w, z = mode.omega, mode.zeta
    F = np.zeros((4, 4))
    F[0, 1], F[1, 0], F[1, 1], F[1, 2], F[2, 3] = 1.0, -w * w, -2 * z * w, w * w, 1.0
    E = expm(F * dt)
    return E[:2, :2], E[:2, 2] - E[:2, 3] / dt, E[:2, 3] / dt


def optimal_command(mode: Mode, duration: float, v_lo: float, v_hi: float,
                    knots: int = KNOTS) -> np.ndarray | None:
    """The commanded path fraction at ``knots + 1`` equally spaced times on ``[0, T]`` (linear
    in between), from a linear program over the first mode (docs/physics.md (11.9)): from rest
    at ``p = 0`` (``v(0) = 0``) to rest at ``p = 1`` at ``T`` (``v(T) = 1``, ``p(T) = 1``,
    ``p'(T) = 0``), the expected ``p`` increasing and within ``[0, 1]`` at every knot (the arm
    stays on the path and never passes the goal), ``v`` within ``[v_lo, v_hi]`` (the
    activation bounds), and the largest slope ``|dv/dt|`` as small as it can be (the gentlest
    command: the least excitation of the higher modes; at the shortest durations it becomes a
    bang-bang with ramps). ``None`` when no command fits (too short for the bounds)."""
    from scipy.optimize import linprog

    M, dt = int(knots), duration / knots
    Phi, g0, g1 = _first_order_hold(mode, dt)
    Z = np.zeros((M + 1, 2, M + 1))  # z_j as a linear map of v_0..v_M (z_0 = 0: at rest)
    for j in range(M):
        Z[j + 1] = Phi @ Z[j]
        Z[j + 1][:, j] += g0
        Z[j + 1][:, j + 1] += g1
    nv = M + 1  # variables: v_0..v_M, then the slope bound sigma
    D = np.zeros((M, nv + 1))
    D[np.arange(M), np.arange(M)], D[np.arange(M), np.arange(1, M + 1)] = -1.0, 1.0
    D[:, -1] = -dt
    Dm = D.copy()
    Dm[:, :nv] *= -1

    def rows(A):
        return np.hstack([A, np.zeros((len(A), 1))])

    P, V = Z[1:, 0, :], Z[1:, 1, :]
    A_ub = np.vstack([D, Dm, rows(-P), rows(P), rows(-V)])
    b_ub = np.concatenate([np.zeros(2 * M), np.zeros(M), np.ones(M), np.zeros(M)])
    A_eq = np.zeros((4, nv + 1))
    A_eq[0, 0], A_eq[1, M] = 1.0, 1.0
    A_eq[2, :nv], A_eq[3, :nv] = Z[M, 0], Z[M, 1] * dt  # p'(T) dt: the same scale as p
    b_eq = np.array([0.0, 1.0, 1.0, 0.0])
    cost = np.zeros(nv + 1)
    cost[-1] = 1.0
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq,
                  bounds=[(v_lo, v_hi)] * nv + [(0, None)], method="highs")
    return np.asarray(res.x[:nv]) if res.status == 0 else None


def minimum_time(mode: Mode, u_lo: float, u_hi: float) -> tuple[float, float]:
    """The shortest rest-to-rest transfer ``p: 0 -> 1`` of the mode (11.9), ``p'' + 2 zeta
    omega p' + omega^2 p = omega^2 u``, with the input bounded, ``u_lo <= u <= u_hi`` (``u_lo
    <= 0 < 1 < u_hi``), and its switch time: ``(T*, t_s)`` (docs/physics.md (11.16)). Time
    optimal is bang-bang (Pontryagin: the switching function is a damped sinusoid, one switch
    within half a damped period): ``u = u_hi`` on ``[0, t_s]``, ``u = u_lo`` on ``[t_s,
    T*]``, the switch where the forward arc from rest at 0 meets the backward arc from rest at
    1, both exact (the matrix exponential), solved by Newton from the undamped geometry. A lower
    bound for every command in the box, not only the program's piecewise linear ones: the
    program of :func:`optimal_command` approaches it as its knots grow."""
    from scipy.linalg import expm
    from scipy.optimize import fsolve

    if not (u_lo <= 0.0 and u_hi > 1.0):
        raise ValueError(f"need u_lo <= 0 < 1 < u_hi, got {u_lo!r}, {u_hi!r}")
    w, z = mode.omega, mode.zeta
    A = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
    e1 = np.array([1.0, 0.0])

    def meet(x):
        t1, t2 = x
        fwd = u_hi * e1 - expm(A * t1) @ (u_hi * e1)  # from rest at 0 under u_hi
        back = u_lo * e1 + expm(-A * t2) @ ((1.0 - u_lo) * e1)  # to rest at 1 under u_lo
        return (fwd - back) * np.array([1.0, 1.0 / w])

    # undamped: circles about (u_hi, 0) through 0 and about (u_lo, 0) through 1 (p, p'/omega)
    a, b = -u_lo, u_hi
    x = (((1 + a) ** 2 - b * b) / (a + b) - a + b) / 2
    t1 = math.acos(np.clip((b - x) / b, -1, 1)) / w
    t2 = math.acos(np.clip((x + a) / (1 + a), -1, 1)) / w
    sol, info, ok, _ = fsolve(meet, [t1, t2], full_output=True, xtol=1e-13)
    if ok != 1 or np.max(np.abs(meet(sol))) > 1e-10 or np.any(sol < 0):
        raise RuntimeError("the bang-bang arcs do not meet (no one-switch transfer)")
    return float(sol[0] + sol[1]), float(sol[0])


def modal_response(mode: Mode, h: float, v: np.ndarray) -> np.ndarray:
    """The mode's ``p`` at the steps ``k h`` from rest at 0 under the command ``v`` at the
    steps, linear in between (:func:`_first_order_hold`: exact for such a command)."""
    Phi, g0, g1 = _first_order_hold(mode, h)
    z, p = np.zeros(2), np.zeros(len(v))
    for k in range(len(v) - 1):
        z = Phi @ z + g0 * v[k] + g1 * v[k + 1]
        p[k + 1] = z[0]
    return p


def _first_passage(p: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The first time the nondecreasing ``p`` (at times ``t``) reaches each ``y``, linear
    between the steps."""
    k = np.clip(np.searchsorted(p, y, side="left"), 1, len(p) - 1)
    p0, p1 = p[k - 1], p[k]
    w = np.where(p1 > p0, (y - p0) / np.where(p1 > p0, p1 - p0, 1.0), 1.0)
    return np.where(y <= p[0], t[0], t[k - 1] + np.clip(w, 0.0, 1.0) * (t[k] - t[k - 1]))


def feedforward_trajectory(arm: Arm, params: TwinParams, G, Q, duration: float, stop: float,
                           mode: Mode, iteration: int = 0,
                           room: tuple[float, float] | None = None,
                           brake: bool = True) -> Trajectory:
    """The feedforward (11.9) for the path ``G (K, m)`` (quasi-static tips ``Q (K, 3)``) in
    ``duration``, the goal held for ``stop`` after it: the command of :func:`optimal_command`
    on the first mode ``mode`` (:func:`first_mode`) along the path, the expected path parameter
    the mode's response to it (exact between the steps). When no command keeps the activation
    within the bounds, the inverse of the mode on the minimum-jerk law is clipped to them
    (``within_bounds`` False: the arm will not follow). ``iteration``: the learning iteration
    its mode comes from (:func:`learn_feedforward`). ``room``: the program's range of the
    command (path fractions) instead of the gentlest that has one (the tangent range, then past
    it with held sectors, then the brake on the mirror, :class:`PathActivation`); it must lie
    within ``[v_brake, v_max]`` (a search's starts: scripts/octopus_search.py). ``brake=False``:
    no braking below the start (the mode fits of a command that had none,
    :func:`learn_feedforward`). The trajectory's ``room`` is the range the command was found
    in."""
    G = np.asarray(G, dtype=float)
    K = len(G)
    h, n = _steps(arm, params, duration, stop)
    gam = PathActivation(G, *_bounds(params, G.shape[1]), arm.ring_slices)
    t = h * np.arange(n + 1)
    # the gentlest room first: the tangent range, then past it with sectors held at their
    # bounds, then braking on the path's mirror below the start (11.15), first within
    # BRAKE_ROOM (the program's gentlest command uses all the room it is given, and far past
    # the goal the held sectors leave the mode's linear range), then all the bounds allow
    top, bottom = max(gam.v_hi, gam.v_max), min(gam.v_lo, gam.v_brake)
    rooms = ((gam.v_lo, gam.v_hi), (gam.v_lo, top),
             (max(bottom, BRAKE_ROOM[0] * (K - 1)), min(top, BRAKE_ROOM[1] * (K - 1))),
             (bottom, top))[:None if brake else 2]
    if room is not None:
        lo, hi = room[0] * (K - 1), room[1] * (K - 1)
        if lo < bottom - 1e-9 or hi > top + 1e-9:
            raise ValueError(f"room {room} is outside the bounds' "
                             f"[{bottom / (K - 1):.4g}, {top / (K - 1):.4g}]")
        rooms = ((lo, hi),)
    room = None
    for lo, hi in rooms:
        if room is not None and (lo, hi) == room:
            continue
        room = (lo, hi)
        knots = optimal_command(mode, duration, lo / (K - 1), hi / (K - 1))
        if knots is not None:
            break
    if knots is None:
        x = t / duration
        w, z = mode.omega, mode.zeta
        xc = np.clip(x, 0.0, 1.0)
        d1 = np.where(x < 1, 30 * xc**2 * (1 - xc) ** 2, 0.0)
        d2 = np.where(x < 1, 60 * xc * (1 - xc) * (1 - 2 * xc), 0.0)
        v = phi(x) + 2 * z / w * d1 / duration + d2 / (w * duration) ** 2
        v = np.clip(v, gam.v_lo / (K - 1), max(gam.v_hi, gam.v_max) / (K - 1))
    else:
        v = np.interp(t, np.linspace(0.0, duration, len(knots)), knots)
    p = np.clip(modal_response(mode, h, v), 0.0, 1.0)
    p[t >= duration] = 1.0 if knots is not None else p[t >= duration]
    # when p passes each waypoint (p is increasing: a constraint of the program)
    t_pass = _first_passage(np.maximum.accumulate(p), t, np.arange(K) / (K - 1))
    traj = _build(arm, params, G, Q, duration, stop, (K - 1) * v, (K - 1) * p, t_pass,
                  "feedforward", mode, within=knots is not None)
    return dataclasses.replace(traj, knots=knots, iteration=iteration,
                               room=None if knots is None else (room[0] / (K - 1),
                                                                room[1] / (K - 1)))


def path_parameter(Q, tips) -> np.ndarray:
    """The path fraction ``d`` of each tip ``(n, 3)``: the nearest point of the quasi-static tip
    curve (PCHIP through ``Q (K, 3)`` in the waypoint index, continued along its end tangents
    for half an interval), over ``K - 1``."""
    Q = np.asarray(Q, dtype=float)
    K = len(Q)
    curve = PchipInterpolator(np.arange(K), Q, axis=0)
    u = np.linspace(-0.5, K - 0.5, 64 * K + 1)
    d1 = curve.derivative()
    pts = np.where((u < 0)[:, None], Q[0] + np.outer(u, d1(0.0)),
                   np.where((u > K - 1)[:, None], Q[-1] + np.outer(u - (K - 1), d1(K - 1.0)),
                            curve(np.clip(u, 0, K - 1))))
    seg = np.diff(pts, axis=0)
    out = np.empty(len(tips))
    for k, x in enumerate(np.asarray(tips, dtype=float)):
        w = np.clip(np.sum((x - pts[:-1]) * seg, 1) / np.sum(seg * seg, 1), 0.0, 1.0)
        dist = np.linalg.norm(pts[:-1] + w[:, None] * seg - x, axis=1)
        i = int(np.argmin(dist))
        out[k] = u[i] + w[i] * (u[i + 1] - u[i])
    return out / (K - 1)


def fit_mode(mode: Mode, h: float, v: np.ndarray, d: np.ndarray) -> Mode:
    """The first mode ``(omega, zeta)`` whose response to the command ``v`` (path fraction at
    the steps ``k h``) is nearest, in least squares, to what the arm did, ``d`` (the path
    fraction it reached, :func:`path_parameter`), from ``mode`` (docs/physics.md (11.10))."""
    from scipy.optimize import least_squares

    def miss(x):
        return modal_response(Mode(math.exp(x[0]), math.exp(x[1])), h, v) - d

    x0 = [math.log(mode.omega), math.log(max(mode.zeta, 1e-3))]
    x = least_squares(miss, x0, x_scale=[0.1, 0.3], xtol=1e-10, ftol=1e-12).x
    return Mode(omega=float(math.exp(x[0])), zeta=float(math.exp(x[1])), method="fitted")


def learn_feedforward(arm: Arm, params: TwinParams, G, Q, duration: float, stop: float,
                      mode: Mode, *, iterations: int = ITERATIONS,
                      settle_kw: dict | None = None,
                      room: tuple[float, float] | None = None) -> Trajectory:
    """:func:`feedforward_trajectory` refined by learning on the twin (docs/physics.md (11.10)):
    play it, read the path fraction the arm reached at every step (:func:`path_parameter`), fit
    the first mode to that response over the motion and :data:`FIT_PERIODS` after it
    (:func:`fit_mode`: the damping and stiffness the arm showed at this speed, e.g. the
    quadratic drag of water that the linearisation at rest does not see; the small ringing of
    the stop window would outweigh the motion), plan again on the fitted mode; ``iterations``
    times. ``room``: that of :func:`feedforward_trajectory`; without it the first program's
    (on the linearised mode) decides whether the arm brakes below the start: if it did, the
    fits' programs keep its range, if not they do not brake either (the fitted mode is only a
    better model of the same motion). Deterministic (the twin is)."""
    traj = feedforward_trajectory(arm, params, G, Q, duration, stop, mode, room=room)
    brake = True
    if room is None and traj.room is not None:
        if traj.room[0] < 0:
            room = traj.room
        else:
            brake = False
    for i in range(iterations):
        if traj.knots is None:  # no command within the bounds: nothing to learn on
            break
        resp = play(arm, params, traj, settle_kw=settle_kw)
        K = len(G)
        w = traj.times <= duration + FIT_PERIODS * mode.period
        mode = fit_mode(mode, traj.timestep, traj.commanded[w] / (K - 1),
                        path_parameter(Q, resp.tips[w]))
        refit = feedforward_trajectory(arm, params, G, Q, duration, stop, mode, i + 1, room,
                                       brake)
        # the fitted mode (more damped under water) may have no command within the bounds
        # at this duration although the last one had: keep the last (a seed within the
        # bounds beats none; measured on held_out_two_ring_water at 0.201 s)
        if refit.knots is not None:
            traj = refit
    return traj


def feedforward_plays(iterations: int = ITERATIONS, learning: int = ILC_ITERATIONS,
                      basis: int = ILC_BASIS) -> int:
    """Timed plays of one feedforward trial (what ``twin validate --feedforward`` estimates
    before it starts): the mode fits (:func:`learn_feedforward`), the command's learning
    (:func:`learn_command`: the seed's play, one probe per hat, one play per update) and the
    verdict's play."""
    return iterations + (1 + (basis - 1) + learning if learning > 0 else 0) + 1


def _with_knots(arm, params, base: Trajectory, knots: np.ndarray, iteration: int
                ) -> Trajectory:
    """``base`` with the command at ``knots`` (its expected pose kept: the reference)."""
    K = len(base.gammas)
    v = (K - 1) * np.interp(base.times, np.linspace(0.0, base.duration, len(knots)), knots)
    bounds = _bounds(params, base.gammas.shape[1])
    gam = PathActivation(base.gammas, *bounds, arm.ring_slices)
    acts = decoupled(arm, gam(v), gam(base.expected), *bounds)
    within = bool(np.all(v >= min(gam.v_lo, gam.v_brake) - 1e-9)
                  and np.all(v <= max(gam.v_max, gam.v_hi) + 1e-9))
    return dataclasses.replace(base, activations=acts, commanded=v, knots=knots,
                               within_bounds=base.within_bounds and within,
                               iteration=iteration)


def command_basis(knots: int, basis: int) -> np.ndarray:
    """``B (knots + 1, basis - 1)``: the hat functions of ``basis + 1`` equally spaced nodes on
    ``[0, T]`` at the command's knots, without the two ends (the command is 0 at the start and
    the goal's at ``T``): the learned correction's shape (docs/physics.md (11.12))."""
    x = np.linspace(0.0, 1.0, knots + 1)
    nodes = np.linspace(0.0, 1.0, basis + 1)
    return np.stack([np.interp(x, nodes, np.eye(basis + 1)[i]) for i in range(1, basis)],
                    axis=1)


def command_step(J: np.ndarray, error: np.ndarray, regularisation: float,
                 B: np.ndarray | None = None, room: tuple | None = None) -> np.ndarray:
    """The learning step of (11.12): the basis coefficients ``Delta`` minimising
    ``|J Delta - e|^2 + lambda^2 |Delta|^2``, the least-squares correction that makes up the
    error ``e`` (the expected tips minus the measured ones, every step, flattened) on the
    lifted model ``J`` (tips per coefficient), Tikhonov-regularised with ``lambda =
    sqrt(regularisation) |J|_2`` (the directions the arm barely responds to are not pushed);
    with ``B`` and ``room = (lo, hi)``, subject to ``lo <= B Delta <= hi`` (the command stays
    where the activation is within its bounds: the projection in the model's metric, a small
    convex quadratic program). Without ``room``: ``(J^T J + lambda^2 I)^-1 J^T e``."""
    lam = math.sqrt(regularisation) * float(np.linalg.norm(J, 2))
    n = J.shape[1]
    H = J.T @ J + lam * lam * np.eye(n)
    g = J.T @ error
    x = np.linalg.solve(H, g)
    if room is None or B is None:
        return x
    lo, hi = room
    if np.all(B @ x >= lo - 1e-12) and np.all(B @ x <= hi + 1e-12):
        return x
    from scipy.optimize import minimize

    scale = float(np.linalg.norm(H, 2))
    cons = [{"type": "ineq", "fun": lambda d: B @ d - lo, "jac": lambda d: B},
            {"type": "ineq", "fun": lambda d: hi - B @ d, "jac": lambda d: -B}]
    res = minimize(lambda d: (0.5 * d @ H @ d - g @ d) / scale, np.zeros(n),
                   jac=lambda d: (H @ d - g) / scale, constraints=cons, method="SLSQP",
                   options={"maxiter": 500, "ftol": 1e-14})
    return res.x


@dataclass(frozen=True)
class LearningPlay:
    """One play of :func:`learn_command`: the largest and the RMS tip error over ``L`` against
    the expected tips (every step), and the RMS the lifted model predicted for it (``nan`` for
    the first), and the verdict's largest measure of the play (:func:`verdict_rows`: what the
    learning keeps the least of)."""

    max_error: float
    rms_error: float
    predicted_rms: float
    score: float = math.nan

    def to_dict(self) -> dict:
        return {"max_error": self.max_error, "rms_error": self.rms_error,
                "predicted_rms": None if math.isnan(self.predicted_rms)
                else self.predicted_rms,
                "score": None if math.isnan(self.score) else self.score}


def verdict_rows(traj: Trajectory, Q, tau1: float, L: float) -> tuple[np.ndarray, np.ndarray]:
    """The verdict's measures (:func:`twin.loop.dynamic.judge_play`) as linear maps of the tips
    at every step: ``(R, r0)`` with ``R (m, n + 1)`` and ``r0 (m, 3)`` such that the rows of
    ``R @ y - r0`` (``y (n + 1, 3)`` the tips), over ``L``, are the vectors whose lengths the
    verdict takes the largest of: the tip minus its quasi-static pose at each waypoint's
    instant (linear between the steps), the tip minus the goal at every step of the stop
    window, and the tip's step over the timestep times ``tau1`` at every step of the last
    first period (the residual ringing). Linear in ``y``: on the lifted model the verdict is a
    convex function of the command's correction (docs/physics.md (11.14))."""
    t, h, n = traj.times, traj.timestep, len(traj.times) - 1
    Q = np.asarray(Q, dtype=float)
    eye = np.eye(n + 1)
    at = np.stack([np.interp(traj.waypoint_times, t, eye[:, k]) for k in range(n + 1)], axis=1)
    after = np.flatnonzero(t >= traj.duration)
    stop = t[-1] - traj.duration
    last = np.flatnonzero(t >= t[-1] - min(2 * math.pi * tau1, stop))
    last = last[last >= 1]
    speed = (eye[last] - eye[last - 1]) * (tau1 / h)
    R = np.vstack([at, eye[after], speed]) / L
    r0 = np.vstack([Q, np.repeat(Q[-1][None], len(after), 0), np.zeros((len(last), 3))]) / L
    return R, r0


def verdict_step(J: np.ndarray, y: np.ndarray, R: np.ndarray, r0: np.ndarray,
                 regularisation: float, B: np.ndarray | None = None,
                 room: tuple | None = None) -> np.ndarray:
    """The learning step that minimises the verdict itself on the lifted model (docs/physics.md
    (11.14)): the basis coefficients ``Delta`` minimising ``s^2 + lambda^2 |Delta|^2`` subject
    to ``|r_i(Delta)| <= s`` for every row ``r(Delta) = R (y + J Delta) - r0`` of
    :func:`verdict_rows` (the largest of the verdict's measures, not their RMS), with ``lambda^2
    = regularisation |R J|_2^2 / m`` (``m`` rows: a row's share of the model's gain) and, with
    ``B`` and ``room = (lo, hi)``, ``lo <= B Delta <= hi``. ``J (3 (n + 1), nb)`` tips per
    coefficient (flattened per step), ``y (n + 1, 3)`` the tips played. An epigraph problem,
    convex (second-order cones), solved by SLSQP from ``Delta = 0``."""
    from scipy.optimize import minimize

    nb = J.shape[1]
    A = np.einsum("mk,kcb->mcb", R, J.reshape(-1, 3, nb))  # (m, 3, nb)
    r = R @ y - r0  # (m, 3)
    m = len(r)
    lam2 = regularisation * float(np.linalg.norm(A.reshape(m * 3, nb), 2)) ** 2 / m
    s0 = float(np.max(np.linalg.norm(r, axis=1)))
    scale = max(s0, 1e-12)

    def res(x):
        return r + A @ x[:nb]

    def f(x):
        return (x[nb] ** 2 + lam2 * x[:nb] @ x[:nb]) / scale**2

    def df(x):
        return np.concatenate([2 * lam2 * x[:nb], [2 * x[nb]]]) / scale**2

    def cone(x):
        return (x[nb] ** 2 - np.sum(res(x) ** 2, axis=1)) / scale**2

    def dcone(x):
        return np.hstack([-2 * np.einsum("mc,mcb->mb", res(x), A),
                          np.full((m, 1), 2 * x[nb])]) / scale**2

    cons = [{"type": "ineq", "fun": cone, "jac": dcone}]
    if B is not None and room is not None:
        lo, hi = room
        Bs = np.hstack([B, np.zeros((len(B), 1))])
        cons += [{"type": "ineq", "fun": lambda x: B @ x[:nb] - lo, "jac": lambda x: Bs},
                 {"type": "ineq", "fun": lambda x: hi - B @ x[:nb], "jac": lambda x: -Bs}]
    out = minimize(f, np.concatenate([np.zeros(nb), [s0]]), jac=df, constraints=cons,
                   method="SLSQP", options={"maxiter": 300, "ftol": 1e-12})
    x = out.x[:nb]
    if B is not None and room is not None:  # SLSQP's round-off on the box
        x = x if np.all(B @ x >= room[0] - 1e-9) and np.all(B @ x <= room[1] + 1e-9) \
            else np.zeros(nb)
    return x


def learn_command(arm: Arm, params: TwinParams, Q, traj: Trajectory, *,
                  iterations: int = ILC_ITERATIONS, gain: float = ILC_GAIN,
                  regularisation: float = ILC_REGULARISATION, basis: int = ILC_BASIS,
                  probe: float = ILC_PROBE, objective: str = ILC_OBJECTIVE,
                  settle_kw: dict | None = None) -> Trajectory:
    """Iterative learning control of the command on the twin (docs/physics.md (11.12)-(11.14)),
    from the feedforward ``traj`` (its knots, the seed) of the path with quasi-static tips ``Q
    (K, 3)``: the lifted model ``J`` is measured on the twin, one play per hat of
    :func:`command_basis` raised by ``probe`` (path fractions), the tips at every step minus the
    seed's. Then ``iterations`` plays, each a step from the best play so far (the one with the
    least of the verdict's measures: the deviation at the waypoints and over the stop window,
    the residual ringing): the correction on ``J`` of ``objective`` ``"verdict"``
    (:func:`verdict_step`: the verdict's largest measure, minimised) or ``"rms"``
    (:func:`command_step`: the weighted RMS error against the expected tips, the motion's steps
    weighted up so that the motion and the longer stop window weigh alike), constrained to the
    range where the activation is within its bounds (``[v_lo, v_max]``,
    :class:`PathActivation`), times the gain ``g``. A play that lowers the verdict's measure
    becomes the best and ``g`` is reset to ``gain``; one that does not halves ``g`` along the
    same step (a backtracking line search on the twin: an accepted step never raises the
    verdict's measure). After every play ``J`` takes Broyden's secant update along the step
    played (what the arm did, at no extra play). Always ``iterations`` plays (the count ``twin
    validate`` estimates, :func:`feedforward_plays`). The expected pose (the seed's) is the
    reference throughout. Returns the best play, with ``learning`` the record of every play.
    Deterministic (the twin is)."""
    if traj.knots is None or iterations <= 0:
        return traj
    if objective not in ("verdict", "rms"):
        raise ValueError(f"objective must be 'verdict' or 'rms', got {objective!r}")
    K = len(traj.gammas)
    L = arm.length
    Q = np.asarray(Q, dtype=float)
    gam = PathActivation(traj.gammas, *_bounds(params, traj.gammas.shape[1]))
    # past the goal all the room (11.12), below the start as far as the seed's program went
    # (braking on the mirror only where it needed it, (11.15))
    v_hi = max(gam.v_max, gam.v_hi) / (K - 1)
    v_lo = gam.v_lo / (K - 1) if traj.room is None else min(traj.room[0], gam.v_lo / (K - 1))
    B = command_basis(len(traj.knots) - 1, basis)

    def tips(knots):
        return play(arm, params, _with_knots(arm, params, traj, knots, traj.iteration),
                    settle_kw=settle_kw).tips

    tau1 = time_scale(arm, params)
    R, r0 = verdict_rows(traj, Q, tau1, L)

    def score(y):
        """The verdict's largest measure (twin.loop.dynamic.judge_play) of the tips ``y``."""
        return float(np.max(np.linalg.norm(R @ y - r0, axis=1)))

    # the motion and the stop window weigh alike (the stop window is several times longer)
    after = traj.times >= traj.duration
    during = ~after
    wm = math.sqrt(max(np.count_nonzero(after), 1) / max(np.count_nonzero(during), 1))
    wrow = np.repeat(np.where(during, wm, 1.0), 3)

    def step(c, y):
        room = (v_lo - c, v_hi - c)
        if objective == "verdict":
            return verdict_step(J, y, R, r0, regularisation, B, room)
        return command_step(wrow[:, None] * J, wrow * (traj.expected_tips - y).ravel(),
                            regularisation, B, room)

    record: list[LearningPlay] = []

    def note(y, predicted):
        dist = np.linalg.norm(traj.expected_tips - y, axis=1) / L
        record.append(LearningPlay(float(dist.max()), float(np.sqrt(np.mean(dist**2))),
                                   predicted, score(y)))

    c = np.asarray(traj.knots, dtype=float)
    y = tips(c)
    J = np.stack([((tips(np.clip(c + probe * B[:, i], v_lo, v_hi)) - y) / probe).ravel()
                  for i in range(B.shape[1])], axis=1)
    note(y, math.nan)
    best, best_c, best_y, best_s = traj, c, y, score(y)
    g, delta = gain, step(c, y)
    for j in range(iterations):
        d = g * delta
        e = (traj.expected_tips - best_y).ravel()
        predicted = float(np.sqrt(np.mean(np.sum((e - J @ d).reshape(-1, 3) ** 2, 1))) / L)
        c = np.clip(best_c + B @ d, v_lo, v_hi)  # within already: the clip takes round-off
        y = tips(c)
        note(y, predicted)
        if float(d @ d) > 0:  # Broyden's secant update: along d, J d is what the arm did
            J = J + np.outer((y - best_y).ravel() - J @ d, d) / float(d @ d)
        if record[-1].score < best_s:
            best = _with_knots(arm, params, traj, c, traj.iteration + j + 1)
            best_c, best_y, best_s = c, y, record[-1].score
            g, delta = gain, step(c, y)
        else:  # backtrack along the same step
            g /= 2
    return dataclasses.replace(best, learning=tuple(record))


# ---------------------------------------------------------------------------------------------
# playing a trajectory on the twin


@dataclass(frozen=True, eq=False)  # arrays: compare by identity
class Response:
    """What the twin did under a :class:`Trajectory`: ``tips (n + 1, 3)`` at its times,
    ``tip_speed (n + 1,)``, ``contacts (n + 1,)`` (MuJoCo contacts of the arm with anything:
    the obstacles' clearance on the twin's trajectory, every step)."""

    times: np.ndarray
    tips: np.ndarray
    tip_speed: np.ndarray
    contacts: np.ndarray
    #: ``(n + 1,)`` the arm's clearance to the obstacles at every step: the least, over the
    #: obstacles and the capsule chain of the twin's nodes, of the spec's signed distance
    #: minus the arm's radius there (length units; negative: inside); ``None`` without obstacles
    clearance: np.ndarray | None = None
    #: ``(n + 1,)`` the reference arc length ``Z`` where each step's clearance is smallest
    clearance_at: np.ndarray | None = None


def play(arm: Arm, params: TwinParams, traj: Trajectory, *, settle_kw: dict | None = None,
         on_step: Callable[[Twin, int], None] | None = None) -> Response:
    """Play ``traj`` on the physical twin from rest in the loaded equilibrium of its first
    activation (docs/physics.md (11.5)-(11.6)): at every step ``ctrl`` is the activation and the
    springs' rest a cubic spline in the commanded path parameter through rest configurations at
    :data:`SUBSTEPS` points per unit (exact there, ``C^2``: no kinks to excite vibrations).
    ``params`` are the statics parameters (loads, segments, bounds). ``on_step(twin, k)`` after
    every step. Deterministic: the same trajectory, the same bits."""
    G = traj.gammas
    phys = physical_params(arm, params)
    tw = start_at_rest(arm, params, phys, traj.activations[0], dict(settle_kw or {}))
    if tw.timestep != traj.timestep:
        raise ValueError(f"the trajectory's timestep {traj.timestep} is not the twin's "
                         f"{tw.timestep}")
    K = len(G)
    v = traj.commanded
    if traj.method != "quasi_static":  # not on the path: the rest of every step's activation
        return _play_steps(arm, tw, traj, on_step)
    a, b = math.floor(min(v.min(), 0.0) * SUBSTEPS), math.ceil(max(v.max(), K - 1) * SUBSTEPS)
    if a == 0 and b == SUBSTEPS * (K - 1):  # the path itself: the grid of (11.6)
        grid = np.linspace(0.0, K - 1, SUBSTEPS * (K - 1) + 1)
    else:
        grid = np.arange(a, b + 1) / SUBSTEPS
    gam = PathActivation(G, *_bounds(params, G.shape[1]))
    states = [tw.spring_state(rest_configuration(arm, g, tw.n_segments)) for g in gam(grid)]
    splines = {key: CubicSpline(grid, np.stack([st[key] for st in states]), axis=0)
               for key in states[0]}
    return _run(tw, traj, lambda k: {key: sp(v[k]) for key, sp in splines.items()}, on_step)


def _play_steps(arm: Arm, tw: Twin, traj: Trajectory, on_step) -> Response:
    """:func:`play` with the springs' rest of each step's own activation (rest_configuration
    costs ~1 ms at N = 40; the stop window's, constant, once)."""
    rest = RestStates(arm, tw)
    return _run(tw, traj, lambda k: rest(traj.activations[k]), on_step)


class RestStates:
    """The springs' rest state (:meth:`Twin.spring_state` of
    :func:`twin.sim.rest.rest_configuration`) of the activation a spring-driven twin is given,
    the last one kept: a rest configuration costs ~1 ms at N = 40, and a stop window repeats
    one activation (the timed plays here, a plant moving in time: twin.loop.plant)."""

    __slots__ = ("_arm", "_tw", "_gamma", "_state")

    def __init__(self, arm: Arm, tw: Twin):
        self._arm, self._tw, self._gamma, self._state = arm, tw, None, None

    def __call__(self, gamma) -> dict:
        if self._gamma is None or not np.array_equal(gamma, self._gamma):
            self._gamma = np.array(gamma, dtype=float)
            self._state = self._tw.spring_state(rest_configuration(self._arm, self._gamma,
                                                                   self._tw.n_segments))
        return self._state


def driven_step(tw: Twin, gamma, state: dict) -> None:
    """One step of a twin driven by its springs (docs/physics.md (11.5)): ``ctrl`` the
    activation ``gamma`` (the end of the step, where the implicit step's forces are
    evaluated), the springs' rest ``state``, then ``mj_step``. In a host only the twin's own
    ``ctrl`` entries are written (the host's actuators keep their commands)."""
    tw.ctrl[:] = gamma
    tw.write_spring_state(state, tw.activation())
    tw.step()


def _run(tw: Twin, traj: Trajectory, state_of, on_step) -> Response:
    """Step ``tw`` through ``traj``: at step ``k`` the activation ``traj.activations[k]`` (the
    end of the step, where the implicit step's forces are evaluated) and the springs' rest
    ``state_of(k)``; the tips, speeds and contacts of every step. The tips are in the arm's
    frame (the mount's in a host, where the path's tips are: :meth:`Twin.arm_tip_pose`)."""
    n = len(traj.times) - 1
    tips, speed = np.empty((n + 1, 3)), np.zeros(n + 1)
    contacts = np.zeros(n + 1, dtype=int)
    obstacles = tuple(tw.params.obstacles)
    gap = np.full(n + 1, np.nan) if obstacles else None
    gap_at = np.full(n + 1, np.nan) if obstacles else None

    def clear(k):
        if obstacles:
            gap[k], gap_at[k] = clearance(tw, obstacles)

    def tip():
        return tw.arm_tip_pose()[0]

    tips[0], contacts[0] = tip(), tw.data.ncon
    clear(0)
    for k in range(1, n + 1):
        driven_step(tw, traj.activations[k], state_of(k))
        tips[k] = tip()
        contacts[k] = tw.data.ncon
        clear(k)
        if on_step is not None:
            on_step(tw, k)
    speed[1:] = np.linalg.norm(np.diff(tips, axis=0), axis=1) / traj.timestep
    return Response(times=traj.times, tips=tips, tip_speed=speed, contacts=contacts,
                    clearance=gap, clearance_at=gap_at)


def clearance(tw: Twin, obstacles) -> tuple[float, float]:
    """The twin's clearance to ``obstacles`` now and where: the least over them and the capsule
    chain between the twin's nodes (:func:`twin.control.clearance.capsule_samples`, each point
    with its capsule's radius) of the spec's exact signed distance minus the radius
    (:func:`twin.control.clearance.clearance`, docs/physics.md Sec. 6), and the reference arc
    length ``Z`` of that point: the sampling of the rest checks (``twin.loop.rest_checks``),
    in the frame the obstacles were given in (:meth:`Twin.scene_nodes`; a host's scene)."""
    from twin.control.clearance import capsule_samples
    from twin.control.clearance import clearance as surface_distance

    pts, Z = capsule_samples(tw.scene_nodes(), tw.arm.length)
    radii = np.broadcast_to(np.asarray(tw.rest.radii, dtype=float)[:, None], pts.shape[:2])
    gap, _ = surface_distance(obstacles, pts, radii)
    j = np.unravel_index(int(np.argmin(gap)), gap.shape)
    return float(gap[j]), float(Z[j])


__all__ = ["BRAKE_ROOM", "FIT_PERIODS", "ILC_BASIS", "ILC_GAIN", "ILC_ITERATIONS", "ILC_OBJECTIVE",
           "ILC_PROBE", "ILC_REGULARISATION", "ITERATIONS", "KNOTS", "LearningPlay", "Mode",
           "OVERSHOOT", "PathActivation", "Response", "RestStates", "SUBSTEPS", "Trajectory",
           "clearance", "driven_step",
           "command_basis", "command_step", "decoupled", "feedforward_plays",
           "feedforward_trajectory",
           "first_mode", "fit_mode", "learn_command", "learn_feedforward", "minimum_time",
           "modal_response",
           "optimal_command", "path_parameter", "phi", "phi_inverse", "play",
           "quasi_static_trajectory", "start_at_rest", "verdict_rows", "verdict_step"]
