"""Time to static equilibrium: the MuJoCo twin against PyElastica's dynamic Cosserat rod.

    python scripts/bench_twin_vs_pyelastica.py [--pe-python /tmp/pe/bin/python] [--markdown]
        [-- extra arguments for bench_pyelastica.py, e.g. --dt 0.22 --nu-factor 2]

The straight cantilever: arm fig2a at ``gamma = 0`` (L = 10, radius 0.4, E = 1, nu = 0.5),
gravity number ``rho g A L^3 / (E I) = 5`` transverse, N = 40 segments / elements. The twin runs
here (``settle`` with default parameters, tolerance 1e-6 L, best of 3); PyElastica runs in its
own interpreter (``scripts/bench_pyelastica.py --json``, PositionVerlet + AnalyticalLinearDamper
with the largest stable dt and the fastest damping it finds). Both tips are compared with the
continuous statics solver (``twin.model.rod.equilibrium``). Time scales differ
(PyElastica uses density 1, the twin ``params_for_gravity_number``'s density with ``|g| = 1``);
the problem is the same in nondimensional form and the step counts do not depend on it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from twin.model.rod import equilibrium
from twin.sim import Twin, params_for_gravity_number, settle
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "models" / "arms" / "fig2a.toml"
EQ_TOL = 1e-4


def twin_run(arm, N=40, repeat=3):
    gamma = np.zeros(arm.n_gamma)
    tw = Twin(arm, params_for_gravity_number(arm, 5.0, n_segments=N), gamma)
    res = settle(tw, gamma)
    walls = []
    for _ in range(repeat):
        t = time.perf_counter()
        settle(tw, gamma)
        walls.append(time.perf_counter() - t)
    tips = []

    def record(twin, k):
        twin.forward()
        tips.append(twin.tip_position().copy())

    settle(tw, gamma, on_step=record)  # untimed: steps until within EQ_TOL L of the final tip
    far = np.linalg.norm(np.array(tips) - res.tip, axis=1) > EQ_TOL * arm.length
    k_eq = int(np.nonzero(far)[0][-1] + 1) if far.any() else 0
    return dict(wall_settle_s=min(walls), steps=res.steps, steps_eq=k_eq, tip=res.tip.tolist(),
                settled=res.settled)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--pe-python", default="/tmp/pe/bin/python",
                    help="interpreter with PyElastica installed")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("pe_args", nargs="*", help="passed to bench_pyelastica.py")
    args = ap.parse_args(argv)
    arm = load_arm(ARM)
    L = arm.length
    print(f"mujoco {mujoco.__version__}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}")
    ref = equilibrium(arm, np.zeros(arm.n_gamma),
                      params_for_gravity_number(arm, 5.0, n_segments=40).loads)
    ref_tip = ref.r[-1]
    tw = twin_run(arm)

    pe = None
    if not Path(args.pe_python).exists():
        print(f"{args.pe_python} not found: PyElastica part skipped")
    else:
        out = subprocess.run([args.pe_python, str(ROOT / "scripts" / "bench_pyelastica.py"),
                              "--json", *args.pe_args], capture_output=True, text=True)
        sys.stderr.write(out.stderr)
        lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
        if out.returncode != 0 or not lines:
            print(f"PyElastica run gave no result:\n{out.stdout}")
        else:
            pe = json.loads(lines[-1])
    print(f"pyelastica {pe['version'] if pe else '-'}; statics tip deflection/L "
          f"{-ref_tip[1] / L:.5f}\n")

    def dev(tip):
        return np.linalg.norm(np.asarray(tip) - ref_tip) / L

    print("| code | settings | steps to 1e-4 L | steps to rest | ms to 1e-4 L | ms to rest "
          "| tip deflection / L | tip error vs statics / L |")
    print("|---|---|---|---|---|---|---|---|")
    tw_eq = tw["wall_settle_s"] * tw["steps_eq"] / tw["steps"]
    print(f"| twin (MuJoCo) | N = 40, default `settle` | {tw['steps_eq']} | {tw['steps']} "
          f"| ~{1e3 * tw_eq:.0f} | {1e3 * tw['wall_settle_s']:.1f} | {-tw['tip'][1] / L:.5f} "
          f"| {dev(tw['tip']):.1e} |")
    if pe:
        print(f"| PyElastica | n_elem = 40, dt = {pe['dt']}, nu_d = {pe['nu_factor']:.2f} "
              f"omega1 | {pe['steps_eq']} | {pe['steps']} | {1e3 * pe['wall_eq_s']:.0f} "
              f"| {1e3 * pe['wall_settle_s']:.0f} | {pe['deflection'] / L:.5f} "
              f"| {dev(pe['tip']):.1e} |")
        print(f"\nratio PyElastica / twin: {pe['wall_eq_s'] / tw['wall_settle_s']:.1f}x "
              f"(PyElastica to 1e-4 L vs a whole twin settle to 1e-6 L), "
              f"{pe['wall_settle_s'] / tw['wall_settle_s']:.1f}x (both to rest); "
              f"{pe['ms_per_step']:.4f} ms/step PyElastica")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
