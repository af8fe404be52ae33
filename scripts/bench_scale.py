"""Batch throughput against the number of workers (twin.batch): reach clouds, intrinsic and
loaded, and batch settles of the twin (:mod:`twin.batch.settle`), on the local process pool and
on a Dask ``LocalCluster``, with 1 and 2 workers.

Each run evaluates the same chunks (results identical on every executor, checked here), so the
ratio of samples per second is the scaling. The cluster's start-up (a few seconds) is not
timed: it is paid once per command, and an existing cluster (``--scheduler ADDRESS``) pays
none. Prints a Markdown table and the machine (for docs/benchmarks.md).

    python scripts/bench_scale.py [--intrinsic 262144] [--loaded 512] [--settles 96]
        [--workers 1,2]
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import time
from pathlib import Path

import numpy as np

from twin.analysis.reach import reach_cloud
from twin.batch import process_pool
from twin.batch.run import WORKER_ENV
from twin.spec.arm import load_arm
from twin.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def machine() -> str:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import distributed

    return (f"nproc {os.cpu_count()}, {cpu}; Python {platform.python_version()}, numpy "
            f"{np.__version__}, distributed {distributed.__version__}")


def timed(arm, n, executor, **kw) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = reach_cloud(arm, n, executor=executor, **kw)
    return time.perf_counter() - t0, out


def settles(n: int, seed: int = 0):
    """The batch-settle case: ``n`` activations of the default scenario's arm (fig2b, G = 1,
    N = 40), uniform in ``[-3, 0]``, as one job; ``run(executor, chunk)`` settles them."""
    from twin.batch.settle import SettleJob, batch_settle
    from twin.sim.params import params_from_scenario, settle_options_from_scenario

    sc = load_scenario(ROOT / "models/scenarios/default.toml")
    G = -3.0 * np.random.default_rng(seed).random((n, sc.arm.n_gamma))
    job = SettleJob(sc.arm, params_from_scenario(sc), G)

    def run(executor, chunk):
        return batch_settle([job], chunk=chunk, executor=executor,
                            **settle_options_from_scenario(sc))
    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--intrinsic", type=int, default=1 << 18, help="fig3c samples")
    ap.add_argument("--loaded", type=int, default=512, help="loaded fig2b samples")
    ap.add_argument("--settles", type=int, default=96, help="batch settles (fig2b, N = 40)")
    ap.add_argument("--workers", default="1,2")
    args = ap.parse_args()
    import distributed

    cases = [("fig3c intrinsic", load_arm(ROOT / "models/arms/fig3c.toml"), args.intrinsic,
              None, 1 << 14),
             ("fig2b loaded, G = 1", load_arm(ROOT / "models/arms/fig2b.toml"), args.loaded,
              load_scenario(ROOT / "models/scenarios/default.toml").loads, 32)]
    rows = []
    for n_workers in [int(w) for w in args.workers.split(",")]:
        cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                           processes=True, dashboard_address=None,
                                           silence_logs=logging.ERROR,
                                           env=WORKER_ENV)
        client = distributed.Client(cluster)
        try:
            for name, arm, n, loads, chunk in cases:
                kw = dict(chunk=chunk, loads=loads)
                reach_cloud(arm, chunk, **kw)  # warm-up: imports and caches
                with process_pool(n_workers) as ex:
                    t_pool, a = timed(arm, n, ex, **kw)
                ex = client.get_executor()
                reach_cloud(arm, 2 * chunk, executor=ex, **kw)  # warm the workers
                t_dask, b = timed(arm, n, ex, **kw)
                assert np.array_equal(a.tip, b.tip), "executors disagree"
                rows.append((name, n, chunk, n_workers, n / t_pool, n / t_dask))
                print(f"{name}: {n} samples, {n_workers} worker(s): pool {n / t_pool:,.0f}/s,"
                      f" LocalCluster {n / t_dask:,.0f}/s", flush=True)
            if args.settles:
                run, chunk, n = settles(args.settles), 8, args.settles
                settles(chunk)(None, chunk)  # warm-up
                with process_pool(n_workers) as ex:
                    t0 = time.perf_counter()
                    a = run(ex, chunk)
                    t_pool = time.perf_counter() - t0
                ex = client.get_executor()
                settles(2 * chunk)(ex, chunk)  # warm the workers
                t0 = time.perf_counter()
                b = run(ex, chunk)
                t_dask = time.perf_counter() - t0
                assert np.array_equal(a.centerline, b.centerline), "executors disagree"
                assert a.settled.all()
                rows.append(("fig2b batch settles, G = 1, N = 40", n, chunk, n_workers,
                             n / t_pool, n / t_dask))
                print(f"batch settles: {n}, {n_workers} worker(s): pool {n / t_pool:,.1f}/s, "
                      f"LocalCluster {n / t_dask:,.1f}/s", flush=True)
        finally:
            client.close()
            cluster.close()
    print(f"\n{machine()}\n")
    print("| work | samples (chunk) | workers | local pool (samples/s) | "
          "LocalCluster (samples/s) |")
    print("|---|---|---|---|---|")
    for name, n, chunk, w, p, d in rows:
        print(f"| {name} | {n:,} ({chunk:,}) | {w} | {p:,.1f} | {d:,.1f} |")


if __name__ == "__main__":
    main()
