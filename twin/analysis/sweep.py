"""Design sweeps (``twin sweep``): score many variants of an arm on reach and goals.

A design file (:mod:`twin.spec.design`, docs/sweeps.md) names a base arm, the parameters to vary
and the tasks. :func:`design_points` lays out the designs (every grid combination, first
parameter slowest, or seeded scrambled Sobol points over the ranges); each design is one chunk
of :func:`twin.batch.run_chunks` (:func:`evaluate_design`, a pure function of the design's arm
and the tasks), so the table is identical whatever runs it and a restarted sweep reads back
the designs already written to its chunk directory.

Scores per design (columns of :attr:`SweepResult.columns`):

- with ``[reach]``: the workspace metrics of its reachability cloud (intrinsic, or loaded
  under a scenario's ``[loads]``; :func:`twin.analysis.reach.reach_cloud`,
  :func:`~twin.analysis.reach.workspace_metrics`): :data:`REACH_COLUMNS`;
- per goal ``j``: ``goal{j}_reached`` and ``goal{j}_feasible`` (1/0) of the multistart solve
  of that scenario's objective and constraints (obstacles included) on the design's arm, with
  ``under_loads`` on the loaded statics (:func:`twin.control.solve_loaded`), and
  ``goal{j}_error``, the goal error of the plan's own model over ``L`` (docs/physics.md
  Sec. 6; NaN, and neither reached nor feasible, when the loaded statics find no equilibrium);
  ``goals_reached`` is the fraction reached.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.analysis.reach import reach_cloud, sobol_unit, workspace_metrics
from twin.batch import ChunkStore, run_chunks
from twin.errors import UsageError
from twin.model.rod import gravity_number, loads_for_gravity_number
from twin.spec.arm import Arm
from twin.spec.design import Design, apply_parameters, load_values
from twin.spec.loads import Loads
from twin.spec.scenario import Scenario, load_scenario

#: Workspace metrics of a design's cloud in the table (:func:`workspace_metrics` keys).
REACH_COLUMNS = ("count", "rejected", "failed", "volume", "volume_half_samples",
                 "ball_fraction", "max_distance")


@dataclass(frozen=True, eq=False)
class SweepResult:
    """One row per design: ``values (n, p)`` of the parameters, ``scores (n, c)`` of the
    columns; ``computed`` designs were evaluated in this run (the rest read back)."""

    design: str
    parameters: tuple[str, ...]
    columns: tuple[str, ...]
    values: np.ndarray
    scores: np.ndarray
    time_s: float
    computed: int

    @property
    def header(self) -> tuple[str, ...]:
        return ("design", *self.parameters, *self.columns)

    def table(self) -> np.ndarray:
        """``(n, 1 + p + c)``: design index, parameter values, scores."""
        idx = np.arange(self.values.shape[0], dtype=float)[:, None]
        return np.hstack([idx, self.values, self.scores])

    def column(self, name: str) -> np.ndarray:
        return self.table()[:, self.header.index(name)]

    def to_dict(self) -> dict:
        best = {}
        for c in ("volume", "goals_reached"):
            if c in self.columns and len(self.scores):
                col = self.column(c)
                i = int(np.nanargmax(col)) if np.any(np.isfinite(col)) else 0
                best[c] = {"design": i, "value": float(col[i]),
                           **dict(zip(self.parameters, self.values[i].tolist(), strict=True))}
        return {"design": self.design, "designs": int(self.values.shape[0]),
                "parameters": list(self.parameters), "columns": list(self.columns),
                "computed": self.computed, "time_s": self.time_s, "best": best,
                "rank_correlation": rank_correlation(self)}


#: Scores summarised by :func:`rank_correlation` and the figure, when present.
KEY_SCORES = ("volume", "max_distance", "goals_reached")


def rank_correlation(result: SweepResult) -> dict:
    """Which parameters matter: Spearman's rank correlation of each key score with each
    parameter over the designs (``None`` where a column is constant or has NaNs)."""
    from scipy.stats import spearmanr

    out: dict = {}
    for c in KEY_SCORES:
        if c not in result.columns:
            continue
        y = result.column(c)
        row = {}
        for j, p in enumerate(result.parameters):
            x = result.values[:, j]
            ok = np.isfinite(y)
            if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                row[p] = None
            else:
                row[p] = float(spearmanr(x[ok], y[ok]).statistic)
        out[c] = row
    return out


def design_points(design: Design) -> np.ndarray:
    """The designs' parameter values ``(n, p)`` (module docstring)."""
    ps = design.parameters
    if design.method == "grid":
        pts = np.array(list(itertools.product(*[p.values for p in ps])), dtype=float)
    else:
        u = sobol_unit(len(ps), design.count, design.seed)
        lo = np.array([p.lo for p in ps])
        hi = np.array([p.hi for p in ps])
        pts = lo + (hi - lo) * u
    for j, p in enumerate(ps):
        if p.integer:
            pts[:, j] = np.round(pts[:, j])
    return pts


