"""Reproduce the paper's Fig. 3 (two rings): (i) endpoint around a cylinder, (ii) target curve.

For each arm (a)-(d) and each objective (models/scenarios/fig3?_obstacle.toml,
fig3?_curve.toml) this runs the gradient solver and the Nelder-Mead baseline, tabulates what
the paper's Table I reports (minimising activations, J, deviation / L, L_Gamma / L), checks
plain scaling Gamma(s) = s Gamma_G against the obstacle, builds the obstacle-aware chain of
sub-problems, and verifies the answers independently: solve_ivp on Eq. 1 with the answer's
strains, the obstacle clearance on 20001 Z samples, and the chain on a dense grid of poses.

Writes the "Fig. 3" section of docs/paper_reproduction.md and docs/figures/fig3_*.png.

    python scripts/reproduce_fig3.py [--starts 64] [--nm-starts 8]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from reproduce_fig2 import FIGURES, ROOT, fmt_gamma, full, ivp_check, table, write_section

from twin.control.path import obstacle_aware_path
from twin.control.problem import Problem
from twin.control.solver import solve
from twin.model.kinematics import intrinsic_shape
from twin.model.strains import intrinsic_strains
from twin.spec.scenario import load_scenario
from twin.viz import pyplot
from twin.viz.paths import plot_path, pose_at

CASES = {"a": "0 + pi/8", "b": "0 + -pi/8", "c": "-pi/8 + pi/8", "d": "0 + pi/5"}


def curve_points(n: int = 17) -> np.ndarray:
    """The paper's target curve r_G(t) = R r~(t) at ``n`` uniform ``t`` in [0, 3] (R: clockwise
    rotation by 5 pi/6 about e3); the points of models/scenarios/fig3?_curve.toml."""
    t = np.linspace(0.0, 3.0, n)
    rt = np.stack([-1.2 + 1.2 * np.cos(2 * t), 2.4 * np.cos(t) * np.sin(t),
                   2.8 + 0.35 * (t - 2) ** 3], axis=1)
    a = -5 * np.pi / 6
    R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return rt @ R.T


def dense_clearance(problem: Problem, gammas: np.ndarray, nZ: int = 20001) -> np.ndarray:
    arm = problem.arm
    out = []
    for g in np.atleast_2d(gammas):
        r = intrinsic_shape(arm, g, np.linspace(0, arm.length, nZ)).r
        out.append(min(float(np.min(ob.signed_distance(r)[0])) for ob in problem.obstacles)
                   - arm.outer_radius)
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=64, help="gradient solver starts")
    ap.add_argument("--nm-starts", type=int, default=8, help="Nelder-Mead starts")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=8, help="sub-problems of the chain")
    args = ap.parse_args()
    t_start = time.perf_counter()
    curve = load_scenario(ROOT / "models" / "scenarios" / "fig3a_curve.toml")
    assert np.allclose(np.asarray(curve.objective.terms[0].points), curve_points(), atol=1e-12)

    ob_rows, path_rows, curve_rows, checks = [], [], [], []
    obstacle_results, curve_results, paths = {}, {}, {}
    for c, angles in CASES.items():
        # ---- (i) endpoint around the cylinder
        sc = load_scenario(ROOT / "models" / "scenarios" / f"fig3{c}_obstacle.toml")
        P = full(Problem.from_scenario(sc))
        L = sc.arm.length
        target = np.asarray(sc.objective.terms[0].target)
        for method, starts in (("gradient", args.starts), ("nelder-mead", args.nm_starts)):
            r = solve(P, method=method, starts=starts, seed=args.seed)
            obstacle_results[(c, method)] = r
            ob_rows.append(
                f"| ({c}) | {angles} | {method} | {starts} | {fmt_gamma(r.gamma)} | "
                f"{r.cost:.4g} | {r.deviation / L:.2e} | {r.contraction_ratio:.4f} | "
                f"{r.constraints['u_hat_max']:.3f} | {r.constraints['clearance']:.4f} | "
                f"{'yes' if r.feasible else 'no'} | {'yes' if r.reached else 'no'} | "
                f"{r.time_s:.1f} |")
            print(f"fig3{c} obstacle {method}: J={r.cost:.4g} miss/L={r.deviation / L:.3g} "
                  f"clearance={r.constraints['clearance']:.4f} ({r.time_s:.1f} s)", flush=True)
        g = obstacle_results[(c, "gradient")]
        t0 = time.perf_counter()
        path = obstacle_aware_path(P, goal=g, steps=args.steps)
        paths[c] = path
        s = np.linspace(0, 1, 400)
        G = np.stack([pose_at(path.s, path.gamma, si) for si in s])
        chain_min = float(np.min(dense_clearance(P, G, 2001)))
        scal = path.scaling
        where = ", ".join(f"[{a:.3f}, {b:.3f}]" for a, b in scal.collisions) or "none"
        scal_min = float(np.min(dense_clearance(P, s[:, None] * g.gamma, 2001)))
        path_rows.append(
            f"| ({c}) | {where} | {scal_min:.4f} | {path.method} | {len(path.s)} | "
            f"{'yes' if path.clear else 'no'} | {chain_min:.4f} | "
            f"{'yes' if path.at_goal else 'no'} | {time.perf_counter() - t0:.1f} |")
        print(f"  path: scaling collides at {where}; chain clear={path.clear} "
              f"at_goal={path.at_goal} min={chain_min:.4f}", flush=True)
        ivp = ivp_check(sc.arm, g.gamma, np.array([0.0, L]))
        clear = float(dense_clearance(P, g.gamma[None])[0])
        st = intrinsic_strains(sc.arm, g.gamma, np.linspace(0, L, 11))
        checks.append(
            f"| ({c}) (i) | {fmt_gamma(g.gamma)} | {np.linalg.norm(ivp[-1] - target) / L:.2e} "
            f"| {np.max(np.linalg.norm(st.u_hat, axis=-1)):.4f} | {clear:.4f} |")

        # ---- (ii) target curve
        sc2 = load_scenario(ROOT / "models" / "scenarios" / f"fig3{c}_curve.toml")
        P2 = full(Problem.from_scenario(sc2))
        term = sc2.objective.terms[0]
        pts = np.asarray(term.points)
        Zs = np.asarray(term.at)
        for method, starts in (("gradient", args.starts), ("nelder-mead", args.nm_starts)):
            r = solve(P2, method=method, starts=starts, seed=args.seed)
            curve_results[(c, method)] = r
            tip_miss = np.linalg.norm(r.endpoint - pts[-1]) / L
            curve_rows.append(
                f"| ({c}) | {angles} | {method} | {starts} | {fmt_gamma(r.gamma)} | "
                f"{r.cost:.4f} | {r.deviation / L:.4f} | {tip_miss:.4f} | "
                f"{r.contraction_ratio:.4f} | "
                f"{r.constraints['u_hat_max']:.3f} | {r.time_s:.1f} |")
            print(f"fig3{c} curve {method}: J={r.cost:.4f} rms/L={r.deviation / L:.4f} "
                  f"({r.time_s:.1f} s)", flush=True)
        g2 = curve_results[(c, "gradient")]
        ivp = ivp_check(sc2.arm, g2.gamma, Zs)
        J_ivp = float(np.sum(np.asarray(term.weights) * np.sum((ivp - pts) ** 2, axis=1)))
        st = intrinsic_strains(sc2.arm, g2.gamma, np.linspace(0, L, 11))
        checks.append(
            f"| ({c}) (ii) | {fmt_gamma(g2.gamma)} | J = {J_ivp:.6f} (solver {g2.cost:.6f}) | "
            f"{np.max(np.linalg.norm(st.u_hat, axis=-1)):.4f} | - |")

    # ---- figures
    plt = pyplot()
    fig = plt.figure(figsize=(11, 10))
    for k, c in enumerate(CASES):
        P = Problem.from_scenario(load_scenario(ROOT / "models" / "scenarios"
                                                / f"fig3{c}_obstacle.toml"))
        ax = fig.add_subplot(2, 2, k + 1, projection="3d")
        p = paths[c]
        plot_path(ax, P, p.s, p.gamma, view=(25.0, -35.0),
                  title=f"Fig. 3({c}) (i), alpha2 = {CASES[c]}: obstacle-aware path "
                        f"({'clear' if p.clear else 'NOT clear'})")
    fig.tight_layout()
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURES / "fig3_obstacle.png", dpi=110)
    plt.close(fig)
    colliding = [c for c in CASES if paths[c].scaling.collides]
    if colliding:
        fig = plt.figure(figsize=(5.5 * len(colliding), 5))
        for k, c in enumerate(colliding):
            P = Problem.from_scenario(load_scenario(ROOT / "models" / "scenarios"
                                                    / f"fig3{c}_obstacle.toml"))
            g = obstacle_results[(c, "gradient")].gamma
            ax = fig.add_subplot(1, len(colliding), k + 1, projection="3d")
            where = ", ".join(f"[{a:.2f}, {b:.2f}]" for a, b in paths[c].scaling.collisions)
            plot_path(ax, P, np.array([0.0, 1.0]), np.stack([np.zeros_like(g), g]),
                      view=(25.0, -35.0),
                      title=f"Fig. 3({c}): plain scaling s Gamma_G\ncollides for s in {where}")
        fig.tight_layout()
        fig.savefig(FIGURES / "fig3_scaling_collision.png", dpi=110)
        plt.close(fig)
    fig = plt.figure(figsize=(11, 10))
    for k, c in enumerate(CASES):
        P2 = Problem.from_scenario(load_scenario(ROOT / "models" / "scenarios"
                                                 / f"fig3{c}_curve.toml"))
        g = curve_results[(c, "gradient")].gamma
        ax = fig.add_subplot(2, 2, k + 1, projection="3d")
        plot_path(ax, P2, np.array([0.0, 1.0]), np.stack([np.zeros_like(g), g]),
                  view=(25.0, -35.0),
                  title=f"Fig. 3({c}) (ii), alpha2 = {CASES[c]}: J = "
                        f"{curve_results[(c, 'gradient')].cost:.3f}")
    fig.tight_layout()
    fig.savefig(FIGURES / "fig3_curve.png", dpi=110)
    plt.close(fig)

    body = f"""
