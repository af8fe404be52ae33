"""Benchmark the MuJoCo twin: step rate, rest-update cost, time to settle, batch throughput.

    python scripts/bench_twin.py [--markdown] [--batch 16]

Arm fig2b with gamma = (-1, -0.5, -2) (curved and twisted), gravity number 5 transverse, the
default parameters (discrete integrator, timestep tau1/2, damping tau1, ball_twist joints).
Wall-clock times on this machine; the load average is printed because the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from twin.sim import Twin, params_for_gravity_number, settle, settle_batch
from twin.sim.rest import rest_configuration
from twin.spec.arm import load_arm

ARM = Path(__file__).resolve().parents[1] / "models" / "arms" / "fig2b.toml"
GAMMA = np.array([-1.0, -0.5, -2.0])


def best_of(fn, repeat=5):
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--batch", type=int, default=16, help="activations in the batch benchmark")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args(argv)
    arm = load_arm(ARM)
    print(f"mujoco {mujoco.__version__}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}\n")

    print("| N | nv | steps/s | ms/step | ms/step (hinges) | rest update (ms) | steps to settle "
          "| ms to settle |")
    print("|---|---|---|---|---|---|---|---|")
    for N in (20, 40, 80):
        tw = Twin(arm, params_for_gravity_number(arm, 5.0, n_segments=N), GAMMA)
        n = 400 if N < 80 else 100
        t_step = best_of(lambda tw=tw, n=n: mujoco.mj_step(tw.model, tw.data, n), 3) / n
        th = Twin(arm, params_for_gravity_number(arm, 5.0, n_segments=N,
                                                 representation="hinges"), GAMMA)
        t_hinges = best_of(lambda th=th, n=n: mujoco.mj_step(th.model, th.data, n), 3) / n
        def update(tw=tw, N=N):
            tw.apply_rest(rest_configuration(arm, GAMMA, N), GAMMA)

        t_update = best_of(lambda u=update: [u() for _ in range(20)], 3) / 20
        res = settle(tw, GAMMA)
        t_settle = best_of(lambda tw=tw: settle(tw, GAMMA), 3)
        print(f"| {N} | {tw.model.nv} | {1 / t_step:,.0f} | {1e3 * t_step:.3f} | "
              f"{1e3 * t_hinges:.3f} | {1e3 * t_update:.3f} | {res.steps} | "
              f"{1e3 * t_settle:.1f} |", flush=True)

    rng = np.random.default_rng(0)
    G = rng.uniform(-3.0, 0.0, size=(args.batch, arm.n_gamma))
    print(f"\nbatch settle of {args.batch} activations, N = 40:\n")
    print("| mode | s | settles/s | speed-up |")
    print("|---|---|---|---|")
    tw = Twin(arm, params_for_gravity_number(arm, 5.0, n_segments=40))
    t_serial = best_of(lambda: [settle(tw, g) for g in G], 2)
    print(f"| serial | {t_serial:.3f} | {args.batch / t_serial:.1f} | 1.00 |")
    for nt in (1, 2):
        t_b = best_of(lambda nt=nt: settle_batch(tw, G, nthread=nt), 2)
        print(f"| settle_batch, {nt} thread{'s' if nt > 1 else ''} | {t_b:.3f} | "
              f"{args.batch / t_b:.1f} | {t_serial / t_b:.2f} |")
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
