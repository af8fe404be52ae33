"""Monte Carlo validation of a plan (``twin validate SCENARIO.toml --monte-carlo K``).

The plan's activations (the scenario's goal solve: intrinsic, or on the loaded statics with
``under_loads``) are checked on ``K`` perturbed arms and loads drawn from the scenario's
``[monte_carlo]`` table (:class:`twin.spec.scenario.MonteCarloSettings`; docs/sweeps.md):
payload (tip mass) uniform in a range, each ring's Young's modulus times a log-normal factor,
each sector's activation gain (the arm spec's per-sector ``gain``, docs/formats.md) times a
factor (:func:`perturbed`), and gravity tilted
by a random angle. Each sample solves the loaded statics of the perturbed arm under the
perturbed loads at the perturbed activations (docs/physics.md Sec. 8, the evaluation of
:class:`twin.control.loaded.LoadedProblem`) and measures the goal error over ``L`` (the one
goal-error measure, Sec. 6); the goal is met when it is within ``[twin] tolerance``, the
threshold of ``twin validate``. A sample whose statics find no equilibrium (or whose
activations are non-physical) misses the goal.

All draws are made up front from the seed and cut into chunks of :func:`twin.batch.run_chunks`,
so the result is identical on any executor. By default (``mode = "statics"``) the twin itself
is not run per sample: the loaded statics are the fast path (milliseconds a sample).
``in_twin=True`` (``--in-twin``, ``mode = "twin"``) settles each perturbed arm under its
perturbed loads in the MuJoCo twin instead, as batch settles (:mod:`twin.batch.settle`, one
job per sample), and measures the same goal error on the settled pose
(:meth:`~twin.control.problem.Problem.pose_kinematics`, as ``twin validate`` does); a sample
that does not settle (or goes unstable), or settles inside an obstacle
(:func:`twin.loop.rest_checks.pose_penetration`, the check of every settle), misses the goal
and counts as ``failed`` (the penetrated ones also as ``penetrated``). The two
modes agree within the twin's discretisation error (docs/twin.md) where the statics'
equilibrium is the one the twin settles on; the twin also checks what the statics do not:
contact with obstacles and that the arm comes to rest there from the intrinsic shape.
``twin validate`` without ``--monte-carlo`` plays the nominal plan's whole path on the twin.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from twin.batch import ChunkStore, run_chunks
from twin.control.loaded import LoadedProblem, solve_loaded
from twin.control.objectives import plan_error  # the one goal error of a plan
from twin.control.problem import Problem
from twin.control.solver import solve
from twin.lie import exp_so3
from twin.loop.closed_loop import ControlSettings, closed_loop, tilt_axes
from twin.loop.plant import StaticsPlant
from twin.spec.scenario import MonteCarloSettings, Scenario

#: Samples per chunk.
CHUNK = 8
#: Tip-error quantiles reported.
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


@dataclass(frozen=True)
class Draws:
    """The perturbations of ``K`` samples (world frame, the arm's units)."""

    tip_mass: np.ndarray  # (K,)
    young: np.ndarray  # (K, rings) factors on each ring's Young's modulus
    gain: np.ndarray  # (K, n_gamma) factors on the commanded activations
    gravity: np.ndarray  # (K, 3)


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """What :func:`monte_carlo` found; :meth:`to_dict` is the ``monte_carlo`` JSON object."""

    scenario: str
    samples: int
    seed: int
    gamma: np.ndarray  # the planned activations
    planned_under_loads: bool
    tolerance: float
    settings: MonteCarloSettings
    errors: np.ndarray  # (K,) goal error / L per sample (inf: no equilibrium)
    nominal_error: float | None
    time_s: float
    mode: str = "statics"  # "statics" or "twin" (module docstring)
    penetrated: int = 0  # samples the twin settled inside an obstacle (mode "twin")
    #: closed loop (``closed_loop=``): measurements used per sample, the loop's own verdict
    #: per sample, and the controller's largest work per measurement (s) per sample
    measurements: np.ndarray | None = None
    loop_met: np.ndarray | None = None
    controller_s: np.ndarray | None = None
    controller_cpu_s: np.ndarray | None = None  # the same in process CPU time
    control: dict | None = None  # the loop's settings and noise

    @property
    def met(self) -> int:
        return int(np.sum(self._met()))

    def _met(self, within: int | None = None) -> np.ndarray:
        ok = self.errors <= self.tolerance
        if self.loop_met is not None:  # the loop said met and the plant confirms it
            ok &= self.loop_met
            if within is not None:
                ok &= self.measurements <= within
        return ok

    def by_measurements(self) -> list[dict]:
        """P(goal met within m measurements) with its interval, m = 1 .. iterations."""
        if self.loop_met is None:
            return []
        out = []
        for m in range(1, int(self.control["iterations"]) + 1):
            k = int(np.sum(self._met(m)))
            lo, hi = clopper_pearson(k, self.samples, self.settings.confidence)
            out.append({"measurements": m, "met": k, "probability": k / self.samples,
                        "ci_low": lo, "ci_high": hi})
        return out

    @property
    def failed(self) -> int:
        return int(np.sum(~np.isfinite(self.errors)))

    @property
    def probability(self) -> float:
        return self.met / self.samples

    @property
    def interval(self) -> tuple[float, float]:
        return clopper_pearson(self.met, self.samples, self.settings.confidence)

    @property
    def robust(self) -> bool:
        """The lower confidence bound reaches ``required_probability``."""
        return self.interval[0] >= self.settings.required_probability

    def to_dict(self, draws: Draws | None = None) -> dict:
        e = self.errors
        fin = e[np.isfinite(e)]
        worst = int(np.argmax(np.where(np.isfinite(e), e, np.inf)))
        lo, hi = self.interval
        q = {f"q{round(100 * p):02d}": (float(np.quantile(e, p)) if np.isfinite(
            np.quantile(e, p)) else None) for p in QUANTILES}
        d = {"samples": self.samples, "seed": self.seed, "met": self.met,
             "probability": self.probability, "confidence": self.settings.confidence,
             "ci_low": lo, "ci_high": hi,
             "required_probability": self.settings.required_probability, "robust": self.robust,
             "failed": self.failed, "tolerance": self.tolerance,
             "nominal_error": self.nominal_error, "gamma": self.gamma.tolist(),
             "planned_under_loads": self.planned_under_loads,
             "tip_error": {**q, "mean": float(fin.mean()) if fin.size else None,
                           "max": float(e.max()) if np.isfinite(e.max()) else None},
             "worst": {"sample": worst, "tip_error": float(e[worst])
                       if np.isfinite(e[worst]) else None},
             "perturbations": dataclasses.asdict(self.settings), "time_s": self.time_s,
             "mode": self.mode, "penetrated": self.penetrated}
        if self.loop_met is not None:
            c = self.controller_s
            d["closed_loop"] = {
                **self.control, "loop_met": int(np.sum(self.loop_met)),
                "measurements_mean": float(np.mean(self.measurements)),
                "measurements_max": int(np.max(self.measurements)),
                "controller_ms_max": 1e3 * float(np.max(c)),
                "controller_ms_median": 1e3 * float(np.median(c)),
                "controller_cpu_ms_max": 1e3 * float(np.max(self.controller_cpu_s)),
                "controller_cpu_ms_median": 1e3 * float(np.median(self.controller_cpu_s)),
                "by_measurements": self.by_measurements()}
        if draws is not None:
            d["worst"].update(tip_mass=float(draws.tip_mass[worst]),
                              young_factors=draws.young[worst].tolist(),
                              gain_factors=draws.gain[worst].tolist(),
                              gravity=draws.gravity[worst].tolist())
        return d


def clopper_pearson(k: int, n: int, confidence: float) -> tuple[float, float]:
    """The exact two-sided binomial interval of ``k`` successes in ``n`` trials."""
    from scipy.stats import beta

    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def draw(sc: Scenario, samples: int, seed: int) -> Draws:
    """The ``samples`` perturbations of ``sc``'s ``[monte_carlo]`` (module docstring)."""
    mc = sc.monte_carlo
    rng = np.random.default_rng(seed)
    K, arm = int(samples), sc.arm
    if mc.payload is None:
        tip_mass = np.full(K, sc.loads.tip_mass)
    else:
        tip_mass = mc.payload[0] + (mc.payload[1] - mc.payload[0]) * rng.random(K)
    young = np.exp(mc.modulus_spread * rng.standard_normal((K, len(arm.rings))))
    gain = 1.0 + mc.gain_spread * rng.standard_normal((K, arm.n_gamma))
    g = np.asarray(sc.loads.gravity, dtype=float)
    tilt = math.radians(mc.gravity_direction_spread) * rng.standard_normal((K, 2))
    gravity = np.tile(g, (K, 1))
    axes = tilt_axes(g)  # two axes perpendicular to g: the tilt's rotation vector's plane
    if axes is not None:
        e1, e2 = axes
        R = exp_so3(tilt[:, :1] * e1 + tilt[:, 1:] * e2)
        gravity = np.einsum("kij,j->ki", R, g)
    return Draws(tip_mass=tip_mass, young=young, gain=gain, gravity=gravity)


def perturbed(sc: Scenario, young: np.ndarray, tip_mass: float, gravity: np.ndarray,
              gain: np.ndarray | None = None):
    """``(problem, loads)`` of one sample: every ring's modulus scaled by its factor (the core
    follows the innermost ring), every sector's activation gain (``Ring.gain``, the one place a
    gain acts on the model) times its factor in ``gain (n_gamma,)``, the tip mass and gravity
    replaced."""
    arm = sc.arm
    rings, j = [], 0
    for r, f in zip(arm.rings, young, strict=True):
        n, ring = r.sectors.count, dataclasses.replace(r, young=r.young * float(f))
        if gain is not None:
            ring = dataclasses.replace(ring, gain=tuple(
                float(a * b) for a, b in zip(r.per_sector("gain"), gain[j:j + n], strict=True)))
        rings.append(ring)
        j += n
    core = None if arm.core_young is None else arm.core_young * float(young[0])
    arm = dataclasses.replace(arm, rings=tuple(rings), core_young=core)
    loads = dataclasses.replace(sc.loads, tip_mass=float(tip_mass),
                                gravity=tuple(float(x) for x in gravity))
    return Problem.from_scenario(dataclasses.replace(sc, arm=arm)), loads


def sample_errors(sc: Scenario, gamma: np.ndarray, tip_mass: np.ndarray, young: np.ndarray,
                  gain: np.ndarray, gravity: np.ndarray) -> tuple[np.ndarray]:
    """A chunk: the goal error / L of each sample (``inf`` where the statics found no
    equilibrium or the perturbed activations are non-physical)."""
    out = np.empty(tip_mass.shape[0])
    for k in range(out.size):
        problem, loads = perturbed(sc, young[k], tip_mass[k], gravity[k], gain[k])
        ev = LoadedProblem(problem, loads).evaluate(gamma, jac=False)
        err = plan_error(problem, ev) if ev.statics is not None else None
        out[k] = np.inf if err is None or not np.isfinite(err) else err
    return (out,)


def loop_errors(sc: Scenario, gamma: np.ndarray, tip_mass: np.ndarray, young: np.ndarray,
                gain: np.ndarray, gravity: np.ndarray, index: np.ndarray, settings,
                noise: float, seed: int, in_twin: bool = False,
                segments: int | None = None) -> tuple[np.ndarray, ...]:
    """A chunk of the closed loop (``--closed-loop``): each sample's plant is the loaded statics
    of its perturbed arm (:class:`twin.loop.plant.StaticsPlant`), or with ``in_twin`` its
    MuJoCo twin (:class:`twin.loop.plant.TwinPlant`, ``segments`` overriding ``[twin]``),
    with noise ``noise`` seeded by ``(seed, sample index)``; the controller is the nominal
    scenario's (:func:`twin.loop.closed_loop.closed_loop` from the plan ``gamma``). Returns the
    final command's goal error / L on the noise-free plant, settled anew (``inf``: no
    equilibrium, or not settled), the measurements used, the loop's verdict and its largest
    work per measurement (s)."""
    from twin.loop.plant import PlantError, TwinPlant

    K = tip_mass.shape[0]
    err, used, met = np.full(K, np.inf), np.zeros(K, int), np.zeros(K, bool)
    work, cpu = np.zeros(K), np.zeros(K)
    for k in range(K):
        problem, loads = perturbed(sc, young[k], tip_mass[k], gravity[k], gain[k])
        rng_seed = (int(seed), int(index[k]))
        if in_twin:
            psc = dataclasses.replace(sc, arm=problem.arm, loads=loads)
            plant = TwinPlant(psc, noise=noise, seed=rng_seed, segments=segments)
        else:
            plant = StaticsPlant(problem.arm, loads, noise=noise, seed=rng_seed)
        res = closed_loop(sc, plant, settings, gamma0=gamma)
        used[k], met[k] = res.iterations, res.goal_met
        work[k] = float(np.max(res.controller_s)) if res.history else 0.0
        cpu[k] = float(np.max(res.controller_cpu_s)) if res.history else 0.0
        if in_twin:  # a new twin of the plant, settled at the final command from its start
            from twin.control.objectives import goal_error, term_errors

            again = TwinPlant(psc, segments=segments)
            try:
                again.exact(res.gamma)
            except PlantError:
                continue
            st = again.last
            kin = problem.pose_kinematics(st.centerline, st.tip_frame)
            e = goal_error(term_errors(problem.plan.terms, kin, sc.arm.length)) \
                if st.settled else None
        else:
            check = LoadedProblem(problem, loads).evaluate(res.gamma, jac=False)  # independent
            e = plan_error(problem, check) if check.statics is not None else None
        err[k] = np.inf if e is None or not np.isfinite(e) else e
    return err, used, met, work, cpu


def twin_errors(sc: Scenario, gamma: np.ndarray, tip_mass: np.ndarray, young: np.ndarray,
                gain: np.ndarray, gravity: np.ndarray, *, segments: int | None = None,
                executor=None, store: ChunkStore | None = None, progress=None,
                penetrated: list | None = None) -> np.ndarray:
    """The goal error / L of each sample settled in the twin (module docstring; ``inf`` where
    it did not settle or settled inside an obstacle, whose indices are appended to
    ``penetrated``), as batch settles on ``executor``; ``segments`` overrides ``[twin]``."""
    from twin.batch.settle import SettleJob, batch_settle
    from twin.control.objectives import goal_error, term_errors
    from twin.loop.rest_checks import pose_penetration
    from twin.sim.params import params_from_scenario, settle_options_from_scenario

    over = {} if segments is None else {"n_segments": int(segments)}
    jobs, problems = [], []
    for k in range(tip_mass.shape[0]):
        problem, loads = perturbed(sc, young[k], tip_mass[k], gravity[k], gain[k])
        jobs.append(SettleJob(problem.arm, params_from_scenario(sc, loads=loads, **over),
                              gamma[None]))
        problems.append(problem)
    res = batch_settle(jobs, chunk=1, executor=executor, progress=progress, store=store,
                       **settle_options_from_scenario(sc))
    out = np.full(len(jobs), np.inf)
    L = sc.arm.length
    for k, problem in enumerate(problems):
        if res.settled[k] and pose_penetration(problem.arm, np.asarray(res.centerline[k]),
                                               sc.obstacles) is not None:
            if penetrated is not None:
                penetrated.append(k)
        elif res.settled[k]:
            kin = problem.pose_kinematics(res.centerline[k], res.tip_frame[k])
            err = goal_error(term_errors(problem.plan.terms, kin, L))
            out[k] = np.inf if err is None or not np.isfinite(err) else err
    return out


def plan(sc: Scenario, under_loads: bool) -> np.ndarray:
    """The planned activations: the scenario's goal solve (on the loaded statics with
    ``under_loads``), as ``twin validate`` plans them."""
    goal = solve(Problem.from_scenario(sc))
    if under_loads:
        goal = solve_loaded(sc, intrinsic=goal)
    return np.asarray(goal.gamma, dtype=float)


def monte_carlo(sc: Scenario, samples: int, *, seed: int | None = None,
                under_loads: bool = False, gamma: np.ndarray | None = None, executor=None,
                store: ChunkStore | None = None, progress=None, in_twin: bool = False,
                segments: int | None = None, closed_loop: ControlSettings | None = None,
                noise: float = 0.0) -> tuple[MonteCarloResult, Draws]:
    """Check the plan on ``samples`` perturbed arms (module docstring); ``seed`` overrides
    ``[monte_carlo] seed``; ``gamma`` the plan (default :func:`plan`); ``in_twin`` settles
    each sample in the twin (``segments`` overrides ``[twin] segments``); ``closed_loop``
    runs the loop of :mod:`twin.loop.closed_loop` with these settings on each sample
    (:func:`loop_errors`, measurement noise ``noise`` in length units) instead of the
    open-loop plan alone."""
    t0 = time.perf_counter()
    seed = sc.monte_carlo.seed if seed is None else int(seed)
    gamma = plan(sc, under_loads) if gamma is None else np.asarray(gamma, dtype=float)
    d = draw(sc, samples, seed)
    nom = (np.array([sc.loads.tip_mass]), np.ones((1, len(sc.arm.rings))),
           np.ones((1, sc.arm.n_gamma)), np.array([sc.loads.gravity], dtype=float))
    extra = {}
    pens: list[int] = []
    if closed_loop is not None:  # the nominal arm's open-loop error on the same kind of plant
        nominal = (twin_errors(sc, gamma, *nom, segments=segments)[0] if in_twin else
                   sample_errors(sc, gamma, *nom)[0][0])
        sl = [slice(s, s + CHUNK) for s in range(0, int(samples), CHUNK)]
        idx = np.arange(int(samples))
        chunks = [(sc, gamma, d.tip_mass[s], d.young[s], d.gain[s], d.gravity[s], idx[s],
                   closed_loop, float(noise), seed, in_twin, segments) for s in sl]
        res = run_chunks(loop_errors, chunks, executor=executor, progress=progress,
                         sizes=[c[2].shape[0] for c in chunks], store=store)
        errors = np.concatenate([r[0] for r in res])
        extra = dict(measurements=np.concatenate([r[1] for r in res]),
                     loop_met=np.concatenate([r[2] for r in res]),
                     controller_s=np.concatenate([r[3] for r in res]),
                     controller_cpu_s=np.concatenate([r[4] for r in res]),
                     control={**closed_loop.to_dict(), "noise": float(noise),
                              "plant": "twin" if in_twin else "loaded statics"})
    elif in_twin:
        nominal = twin_errors(sc, gamma, *nom, segments=segments)[0]
        errors = twin_errors(sc, gamma, d.tip_mass, d.young, d.gain, d.gravity,
                             segments=segments, executor=executor, store=store,
                             progress=progress, penetrated=pens)
    else:
        nominal = sample_errors(sc, gamma, *nom)[0][0]
        sl = [slice(s, s + CHUNK) for s in range(0, int(samples), CHUNK)]
        chunks = [(sc, gamma, d.tip_mass[s], d.young[s], d.gain[s], d.gravity[s]) for s in sl]
        res = run_chunks(sample_errors, chunks, executor=executor, progress=progress,
                         sizes=[c[2].shape[0] for c in chunks], store=store)
        errors = np.concatenate([r[0] for r in res])
    out = MonteCarloResult(
        scenario=sc.name, samples=int(samples), seed=seed, gamma=gamma,
        planned_under_loads=bool(under_loads), tolerance=float(sc.twin.tolerance),
        settings=sc.monte_carlo, errors=errors,
        nominal_error=float(nominal) if np.isfinite(nominal) else None,
        time_s=time.perf_counter() - t0, mode="twin" if in_twin else "statics",
        penetrated=len(pens), **extra)
    return out, d


__all__ = ["CHUNK", "Draws", "MonteCarloResult", "QUANTILES",
           "clopper_pearson", "draw", "loop_errors", "monte_carlo", "perturbed", "plan",
           "sample_errors", "twin_errors"]