Generated by `python scripts/reproduce_fig3.py --starts {args.starts} --nm-starts
{args.nm_starts} --seed {args.seed} --steps {args.steps}` ({time.strftime('%Y-%m-%d')}, Python
{platform.python_version()}, {platform.machine()}, {time.perf_counter() - t_start:.0f} s in
all). Two rings, inner `0.2 <= R <= 0.3`, outer `0.3 <= R <= 0.4` (twin's choice), filled,
`-8 <= gamma <= 0`, `|u_hat(Z)| <= 2.2` at `Z = 0, 1, ..., 10`. Obstacle: infinite vertical
cylinder of radius 0.5 through `(2.0, 2.5, 0)`, grown by `R0 = 0.4`.

**Table I, Fig. 3 objective (i)**, endpoint `(L, L, L)/3` around the cylinder (`miss` =
`|r(L) - r_G| / L`; clearance = certified lower bound on `phi(r(Z)) - R0` over all `Z`):

{table(["case", "alpha2 (inner + outer)", "method", "starts", "minimising Gamma", "J",
         "miss", "L_Gamma / L", "max norm u_hat", "clearance", "feasible", "reached",
         "time (s)"], ob_rows)}

**Paths to the objective (i) goal** (gradient answer). "scaling collides" lists the `s`
intervals where `s Gamma_G` hits the obstacle, with the smallest body clearance over 400 poses
x 2001 `Z` samples; the chain is the obstacle-aware chain of sub-problems, certified
(`clear`) by twin and re-checked here on 400 poses x 2001 `Z` samples (`min clearance`):

{table(["case", "scaling collides for s in", "scaling min clearance", "chain", "waypoints",
         "chain certified clear", "chain min clearance", "chain ends at the goal pose",
         "time (s)"],
        path_rows)}

**Table I, Fig. 3 objective (ii)**, target curve at 17 points (`rms` = RMS point distance / L,
`tip` = `|r(L) - r_G(3)| / L`):

{table(["case", "alpha2 (inner + outer)", "method", "starts", "minimising Gamma", "J", "rms",
         "tip", "L_Gamma / L", "max norm u_hat", "time (s)"], curve_rows)}

**Independent verification** (gradient answers): `solve_ivp` (DOP853, rtol 1e-11) on the
answer's strains gives the miss / L for (i) and the cost J for (ii); `|u_hat|` on the
constraint grid (`max norm u_hat`); the body clearance on 20001 `Z` samples:

{table(["case", "Gamma", "solve_ivp", "max norm u_hat(Z_j)", "clearance (20001 Z)"],
        checks)}

![Fig. 3 (i): obstacle-aware paths](figures/fig3_obstacle.png)

![Fig. 3 (i): where plain scaling collides](figures/fig3_scaling_collision.png)

![Fig. 3 (ii): target curve](figures/fig3_curve.png)
"""
    write_section("fig3", body)
    print(f"wrote docs/paper_reproduction.md (fig3 section) and docs/figures/fig3_*.png "
          f"in {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
