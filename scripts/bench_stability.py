"""Cost of the stiffness stability test of a settled twin (twin.loop.dynamic.equilibrium_stability)
by N, against the previous implementation in the same run: ``K`` from ``mjd_inverseFD`` (MuJoCo's
whole inverse dynamics per column) and a generalised ``eigh`` always, against ``K`` from O(N)
static-force differences (twin.sim.warm.tangent_stiffness) and a Cholesky test first.

    python scripts/bench_stability.py --segments 20 40 80 160

Prints, per N, the best of ``--rounds`` process-CPU times of each and their ratio, and checks that
both give the same verdict (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import mujoco
import numpy as np
from scipy.linalg import eigh

from twin.loop.dynamic import equilibrium_stability
from twin.sim import Twin, settle
from twin.sim.params import params_from_scenario
from twin.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def previous(tw: Twin) -> bool:
    """The test as it was: ``mjd_inverseFD`` and the eigenproblem (stable?)."""
    m, d = tw.model, tw.data
    K, M = np.zeros((m.nv, m.nv)), np.zeros((m.nv, m.nv))
    mujoco.mjd_inverseFD(m, d, 1e-6, 0, K, None, None, None, None, None, None)
    mujoco.mj_fullM(m, d, M)
    lam = eigh(0.5 * (K + K.T), M, eigvals_only=True)
    return bool(np.all(np.sqrt(np.maximum(-lam, 0.0)) * m.opt.timestep <= np.log1p(1e-4)))


def best(fn, rounds: int) -> tuple[float, object]:
    out, t = None, np.inf
    for _ in range(rounds):
        t0 = time.process_time()
        out = fn()
        t = min(t, time.process_time() - t0)
    return t, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, nargs="+", default=[20, 40, 80, 160])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--scenario", default=str(ROOT / "models" / "scenarios" / "default.toml"))
    a = ap.parse_args()
    sc = load_scenario(a.scenario)
    print(f"{'N':>5} {'nv':>5} {'previous s':>11} {'now s':>8} {'ratio':>7}  verdicts")
    for n in a.segments:
        p = dataclasses.replace(params_from_scenario(sc), n_segments=n)
        g = np.array([-1.0, -0.5, -2.0])[: sc.arm.n_gamma]
        tw = Twin(sc.arm, p, g)
        assert settle(tw, g).settled
        t_old, s_old = best(lambda tw=tw: previous(tw), a.rounds)
        t_new, s_new = best(lambda tw=tw: equilibrium_stability(tw, "stiffness"), a.rounds)
        same = "same" if s_old == s_new.stable else "DIFFER"
        print(f"{n:5d} {tw.model.nv:5d} {t_old:11.4f} {t_new:8.4f} {t_old / t_new:7.1f}  {same}")


if __name__ == "__main__":
    main()
