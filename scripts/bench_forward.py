"""Forward-model speed: twin's closed form / Magnus evaluator against a solve_ivp baseline.

Times per activation for one call and for batches of 1, 1e3, 1e5 activations, for the tip only
and for a 17-point centerline, on a one-ring (Fig. 2(b), closed form) and a two-ring (Fig. 3(c),
sixth-order Magnus) arm. The baseline integrates Eq. 1 with scipy's DOP853 at rtol 1e-10 (the
accuracy class of twin's default) for a few activations in the same run.

    python scripts/bench_forward.py [--max-batch 100000] [--markdown]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from twin.model.kinematics import intrinsic_shape, tip
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the slow references live in tests/
from tests.reference import shape_ivp  # noqa: E402


def baseline(arm, gamma, Z):
    """Eq. 1 by scipy's DOP853 at rtol 1e-10 (tests/reference.py)."""
    return shape_ivp(arm, gamma, Z, rtol=1e-10, atol=1e-12)


def per_call(fn, budget=0.5):
    fn()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < budget or n < 3:
        fn()
        n += 1
    return (time.perf_counter() - t0) / n


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-batch", type=int, default=100_000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for name in ("fig2b", "fig3c"):
        arm = load_arm(ROOT / "models" / "arms" / f"{name}.toml")
        for label, Z in (("tip", np.array([arm.length])),
                         ("17-point centerline", np.linspace(0, arm.length, 17))):
            g1 = rng.uniform(-3, 0, arm.n_gamma)
            t_base = np.median([per_call(lambda g=g, a=arm, z=Z: baseline(a, g, z), 0.2)
                                for g in rng.uniform(-3, 0, (3, arm.n_gamma))])
            for B in (1, 1000, args.max_batch):
                g = g1 if B == 1 else rng.uniform(-3, 0, (B, arm.n_gamma))
                t = per_call(lambda g=g, a=arm, z=Z: intrinsic_shape(a, g, z),
                             0.5 if B < 10**4 else 0.0)
                rows.append((name, label, B, t, t / B, t_base, t_base / (t / B)))
                print(f"{name:6s} {label:20s} batch {B:>7d}: {t * 1e3:10.3f} ms/call "
                      f"{t / B * 1e6:10.3f} us/activation   solve_ivp {t_base * 1e3:8.2f} ms "
                      f"-> {t_base / (t / B):8.0f}x", flush=True)
    # one activation's tip through the scalar path (a controller's inner loop)
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
    g1 = rng.uniform(-3, 0, arm.n_gamma)
    t_tip = per_call(lambda: tip(arm, g1), 0.5)
    print(f"fig2b tip(), one activation: {t_tip * 1e6:.2f} us")
    # the Julia comparison point: 2 million unloaded tips of a one-ring arm
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
    g = rng.uniform(-4, 0, (2_000_000, arm.n_gamma))  # [-8, 0] includes zeta_hat <= 0
    t0 = time.perf_counter()
    for chunk in np.array_split(g, 20):
        intrinsic_shape(arm, chunk, np.array([arm.length]))
    t2m = time.perf_counter() - t0
    print(f"2,000,000 one-ring tips: {t2m:.2f} s")
    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
               f"Python {platform.python_version()}, numpy {np.__version__}")
    print("\n| arm | output | batch | ms per call | us per activation | solve_ivp ms | speed-up |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, label, B, t, tb, base, ratio in rows:
        print(f"| {name} | {label} | {B} | {t * 1e3:.3f} | {tb * 1e6:.3f} | {base * 1e3:.2f} "
              f"| {ratio:.0f}x |")
    print(f"\nOne fig2b tip through `twin.tip` (scalar path): {t_tip * 1e6:.2f} us.")
    print(f"\n2,000,000 one-ring tips (gamma in [-4, 0]): {t2m:.2f} s. Machine: {machine}.")


if __name__ == "__main__":
    main()
