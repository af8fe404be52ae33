"""Inverse-solver speed and reliability: gradient (SLSQP + analytic Jacobians) vs Nelder-Mead.

Times, in the same run and from the same seeded starts, the Fig. 2(b) endpoint solve and a
Fig. 3 configuration solve (target curve, models/scenarios/fig3a_curve.toml) with both
solvers: median wall time of a full multistart solve, median shape evaluations, and the
success rate over seeds. Success: Fig. 2(b) "reached" (tip within 1e-3 L of the target, all
constraints met); Fig. 3 the solve's cost within 1e-6 (relative) of the best cost any run
found. The gradient solver is also run without its batched presolve (plain multistart SLSQP).

Writes the "## Inverse solver" section of docs/benchmarks.md (other sections are kept).

    python scripts/bench_solve.py [--seeds 20] [--fig3-seeds 5] [--fig3-starts 8]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from pathlib import Path

import numpy as np

from twin.control.problem import Problem
from twin.control.solver import solve
from twin.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "benchmarks.md"


def runs(problem: Problem, method: str, starts: int, seeds: range, presolve: bool = True,
         polish_all: bool = False):
    settings = dataclasses.replace(problem.settings, polish_all=polish_all)
    if not presolve:
        settings = dataclasses.replace(settings, presolve_iterations=0)
    problem = dataclasses.replace(problem, settings=settings)
    solve(problem, method=method, starts=min(starts, 2), seed=10_000)  # warm caches
    return [solve(problem, method=method, starts=starts, seed=s) for s in seeds]


def per_eval(problem: Problem, jac: bool) -> float:
    g = np.linspace(-2.0, -0.5, problem.n)
    problem.evaluate(g, jac=jac)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < 0.3 or n < 5:
        problem.evaluate(g, jac=jac)
        n += 1
    return (time.perf_counter() - t0) / n


def replace_section(title: str, body: str) -> None:
    text = DOC.read_text() if DOC.exists() else "# Benchmarks\n"
    head = f"## {title}"
    block = f"{head}\n\n{body.strip()}\n"
    if head in text:
        before, rest = text.split(head, 1)
        nxt = rest.find("\n## ")
        after = rest[nxt + 1:] if nxt >= 0 else ""
        text = before + block + ("\n" + after if after else "")
    else:
        text = text.rstrip() + "\n\n" + block
    DOC.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds for Fig. 2(b)")
    ap.add_argument("--starts", type=int, default=32, help="starts for Fig. 2(b)")
    ap.add_argument("--fig3-seeds", type=int, default=5)
    ap.add_argument("--fig3-starts", type=int, default=8)
    args = ap.parse_args()
    load = os.getloadavg()[0]
    rows = []
    cases = [
        ("Fig. 2(b) endpoint", "fig2b.toml", args.starts, range(args.seeds)),
        ("Fig. 3(a) target curve", "fig3a_curve.toml", args.fig3_starts,
         range(args.fig3_seeds)),
    ]
    evals = []
    for label, file, starts, seeds in cases:
        P = Problem.from_scenario(load_scenario(ROOT / "models" / "scenarios" / file))
        t_val, t_jac = per_eval(P, False), per_eval(P, True)
        evals.append(f"| {label} | {t_val * 1e6:.0f} | {t_jac * 1e6:.0f} |")
        variants = [("gradient", True, False), ("gradient", True, True),
                    ("gradient", False, True), ("nelder-mead", True, True)]
        results = {}
        for method, presolve, polish_all in variants:
            results[(method, presolve, polish_all)] = runs(P, method, starts, seeds, presolve,
                                                           polish_all)
            print(f"{label} {method} presolve={presolve} polish_all={polish_all}: done",
                  flush=True)
        best = min(r.cost for rs in results.values() for r in rs if r.feasible)
        t_nm = np.median([r.time_s for r in results[("nelder-mead", True, True)]])
        for key, rs in results.items():
            if "endpoint" in label:
                ok = [r.reached for r in rs]
            else:
                ok = [r.feasible and r.cost <= best * (1 + 1e-6) + 1e-12 for r in rs]
            t = np.median([r.time_s for r in rs])
            name = {("gradient", True, False): "**gradient** (default: batched presolve, SLSQP "
                                               "polish until an exact hit)",
                    ("gradient", True, True): "gradient, `polish_all = true` (every group "
                                              "polished)",
                    ("gradient", False, True): "gradient, no presolve (SLSQP from every start)",
                    ("nelder-mead", True, True): "Nelder-Mead (paper baseline)"}[key]
            rows.append(
                f"| {label} | {name} | {starts} | {len(rs)} | {t * 1e3:.0f} | "
                f"{np.median([r.nfev for r in rs]):.0f} | {np.mean(ok):.0%} | "
                f"{t_nm / t:.1f}x |")
            print(rows[-1], flush=True)
    header = ("| problem | solver | starts | seeds | median wall time (ms) | median evaluations "
              "| success | speed-up vs Nelder-Mead |\n|---|---|---|---|---|---|---|---|")
    body = f"""
`python scripts/bench_solve.py --seeds {args.seeds} --starts {args.starts} --fig3-seeds
{args.fig3_seeds} --fig3-starts {args.fig3_starts}` ({time.strftime('%Y-%m-%d')}, Python
{platform.python_version()}, {platform.machine()}, 2 cores **shared with other sessions' jobs**,
load average {load:.1f} at the start). One row = a full multistart solve (seeded starts,
local solves, verdict and the independent clearance/constraint report) repeated over seeds;
both solvers start from the same seeded points. "evaluations" counts shape evaluations (a
batched evaluation of B activations counts B). Success: Fig. 2(b) reached (tip within 1e-3 L,
constraints met); Fig. 3 cost within 1e-6 of the best any run found.

{header}
{chr(10).join(rows)}

Cost of one evaluation of `J`, `g` (and with derivatives `grad J`, `dg`) at one activation:

| problem | values (us) | values + Jacobians (us) |
|---|---|---|
{chr(10).join(evals)}

Why the gradient solver is fast: the activations enter the strains affinely, so the exact
derivatives of the closed-form helix (Fig. 2) and of the discrete Magnus map (Fig. 3) cost about
one more shape evaluation; every objective term is a sum of squares, so all starts first descend
together through batched, projected Levenberg-Marquardt steps on the augmented Lagrangian (one
batched shape evaluation serves every start), and SLSQP then polishes one representative per
group of starts that met, best first, until one hits the goal exactly (after which no other
optimum can be better; `polish_all = true` polishes every group, for the full list of local
optima). Nelder-Mead needs hundreds to thousands of evaluations per start and handles the
constraints by an exact penalty. On this shared machine every timing carries the other jobs'
load; the ratios between rows of one run are the meaningful numbers.
"""
    replace_section("Inverse solver", body)
    print(f"wrote {DOC.relative_to(ROOT)} (## Inverse solver)")


if __name__ == "__main__":
    main()
