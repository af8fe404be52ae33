"""Intrinsic vs load-aware plans in the MuJoCo twin (writes docs/load_aware.md and a figure).

For the Fig. 2 scenarios and Fig. 3(a) (obstacle) at gravity numbers G = rho |g| A(0) L^3 / K1(0)
(docs/physics.md Sec. 8 (8.12)) =
0.1, 1, 3, 10 (|g| = 1 along -y, density from twin.sim.params_for_gravity_number): solve the
intrinsic problem (twin.control.solver.solve) and the loaded one (twin.control.loaded.solve_loaded),
settle the twin (N = 40) at both answers and report the twin's tip error against the goal, the
solve times, and the twin-in-the-loop correction (twin.loop.correct_in_twin) of the load-aware plan.

    python scripts/compare_load_aware.py            # ~1 min
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from twin.control.loaded import LoadedProblem, solve_loaded
from twin.control.problem import Problem
from twin.control.solver import solve
from twin.loop import correct_in_twin
from twin.sim import Twin, params_for_gravity_number, settle
from twin.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ["fig2a", "fig2b", "fig2c", "fig2d", "fig3a_obstacle"]
GRAVITY = [0.1, 1.0, 3.0, 10.0]
SEGMENTS = 40
FIGURE_CASE = ("fig2b", 3.0)


def run_case(sc, prob, intr, G):
    params = params_for_gravity_number(sc.arm, G, n_segments=SEGMENTS,
                                       obstacles=tuple(sc.obstacles))
    lp = LoadedProblem(prob, params.loads)
    res = solve_loaded(lp, intrinsic=intr)
    twin = Twin(sc.arm, params, intr.gamma)
    L = sc.arm.length
    target = np.asarray(sc.objective.terms[0].target)
    s_int = settle(twin, intr.gamma)
    s_load = settle(twin, res.gamma)
    corr = correct_in_twin(lp, twin, res.gamma, tolerance=1e-4, max_iterations=6)
    return {
        "scenario": sc.name, "G": G,
        "err_intrinsic": float(np.linalg.norm(s_int.tip - target)) / L,
        "err_loaded": float(np.linalg.norm(s_load.tip - target)) / L,
        "err_corrected": corr.error, "corrections": corr.iterations,
        "statics_dev": res.deviation / L, "reached": res.reached, "feasible": res.feasible,
        "t_intrinsic": intr.time_s, "t_loaded": res.time_s, "nfev": res.nfev,
        "message": res.message, "gamma": res.gamma, "stable": res.shape.stable,
        "contacts": (s_int.contacts.count, s_load.contacts.count),
        "clearance": res.constraints.get("clearance"),
        "settled": s_int.settled and s_load.settled,
        "lines": (s_int.centerline, s_load.centerline, res.shape.r, target),
        "obstacles": sc.obstacles,
    }


def figure(case, path: Path) -> None:
    from twin.viz import pyplot

    plt = pyplot()

    c_int, c_load, statics, target = case["lines"]
    fig = plt.figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*c_int.T, "o-", ms=2, color="tab:red", label="twin, intrinsic plan")
    ax.plot(*c_load.T, "o-", ms=2, color="tab:blue", label="twin, load-aware plan")
    ax.plot(*statics.T, "--", color="k", lw=0.8, label="loaded statics (plan)")
    ax.scatter(*target, color="tab:green", s=60, marker="*", label="goal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.set_title(f"{case['scenario']}, gravity number {case['G']:g} (g along -y)\n"
                 f"twin tip error: intrinsic {case['err_intrinsic']:.3g} L, "
                 f"load-aware {case['err_loaded']:.2g} L", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main() -> int:
    wall0 = time.perf_counter()
    rows = []
    for name in SCENARIOS:
        sc = load_scenario(ROOT / "models" / "scenarios" / f"{name}.toml")
        prob = Problem.from_scenario(sc)
        intr = solve(prob)
        for G in GRAVITY:
            r = run_case(sc, prob, intr, G)
            rows.append(r)
            print(f"{name:15s} G={G:5g}: twin error intrinsic {r['err_intrinsic']:.3e} L, "
                  f"load-aware {r['err_loaded']:.3e} L, corrected {r['err_corrected']:.3e} L; "
                  f"solve {r['t_loaded']:.3f} s ({r['message']})", flush=True)
    fig_rel = f"figures/load_aware_{FIGURE_CASE[0]}_G{FIGURE_CASE[1]:g}.png"
    case = next(r for r in rows if (r["scenario"], r["G"]) == FIGURE_CASE)
    (ROOT / "docs" / "figures").mkdir(parents=True, exist_ok=True)
    figure(case, ROOT / "docs" / fig_rel)
    unreachable = [r for r in rows if not r["reached"]]
    if unreachable:  # the closest pose of the first unreachable case
        u = unreachable[0]
        fig_u = f"figures/load_aware_{u['scenario']}_G{u['G']:g}.png"
        figure(u, ROOT / "docs" / fig_u)
    else:
        fig_u = None
    write_doc(rows, fig_rel, fig_u, time.perf_counter() - wall0)
    print(f"wrote docs/load_aware.md in {time.perf_counter() - wall0:.1f} s")
    return 0


def write_doc(rows, fig_rel, fig_u, wall) -> None:
    out = ["# Load-aware planning: reaching the goal under the arm's own weight", "",
           "Generated by `python scripts/compare_load_aware.py` (do not edit by hand; "
           f"{wall:.0f} s on this machine).", "",
           "The intrinsic solver plans the *unloaded* shape (docs/physics.md Sec. 6); under "
           "gravity the arm settles elsewhere (Sec. 8). `twin.control.loaded.solve_loaded` plans "
           "on the loaded equilibrium of the morphoelastic Kirchhoff rod instead "
           "(`twin.model.statics`, exact gradients from `statics_sensitivity`, continuation in "
           "the load from the intrinsic answer), with the same objective and constraints "
           "(activation bounds `-8 <= gamma <= 0`; `|u_hat| <= 2.2` on the intrinsic strains; "
           "obstacles on the loaded centreline). `twin.loop.correct_in_twin` then iterates on "
           "the settled twin's own tip (Broyden, seeded with the statics Jacobian). Tapered arms "
           "(docs/taper.md) are supported: the activation perturbations `d zeta_hat / d gamma_j` "
           "and `d u_hat / d gamma_j` are then fields of `Z` and the extension constraints hold "
           "per `Z` as in the intrinsic solver.", "",
           f"Setup: gravity `|g| = 1` along `-y` (transverse to the clamp axis `+z`, away from "
           f"the goal's `+y` side), density set for the gravity number `rho |g| A(0) L^3 / K1(0)` "
           f"(`twin.sim.params_for_gravity_number`), twin with N = {SEGMENTS} segments "
           "(ball + twist joints), settle tolerance 1e-6 L. Tip errors are "
           "`|r_twin(L) - r_G| / L` of the settled twin.", "",
           "| scenario | G | twin error, intrinsic plan | twin error, load-aware plan | "
           "after twin correction (iters) | statics deviation of plan | reached under load | "
           "solve time intrinsic / load-aware (s) |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        reach = "yes" if r["reached"] else ("**no** (closest pose)" if r["feasible"]
                                            else "**infeasible**")
        out.append(f"| {r['scenario']} | {r['G']:g} | {r['err_intrinsic']:.3g} | "
                   f"{r['err_loaded']:.2g} | {r['err_corrected']:.2g} ({r['corrections']}) | "
                   f"{r['statics_dev']:.2g} | {reach} | {r['t_intrinsic']:.3f} / "
                   f"{r['t_loaded']:.3f} |")
    red = [r["err_intrinsic"] / max(r["err_loaded"], 1e-16) for r in rows if r["reached"]]
    t_fig2 = [r["t_loaded"] for r in rows if r["scenario"].startswith("fig2")]
    out += ["", "Notes:", "",
            f"* Where the goal is reachable under load, the load-aware plan cuts the twin's tip "
            f"error by a factor {min(red):.0f} to {max(red):.0f} (median "
            f"{np.median(red):.0f}); what remains is the twin's discretisation error against the "
            "continuous rod (second order in 1/N, docs/twin.md), which the twin-in-the-loop "
            "correction removes down to its tolerance (1e-4 L here).",
            f"* Load-aware endpoint solve time for the Fig. 2 arms: {min(t_fig2):.2f}-"
            f"{max(t_fig2):.2f} s (median {np.median(t_fig2):.2f} s), including the continuation "
            "(3 load increments) from the intrinsic answer; the intrinsic multistart solve is "
            "extra and listed separately.",
            "* 'statics deviation of plan' is `|r_loaded(L) - r_G| / L` of the loaded statics at "
            "the plan: 0 (to solver tolerance) when the goal is reachable under load."]
    bad = [r for r in rows if not r["reached"]]
    if bad:
        out.append("* Not reachable under load within the constraints (the solver returns the "
                   "closest feasible pose; its deviation is the 'statics deviation' column): "
                   + "; ".join(f"{r['scenario']} at G = {r['G']:g} ({r['message']})"
                               for r in bad) + ".")
    else:
        out.append("* Every case is reachable under load within the constraints.")
    obst = [r for r in rows if r["obstacles"]]
    if obst:
        out.append("* fig3a_obstacle: twin contacts (intrinsic / load-aware plan): "
                   + ", ".join(f"G = {r['G']:g}: {r['contacts'][0]} / {r['contacts'][1]}"
                               for r in obst)
                   + "; certified clearance of the loaded body at the load-aware plan: "
                   + ", ".join(f"{r['clearance']:.3g}" for r in obst) + ". The statics "
                   "ignores contact: where the intrinsic plan touches the post, contact holds "
                   "the twin's arm up and its tip error is smaller than the free loaded rod's "
                   "would be; the load-aware plan is contact-free by construction.")
    out += ["", f"![both settled arms]({fig_rel})", "",
            "Settled twin centrelines at the intrinsic plan (red) and the load-aware plan "
            "(blue), with the loaded statics of the plan (dashed) and the goal (star)."]
    if fig_u:
        out += ["", f"![closest pose]({fig_u})", "",
                "An unreachable case: the load-aware plan is the closest feasible pose."]
    out += ["", "Reproduce one case from the command line (the scenario's own `[loads]`):", "",
            "    twin solve models/scenarios/default.toml --under-loads --json",
            "    twin validate models/scenarios/default.toml --under-loads --no-record", ""]
    (ROOT / "docs" / "load_aware.md").write_text("\n".join(out))


if __name__ == "__main__":
    sys.exit(main())