def design_arms(design: Design, points: np.ndarray) -> list[Arm]:
    """Each design's arm, checked before any work (:func:`apply_parameters`)."""
    arms = []
    for i, v in enumerate(points):
        arm = apply_parameters(design.arm, design.parameters, v)
        arms.append(dataclasses.replace(arm, name=f"{design.arm.name}_d{i}"))
    return arms


def _resized(sc: Scenario, n: int) -> Scenario:
    """``sc``'s constraints for an arm of ``n`` activations (uniform bounds broadcast)."""
    c = sc.constraints
    if len(c.gamma_min) == n:
        return sc
    if len(set(c.gamma_min)) > 1 or len(set(c.gamma_max)) > 1:
        raise UsageError(f"{sc.path}: per-sector gamma bounds cannot follow a design with "
                         f"{n} sectors; give scalar gamma_min/gamma_max")
    c = dataclasses.replace(c, gamma_min=(c.gamma_min[0],) * n, gamma_max=(c.gamma_max[0],) * n)
    return dataclasses.replace(sc, constraints=c)


def goal_scenario(sc: Scenario, arm: Arm, starts: int | None) -> Scenario:
    """The goal scenario with the design's arm (and the design file's multistarts)."""
    sc = _resized(dataclasses.replace(sc, arm=arm), arm.n_gamma)
    if starts is not None:
        sc = dataclasses.replace(sc, solver=dataclasses.replace(sc.solver, starts=starts))
    return sc


def _goal_scores(sc: Scenario, under_loads: bool) -> list[float]:
    from twin.control.loaded import solve_loaded
    from twin.control.objectives import plan_error  # the one goal error of a plan
    from twin.control.problem import Problem
    from twin.control.solver import solve
    from twin.model.statics import StaticsError

    problem = Problem.from_scenario(sc)
    res = solve(problem)
    if under_loads:
        try:
            res = solve_loaded(sc, intrinsic=res)
        except StaticsError:  # no loaded equilibrium near the plan: not reached
            return [0.0, 0.0, float("nan")]
    err = plan_error(problem, res)
    return [float(bool(res.reached)), float(bool(res.feasible)),
            float("nan") if err is None else float(err)]


def evaluate_design(arm: Arm, reach, loads: Loads | None, goals: tuple) -> tuple[np.ndarray]:
    """The scores of one design (the columns of :func:`columns`), a chunk of the sweep:
    ``reach`` a :class:`~twin.spec.design.ReachTask` or None, ``loads`` its loads (None:
    intrinsic), ``goals`` ``(scenario, under_loads)`` pairs already on this arm."""
    out: list[float] = []
    if reach is not None:
        cloud = reach_cloud(arm, reach.samples, gamma_min=reach.gamma_min,
                            gamma_max=reach.gamma_max, seed=reach.seed, loads=loads)
        m = workspace_metrics(cloud, arm, voxel=reach.voxel)
        out += [float(m[c]) for c in REACH_COLUMNS]
    reached = []
    for sc, under in goals:
        s = _goal_scores(sc, under)
        reached.append(s[0])
        out += s
    if goals:
        out.append(float(np.mean(reached)))
    return (np.array(out, dtype=float),)


