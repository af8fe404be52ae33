"""Calibration recovery study (docs/calibration.md): the issue's perturbations, many seeds.

A loaded 0.3 m SI arm (models/arms/si_one_ring.toml under gravity along -x, with and without a
20 g payload) with Young's modulus x 1.3, helix angle + 5 degrees, gains 1.2 / 0.8 / 1.1 and a
tilted, shifted base; markers every 5 cm with 0.5 mm Gaussian noise and 5 % gross outliers.
For each noise seed the fit of young, helix_angle, gain and base_pose is repeated; printed per
parameter: the largest |estimate - truth| / std error over the seeds, and the spread of the
estimates over the mean reported standard error (1 for honest standard errors).

    python scripts/calibration_study.py [SEEDS]      # default 8 (about 10 s a seed here)
    python scripts/calibration_study.py SEEDS RAD    # tip orientations measured too, with
                                                     # RAD noise per rotation-vector component
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from twin.control.calibrate import apply, calibrate, parameters, synthetic_run
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[1]
FIT = ["young", "helix_angle", "gain", "base_pose"]
GRAVITY = (-9.81, 0.0, 0.0)
NOISE = 5e-4


def main(seeds: int = 8, tip_noise: float | None = None) -> None:
    arm = load_arm(ROOT / "models" / "arms" / "si_one_ring.toml")
    r = arm.rings[0]
    truth = np.array([1.3 * r.young, r.helix_angle + math.radians(5.0), 1.2, 0.8, 1.1,
                      0.01, -0.02, 0.005, 0.001, 0.002, -0.001])
    G = np.random.default_rng(0).uniform(-0.5, 0.0, (6, 3))
    G = np.concatenate([G, G])
    payload = np.r_[np.zeros(6), np.full(6, 0.02)]
    Z = np.linspace(0.05, 0.3, 6)
    probe = synthetic_run(arm, G[:1], Z, gravity=GRAVITY, payload=0.0)
    params = parameters(arm, probe, FIT)
    true = apply(arm, params, truth)[0]
    est, se, outl = [], [], []
    t0 = time.perf_counter()
    for seed in range(seeds):
        d = synthetic_run(true, G, Z, noise=NOISE, seed=seed, outliers=0.05, gravity=GRAVITY,
                          payload=payload, base_rotation=truth[5:8], base_translation=truth[8:],
                          tip_noise=tip_noise)
        res = calibrate(arm, d, FIT, noise=NOISE)
        est.append(res.estimates)
        se.append(res.std_errors)
        outl.append(len(res.outliers))
    est, se = np.array(est), np.array(se, dtype=float)
    print(f"{seeds} seeds, {time.perf_counter() - t0:.1f} s; outliers rejected per fit: {outl}")
    print(f"{'parameter':<22}{'truth':>12}{'mean est':>12}{'mean se':>11}{'max|z|':>8}"
          f"{'spread/se':>10}")
    for j, p in enumerate(params):
        z = np.max(np.abs(est[:, j] - truth[j]) / se[:, j])
        ratio = est[:, j].std(ddof=1) / se[:, j].mean()
        print(f"{p.name:<22}{truth[j]:>12.6g}{est[:, j].mean():>12.6g}{se[:, j].mean():>11.3g}"
              f"{z:>8.2f}{ratio:>10.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 8,
         float(sys.argv[2]) if len(sys.argv) > 2 else None)
