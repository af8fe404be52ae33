"""Convergence study of the MuJoCo twin against the intrinsic shape and the loaded statics.

For each case (an arm of the paper, an activation, a gravity number and direction) the twin is
settled at N = 10, 20, 40, 80 segments and its tip compared with

* unloaded: the intrinsic shape (docs/physics.md Sec. 4): node and tip-frame errors (exact by
  construction), and the largest distance of the intrinsic curve from the capsule chords
  (second order: the price of straight segments);
* gravity: the loaded Kirchhoff rod (twin.model.statics, RKMK4 with 400 intervals, itself
  accurate to ~1e-9 L).

Errors are |tip_twin - tip_ref| / L. The observed order is log2(e(N/2) / e(N)). Both joint
representations are measured ("ball_twist", the default, and "hinges").

    python scripts/twin_convergence.py [--quick] [--settle-scan]

``--quick`` runs N = 10, 20, 40 and only the default representation. ``--settle-scan`` prints
instead the steps needed to come within 1e-6 L of the equilibrium against timestep and damping
(fig2b, G = 5, N = 40).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from twin.model.kinematics import intrinsic_shape
from twin.model.rod import equilibrium
from twin.model.strains import intrinsic_strains
from twin.sim import Twin, TwinParams, params_for_gravity_number, settle, time_scale
from twin.spec.arm import load_arm

ARMS = Path(__file__).resolve().parents[1] / "models" / "arms"

#: (label, arm, gamma, gravity number G, gravity direction)
CASES = [
    ("fig2a contracted+bent", "fig2a", [-4.0, -2.0, -2.0], 5.0, (0.0, -1.0, 0.0)),
    ("fig2b curved+twisted", "fig2b", [-1.0, -0.5, -2.0], 5.0, (0.0, -1.0, 0.0)),
    ("fig2c curved+twisted", "fig2c", [-1.0, -2.0, -0.5], 10.0, (0.0, -1.0, 0.0)),
    ("fig2d twisted", "fig2d", [-2.0, -1.0, 0.0], 2.0, (-1.0, 0.0, 0.0)),
    ("fig3c two rates", "fig3c", [-1.0, -0.5, -2.0, -3.0, 0.0, -1.0], 5.0, (0.0, -1.0, 0.0)),
    ("fig3d hanging", "fig3d", [-2.0, 0.0, -1.0, -1.0, -3.0, 0.0], 10.0, (0.0, 0.0, 1.0)),
]


def params_for(arm, G, direction, N, representation="auto"):
    """Twin parameters with gravity number ``G = rho g A L^3 / (E I)`` along ``direction``."""
    return params_for_gravity_number(arm, G, direction, n_segments=N,
                                     representation=representation)


def chord_sagitta(arm, gamma, N):
    """Largest distance of the intrinsic curve from the chords of an N-segment chain."""
    Z = np.linspace(0, arm.length, 8 * N + 1)
    r = intrinsic_shape(arm, gamma, Z).r
    worst = 0.0
    for k in range(N):
        a, b = r[8 * k], r[8 * k + 8]
        t = (b - a) / np.linalg.norm(b - a)
        q = r[8 * k: 8 * k + 9] - a
        worst = max(worst, float(np.max(np.linalg.norm(q - (q @ t)[:, None] * t, axis=1))))
    return worst


def settle_scan(max_steps=600):
    """Steps until the tip stays within 1e-6 L of a long run's, for timestep and damping in
    units of ``tau1`` (fig2b curved and twisted, G = 5, N = 40)."""
    arm = load_arm(ARMS / "fig2b.toml")
    g = np.array([-1.0, -0.5, -2.0])
    base = params_for_gravity_number(arm, 5.0, n_segments=40)
    tau1 = time_scale(arm, base)

    def tips(dt, damping, steps):
        tw = Twin(arm, replace(base, timestep=dt * tau1, damping=damping * tau1), g)
        out = []
        for _ in range(steps):
            tw.step()
            tw.forward()
            out.append(tw.tip_position())
        return np.array(out)

    ref = tips(0.1, 1.0, 3000)[-1]
    dampings = (0.1, 0.3, 1.0, 3.0)
    print("| timestep / tau1 (rows), damping / tau1 (columns) | "
          + " | ".join(f"{d:g}" for d in dampings) + " |")
    print("|---|" + "---|" * len(dampings))
    for dt in (0.03, 0.1, 0.3, 1.0, 3.0):
        row = []
        for d in dampings:
            err = np.linalg.norm(tips(dt, d, max_steps) - ref, axis=1) / arm.length
            late = np.nonzero(err > 1e-6)[0]
            n = int(late[-1]) + 1 if len(late) else 0
            row.append(f"> {max_steps}" if n >= max_steps else str(n))
        print(f"| {dt:g} | " + " | ".join(row) + " |", flush=True)


def order(errs):
    return [np.log2(a / b) if a > 0 and b > 0 else float("nan")
            for a, b in zip(errs[:-1], errs[1:], strict=True)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--settle-scan", action="store_true",
                    help="steps to settle against timestep and damping")
    args = ap.parse_args(argv)
    if args.settle_scan:
        return settle_scan()
    Ns = (10, 20, 40) if args.quick else (10, 20, 40, 80)
    reps = ("auto",) if args.quick else ("auto", "hinges")

    print("## Unloaded: twin vs intrinsic shape (errors / L)\n")
    print("| case | zeta_hat | N | tip | max node | tip frame | chord sagitta |")
    print("|---|---|---|---|---|---|---|")
    for label, name, gamma, _, _ in CASES:
        arm = load_arm(ARMS / f"{name}.toml")
        g = np.asarray(gamma)
        zh = float(intrinsic_strains(arm, g, [0.0]).zeta_hat[0])
        for N in Ns:
            tw = Twin(arm, TwinParams(n_segments=N))
            res = settle(tw, g)
            sh = intrinsic_shape(arm, g, np.linspace(0, arm.length, N + 1))
            L = arm.length
            print(f"| {label} | {zh:.3f} | {N} | {np.linalg.norm(res.tip - sh.r[-1]) / L:.1e} | "
                  f"{np.max(np.linalg.norm(res.centerline - sh.r, axis=1)) / L:.1e} | "
                  f"{np.max(np.abs(res.tip_frame - sh.D[-1])):.1e} | "
                  f"{chord_sagitta(arm, g, N) / L:.1e} |")

    print("\n## Under gravity: twin vs loaded statics (tip error / L, observed order)\n")
    print("| case | G | representation | " + " | ".join(f"N={N}" for N in Ns)
          + " | order | ms to settle (N=40) |")
    print("|---|---|---|" + "---|" * len(Ns) + "---|---|")
    for label, name, gamma, G, direction in CASES:
        arm = load_arm(ARMS / f"{name}.toml")
        g = np.asarray(gamma)
        ref = equilibrium(arm, g, params_for(arm, G, direction, 40).loads, n_steps=400)
        for rep in reps:
            errs, ms = [], float("nan")
            for N in Ns:
                tw = Twin(arm, params_for(arm, G, direction, N, rep))
                t0 = time.perf_counter()
                res = settle(tw, g, max_steps=5000, tol=1e-8)
                if N == 40:
                    ms = 1e3 * (time.perf_counter() - t0)
                if not res.settled:
                    raise RuntimeError(f"{label} N={N} {rep}: did not settle")
                errs.append(float(np.linalg.norm(res.tip - ref.r[-1])) / arm.length)
            o = order(errs)
            print(f"| {label} | {G:g} | {tw.representation} | "
                  + " | ".join(f"{e:.1e}" for e in errs)
                  + f" | {', '.join(f'{x:.2f}' for x in o)} | {ms:.0f} |", flush=True)


if __name__ == "__main__":
    main()
