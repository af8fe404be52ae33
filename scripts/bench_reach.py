"""Benchmark reachability clouds (twin/analysis/reach.py); results in docs/benchmarks.md.

    python scripts/bench_reach.py                      # 2M one-ring (fig2b), two-ring (fig3c)
    python scripts/bench_reach.py --two-ring-samples 200000   # measure 200k and extrapolate
    python scripts/bench_reach.py --loaded 512         # also loaded clouds (statics per sample)

Wall times include sampling (scrambled Sobol), the zeta_hat filter and the tip evaluation;
they exclude interpreter start-up and file output. Each arm is run serially (1 process) and on a
ProcessPoolExecutor of --workers processes; the clouds are checked to be identical.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from twin.analysis.reach import process_pool, reach_cloud, workspace_metrics
from twin.model.section import section
from twin.spec.arm import load_arm
from twin.spec.loads import Loads

ARMS = Path(__file__).resolve().parents[1] / "models" / "arms"


def _run(arm, n, workers, **kw):
    if workers == 1:
        reach_cloud(arm, min(n, 1000), **kw)  # warm up (imports, caches)
        return reach_cloud(arm, n, **kw)
    with process_pool(workers) as ex:
        reach_cloud(arm, min(n, 2 * (kw.get("chunk") or 65536)), executor=ex, **kw)  # warm up
        return reach_cloud(arm, n, executor=ex, **kw)


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k))
               for k in ("gamma", "tip", "tip_direction", "zeta_hat")) and a.rejected == b.rejected


def bench(name, n, workers, target, **kw):
    arm = load_arm(ARMS / f"{name}.toml")
    serial = _run(arm, n, 1, **kw)
    pooled = _run(arm, n, workers, **kw) if workers > 1 else serial
    m = workspace_metrics(serial, arm)
    rate1, rateN = n / serial.time_s, n / pooled.time_s
    line = (f"{name}: n = {n:,}: 1 process {serial.time_s:.2f} s ({rate1:,.0f} samples/s), "
            f"{workers} processes {pooled.time_s:.2f} s ({rateN:,.0f} samples/s, "
            f"{rateN / workers:,.0f}/s/core), identical: {_same(serial, pooled)}; "
            f"rejected {serial.rejected:,} ({serial.rejected / n:.1%}), "
            f"volume {m['volume']:.4g} (voxel L/50), max distance {m['max_distance']:.4g}")
    if target and target != n:
        line += (f"\n  extrapolated to {target:,}: 1 process {target / rate1:.0f} s, "
                 f"{workers} processes {target / rateN:.0f} s")
    print(line, flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=2_000_000)
    p.add_argument("--two-ring-samples", type=int, default=None,
                   help="samples for fig3c (default --samples); extrapolated to --samples")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--loaded", type=int, default=0, metavar="N",
                   help="also time N loaded samples (fig2b, gravity number 1, n_steps 100)")
    p.add_argument("--loaded-only", action="store_true",
                   help="only the loaded cloud (with --loaded N)")
    args = p.parse_args()
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"numpy {np.__version__}", flush=True)
    t = time.perf_counter()
    if not args.loaded_only:
        bench("fig2b", args.samples, args.workers, None)
        n2 = args.two_ring_samples or args.samples
        bench("fig3c", n2, args.workers, args.samples)
    if args.loaded:
        arm = load_arm(ARMS / "fig2b.toml")
        sec = section(arm)
        g = float(sec.K[1]) / (sec.area * arm.length**3)  # gravity number 1 at density 1
        bench("fig2b", args.loaded, args.workers, None,
              loads=Loads(gravity=(0.0, 0.0, -g), density=1.0))
    print(f"total {time.perf_counter() - t:.0f} s")


if __name__ == "__main__":
    main()