def columns(design: Design) -> tuple[str, ...]:
    cols = list(REACH_COLUMNS) if design.reach is not None else []
    for j in range(len(design.goals)):
        cols += [f"goal{j}_reached", f"goal{j}_feasible", f"goal{j}_error"]
    if design.goals:
        cols.append("goals_reached")
    return tuple(cols)


def gravity_loads(arm: Arm, G: float, base: Loads | None = None) -> Loads:
    """``base`` (default: no loads) scaled to gravity number ``G`` of ``arm``
    (:func:`twin.model.rod.gravity_number`, docs/physics.md Sec. 8): when ``base`` has a
    gravity number ``G0 != 0`` its gravity is scaled by ``G / |G0|`` (the arm's and a tip
    mass's weight alike; densities, dead tip loads and the fluid kept): ``G`` is the size of
    the number, its sign stays the base's, so an arm lighter than its fluid (``G0 < 0``) stays
    buoyant and is scored at ``-G``; otherwise
    :func:`twin.model.rod.loads_for_gravity_number` (``|g| = 1`` along ``-y``, the density
    that makes it ``G``) with ``base``'s tip loads."""
    base = base or Loads()
    G0 = gravity_number(arm, base) if np.linalg.norm(base.gravity) > 0 else 0.0
    if G0 != 0:
        return dataclasses.replace(base, gravity=tuple(float(x) * float(G) / abs(G0)
                                                       for x in base.gravity))
    new = loads_for_gravity_number(arm, G)
    return dataclasses.replace(base, gravity=new.gravity, density=new.density)


def sweep_chunks(design: Design) -> tuple[np.ndarray, list[tuple]]:
    """The design points and the chunk arguments of :func:`evaluate_design`, one per design
    (every arm checked here, before any work)."""
    points = design_points(design)
    arms = design_arms(design, points)
    r = design.reach
    loads = load_scenario(r.loads_scenario).loads if r and r.loads_scenario else None
    bases = [(load_scenario(g.scenario), g) for g in design.goals]
    chunks = []
    for arm, v in zip(arms, points, strict=True):
        G = load_values(design.parameters, v).get("gravity_number")
        goals = tuple((goal_scenario(sc if G is None else dataclasses.replace(
            sc, loads=gravity_loads(arm, G, sc.loads)), arm, g.starts), g.under_loads)
            for sc, g in bases)
        chunks.append((arm, r, loads if G is None else gravity_loads(arm, G, loads), goals))
    return points, chunks


def sweep(design: Design, *, executor=None, store: ChunkStore | None = None,
          progress=None) -> SweepResult:
    """Evaluate every design of ``design`` (module docstring) on ``executor``."""
    t0 = time.perf_counter()
    points, chunks = sweep_chunks(design)
    hits0 = store.hits if store is not None else 0
    results = run_chunks(evaluate_design, chunks, executor=executor, progress=progress,
                         store=store)
    reused = (store.hits - hits0) if store is not None else 0
    cols = columns(design)
    scores = np.array([r[0] for r in results], dtype=float).reshape(len(chunks), len(cols))
    return SweepResult(design=design.name, parameters=tuple(p.name for p in design.parameters),
                       columns=cols, values=points, scores=scores,
                       time_s=time.perf_counter() - t0, computed=len(chunks) - reused)


def write_table(result: SweepResult, path: str | Path) -> Path:
    """One row per design: CSV, or Parquet for a ``.parquet`` path (needs pyarrow)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = result.table()
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols = {h: data[:, k] for k, h in enumerate(result.header)}
        cols["design"] = data[:, 0].astype(np.int64)
        pq.write_table(pa.table(cols), path)
    else:
        np.savetxt(path, data, delimiter=",", header=",".join(result.header), comments="",
                   fmt="%.10g")
    return path


__all__ = ["KEY_SCORES", "REACH_COLUMNS", "SweepResult", "columns", "design_arms",
           "design_points", "evaluate_design", "goal_scenario", "gravity_loads",
           "rank_correlation", "sweep",
           "sweep_chunks", "write_table"]
