"""The Monte Carlo table of docs/control.md: P(goal met) of the default plan open loop, and
closed loop (without and with parameter estimation) by the number of measurements.

    python scripts/closed_loop_monte_carlo.py [--samples 200] [--twin-samples 50]

Each row is the same run as ``twin validate models/scenarios/default_monte_carlo.toml
--under-loads --monte-carlo K [--closed-loop --noise 0.01 [--estimate ...] [--in-twin]]``
(seed 0 of [monte_carlo]; measurement noise 1e-3 L = 0.01); the plant of a sample is the
loaded statics of its perturbed arm, or its MuJoCo twin in the ``--in-twin`` row. Prints a
Markdown table.
"""

from __future__ import annotations

import argparse

from twin.analysis.monte_carlo import monte_carlo
from twin.loop.closed_loop import ControlSettings
from twin.spec.scenario import load_scenario

SCENARIO = "models/scenarios/default_monte_carlo.toml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--twin-samples", type=int, default=50, help="0: no twin row")
    ap.add_argument("--iterations", type=int, default=6)
    args = ap.parse_args(argv)
    sc = load_scenario(SCENARIO)
    L = sc.arm.length
    noise = 1e-3 * L
    K, M = args.samples, args.iterations
    open_, _ = monte_carlo(sc, K, under_loads=True)
    head = ("| run | samples | " + " | ".join(f"m = {m}" for m in range(1, M + 1))
            + " | P(met) [95 % CI] | measurements (mean) | controller ms, wall (median / max) "
            "| controller ms, CPU (median / max) |")
    print(head)
    print("|" + "---|" * (M + 6))
    lo, hi = open_.interval
    print(f"| open loop (the plan) | {K} | " + " | ".join("" for _ in range(M))
          + f" | {open_.probability:.3f} [{lo:.3f}, {hi:.3f}] | 1 | - | - |")
    rows = [("closed loop", (), False, K), ("closed loop, estimate gain", ("gain",), False, K),
            ("closed loop, estimate young, gain, payload, tilt",
             ("young", "gain", "payload", "tilt"), False, K)]
    if args.twin_samples:
        rows.append(("closed loop on the twin (N = 40)", (), True, args.twin_samples))
    for name, est, in_twin, n in rows:
        res, _ = monte_carlo(sc, n, under_loads=True, gamma=open_.gamma, in_twin=in_twin,
                             closed_loop=ControlSettings(iterations=M, estimate=est,
                                                         noise=noise), noise=noise)
        d = res.to_dict()["closed_loop"]
        lo, hi = res.interval
        by = " | ".join(f"{b['probability']:.3f}" for b in d["by_measurements"])
        print(f"| {name} | {n} | {by} | {res.probability:.3f} [{lo:.3f}, {hi:.3f}] | "
              f"{d['measurements_mean']:.2f} | {d['controller_ms_median']:.1f} / "
              f"{d['controller_ms_max']:.1f} | {d['controller_cpu_ms_median']:.1f} / "
              f"{d['controller_cpu_ms_max']:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
