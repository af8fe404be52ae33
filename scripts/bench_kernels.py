"""The numpy kernels against the native ones (twin.model.kernels, issue 23): the same calls
timed on each backend in one process, best of a few repeats, and the ratio numpy / native.

    python scripts/bench_kernels.py [--repeats 5]

Rows: the one-rate helix tip (fig2b, one activation and a batch), the Magnus shape (fig3c, one
activation, a batch, a centerline with its Jacobian), the loaded statics (fig2b at G = 5,
n = 200) and its sensitivities, the twin's rest geometry (N = 40)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from twin.model import kernels
from twin.model.kinematics import intrinsic_shape, shape_jacobian
from twin.model.rod import loads_for_gravity_number, rod_fields
from twin.model.statics import Perturbation, solve_statics, statics_sensitivity
from twin.sim.rest import rest_geometry
from twin.spec.arm import load_arm

ARMS = Path(__file__).resolve().parents[1] / "models" / "arms"


def best(fn, repeats: int, inner: int = 1) -> float:
    fn()  # warm the caches (plans, grids)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t) / inner)
    return min(times)


def rows(repeats: int):
    rng = np.random.default_rng(0)
    fig2b, fig3c = load_arm(ARMS / "fig2b.toml"), load_arm(ARMS / "fig3c.toml")
    g2 = rng.uniform(-2, 0, fig2b.n_gamma)
    g3 = rng.uniform(-2, 0, fig3c.n_gamma)
    G2 = rng.uniform(-2, 0, (10_000, fig2b.n_gamma))
    G3 = rng.uniform(-2, 0, (1_000, fig3c.n_gamma))
    Z17 = np.linspace(0, fig3c.length, 17)
    loads = loads_for_gravity_number(fig2b, 5.0, direction=(1.0, 0.0, -1.0))
    fields = rod_fields(fig2b, g2, loads)
    res = solve_statics(fields, loads)
    pert = [Perturbation(gravity=np.array([0.0, 0.0, -1.0]))] * 6
    sh = intrinsic_shape(fig3c, g3, Z=np.linspace(0, fig3c.length, 81), strains=False)
    yield "fig2b tip, 1 activation (helix)", lambda: intrinsic_shape(fig2b, g2), 20
    yield "fig2b tip, batch 1e4 (helix)", lambda: intrinsic_shape(fig2b, G2), 1
    yield "fig3c tip, 1 activation (Magnus)", lambda: intrinsic_shape(fig3c, g3), 10
    yield "fig3c tip, batch 1e3 (Magnus)", lambda: intrinsic_shape(fig3c, G3), 1
    yield "fig3c 17-point centerline + Jacobian, 1 activation", \
        lambda: shape_jacobian(fig3c, g3, Z=Z17), 5
    yield "statics fig2b G = 5, n = 200", lambda: solve_statics(fields, loads), 1
    yield "6 statics sensitivities", lambda: statics_sensitivity(fields, loads, res, pert), 3
    yield "rest geometry, N = 40", lambda: rest_geometry(sh.r, sh.D), 50


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    table = {}
    for backend in ("native", "numpy"):
        kernels._use(backend)
        for name, fn, inner in rows(args.repeats):
            table.setdefault(name, {})[backend] = best(fn, args.repeats, inner)
    print("| benchmark | native | numpy | numpy / native |")
    print("|---|---:|---:|---:|")
    for name, t in table.items():
        print(f"| {name} | {t['native'] * 1e3:.3f} ms | {t['numpy'] * 1e3:.3f} ms | "
              f"{t['numpy'] / t['native']:.1f} |")


if __name__ == "__main__":
    main()
