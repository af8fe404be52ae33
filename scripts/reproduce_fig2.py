"""Reproduce the paper's Fig. 2 (one ring, endpoint (L, L, L)/3) with both solvers.

For each case (a)-(d) (models/scenarios/fig2a..d.toml) this runs the gradient solver and the
Nelder-Mead baseline with many seeded starts, tabulates what the paper's Table I reports
(minimising activations, J, endpoint deviation / L, contraction ratio L_Gamma / L), lists the
distinct local optima, verifies the best answer independently (scipy solve_ivp on Eq. 1 with
the answer's strains; the constraints evaluated directly) and draws the paper-style figure
(translucent poses of Gamma(s) = s Gamma_G at s = 0, 0.25, 0.5, 0.75, 1 and the target).

Writes the "Fig. 2" section of docs/paper_reproduction.md (between its markers) and
docs/figures/fig2.png, docs/figures/fig2_local_optima.png.

    python scripts/reproduce_fig2.py [--starts 256] [--nm-starts 64]
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
import time
from pathlib import Path

import numpy as np

from twin.control.problem import Problem
from twin.control.solver import solve
from twin.model.strains import intrinsic_strains
from twin.viz import pyplot
from twin.viz.paths import plot_path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the slow references live in tests/
from tests.reference import shape_ivp  # noqa: E402

DOC = ROOT / "docs" / "paper_reproduction.md"
FIGURES = ROOT / "docs" / "figures"
CASES = {"a": "0", "b": "pi/8", "c": "-pi/8", "d": "pi/5"}
#: The paper's reported misses (|r(L) - r_G| / L), docs/physics.md Sec. 7.
PAPER_MISS = {"a": 0.0, "b": 0.0, "c": 0.027, "d": 0.085}


def full(problem: Problem) -> Problem:
    """The problem with every group of starts polished (the complete list of local optima)."""
    return dataclasses.replace(problem, settings=dataclasses.replace(problem.settings,
                                                                     polish_all=True))


def fmt_gamma(g) -> str:
    return "(" + ", ".join(f"{v:.4f}" for v in np.asarray(g)) + ")"


def ivp_check(arm, gamma, Z):
    """Integrate Eq. 1 (r' = zeta d3, D' = zeta D [u]) with DOP853 at rtol 1e-11 on the
    answer's strains (tests/reference.py); returns the centerline at ``Z``."""
    return shape_ivp(arm, gamma, Z, rtol=1e-11, atol=1e-12)[0]


def verify(problem: Problem, gamma) -> dict:
    """Independent checks of an answer: the solve_ivp tip and every constraint value."""
    arm = problem.arm
    L = arm.length
    target = np.asarray(problem.objective.terms[0].target) if hasattr(
        problem.objective.terms[0], "target") else None
    r = ivp_check(arm, gamma, np.array([0.0, L]))
    Zc = np.linspace(0.0, L, problem.constraints.u_max_at)
    st = intrinsic_strains(arm, np.asarray(gamma), Zc)
    out = {"ivp_tip": r[-1], "u_max_grid": float(np.max(np.linalg.norm(st.u_hat, axis=-1))),
           "zeta": float(st.zeta_hat[0]), "gamma_in_bounds": bool(
               np.all(np.asarray(gamma) >= np.asarray(problem.constraints.gamma_min) - 1e-12)
               and np.all(np.asarray(gamma) <= np.asarray(problem.constraints.gamma_max) + 1e-12))}
    if target is not None:
        out["ivp_miss_over_L"] = float(np.linalg.norm(r[-1] - target) / L)
    return out


def table(header: list[str], rows: list[str]) -> str:
    """A markdown table from column names and ready-made ``| ... |`` rows."""
    return "\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *rows])


def write_section(marker: str, body: str) -> None:
    """Replace the text between ``<!-- marker:begin -->`` and ``<!-- marker:end -->``."""
    begin, end = f"<!-- {marker}:begin -->", f"<!-- {marker}:end -->"
    text = DOC.read_text() if DOC.exists() else "# Reproducing the paper's experiments\n"
    block = f"{begin}\n{body.rstrip()}\n{end}"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        text = head + block + tail
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=256, help="gradient solver starts")
    ap.add_argument("--nm-starts", type=int, default=64, help="Nelder-Mead starts")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from twin.spec.scenario import load_scenario

    rows, optima_rows, checks, results = [], [], [], {}
    for c, angle in CASES.items():
        sc = load_scenario(ROOT / "models" / "scenarios" / f"fig2{c}.toml")
        P = full(Problem.from_scenario(sc))
        L = sc.arm.length
        for method, starts in (("gradient", args.starts), ("nelder-mead", args.nm_starts)):
            r = solve(P, method=method, starts=starts, seed=args.seed)
            results[(c, method)] = r
            rows.append(
                f"| ({c}) | {angle} | {method} | {starts} | {fmt_gamma(r.gamma)} | "
                f"{r.cost:.3g} | {r.deviation / L:.2e} | {r.contraction_ratio:.4f} | "
                f"{r.constraints['u_hat_max']:.4f} | {'yes' if r.reached else 'no'} | "
                f"{PAPER_MISS[c]:.3f} | {r.time_s:.2f} |")
            print(f"fig2{c} {method}: J={r.cost:.3g} miss/L={r.deviation / L:.3g} "
                  f"zeta={r.contraction_ratio:.4f} ({r.time_s:.2f} s, {len(r.optima)} optima)")
        g = results[(c, "gradient")]
        for o in g.optima[:6]:
            miss = np.linalg.norm(o.endpoint - np.asarray(sc.objective.terms[0].target)) / L
            flag = " (paper's miss)" if abs(miss - PAPER_MISS[c]) < 0.004 and miss > 0.01 else ""
            optima_rows.append(f"| ({c}) | {fmt_gamma(o.gamma)} | {o.cost:.4g} | {miss:.4f}"
                               f"{flag} | {o.count} |")
        v = verify(P, g.gamma)
        checks.append(
            f"| ({c}) | {fmt_gamma(g.gamma)} | {v['ivp_miss_over_L']:.1e} | "
            f"{v['u_max_grid']:.4f} <= 2.2 | {v['zeta']:.4f} | "
            f"{'yes' if v['gamma_in_bounds'] else 'NO'} |")

    # figures: the paper's layout, then the local optima the paper's misses match
    plt = pyplot()
    fig = plt.figure(figsize=(11, 10))
    for k, c in enumerate(CASES):
        sc = load_scenario(ROOT / "models" / "scenarios" / f"fig2{c}.toml")
        P = Problem.from_scenario(sc)
        g = results[(c, "gradient")].gamma
        ax = fig.add_subplot(2, 2, k + 1, projection="3d")
        plot_path(ax, P, np.array([0.0, 1.0]), np.stack([np.zeros(3), g]),
                  title=f"Fig. 2({c}), alpha2 = {CASES[c]}: miss "
                        f"{results[(c, 'gradient')].deviation / sc.arm.length:.1e} L")
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(FIGURES / "fig2.png", dpi=110)
    plt.close(fig)
    fig = plt.figure(figsize=(11, 5))
    for k, c in enumerate(("c", "d")):
        sc = load_scenario(ROOT / "models" / "scenarios" / f"fig2{c}.toml")
        P = Problem.from_scenario(sc)
        L = sc.arm.length
        tgt = np.asarray(sc.objective.terms[0].target)
        local = min((o for o in results[(c, "gradient")].optima
                     if np.linalg.norm(o.endpoint - tgt) / L > 0.01),
                    key=lambda o: abs(np.linalg.norm(o.endpoint - tgt) / L - PAPER_MISS[c]))
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        plot_path(ax, P, np.array([0.0, 1.0]), np.stack([np.zeros(3), local.gamma]),
                  title=f"Fig. 2({c}) local optimum {fmt_gamma(local.gamma)}:\nmiss "
                        f"{np.linalg.norm(local.endpoint - tgt) / L:.4f} L (paper: "
                        f"{PAPER_MISS[c]} L)")
    fig.tight_layout()
    fig.savefig(FIGURES / "fig2_local_optima.png", dpi=110)
    plt.close(fig)

    body = f"""
Generated by `python scripts/reproduce_fig2.py --starts {args.starts} --nm-starts
{args.nm_starts} --seed {args.seed}` ({time.strftime('%Y-%m-%d')}, Python
{platform.python_version()}, {platform.machine()}). Constraints as in the paper:
`-8 <= gamma <= 0`, `|u_hat(Z)| <= 2.2` at `Z = 0, 1, ..., 10`; target `(L, L, L)/3`, end
orientation free.

**Table I, Fig. 2 cases** (`miss` = `|r(L) - r_G| / L`, `zeta_hat` = `L_Gamma / L`):

{table(["case", "alpha2", "method", "starts", "minimising Gamma", "J", "miss",
         "L_Gamma / L", "max norm u_hat", "reached", "paper's miss", "time (s)"], rows)}

**Distinct local optima found by the gradient solver** (best six per case; `starts` = how many
of the {args.starts} starts ended there):

{table(["case", "Gamma", "J", "miss", "starts"], optima_rows)}

**Independent verification of the best answers**: Eq. 1 integrated by `scipy.integrate.solve_ivp`
(DOP853, rtol 1e-11) on the answer's strains, and the constraints evaluated directly on the
strains:

{table(["case", "Gamma", "solve_ivp miss / L", "max norm u_hat(Z_j)", "zeta_hat",
         "bounds hold"], checks)}

![Fig. 2 reproduced](figures/fig2.png)

![The local optima that match the paper's misses](figures/fig2_local_optima.png)
"""
    write_section("fig2", body)
    print(f"wrote {DOC.relative_to(ROOT)} (fig2 section) and docs/figures/fig2*.png")


if __name__ == "__main__":
    main()
