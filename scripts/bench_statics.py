"""Time the loaded statics solver (twin/model/statics.py, docs/physics.md Sec. 8).

Usage: python scripts/bench_statics.py [--repeat N] [--reference]

``--reference`` also times the solver core (load continuation, Newton, Jacobi test) of the
compiled kernel against the numpy solver it replaced (tests/reference.py) on the same grids.

The arm: L = 10, R0 = 0.4, E = 1, nu = 1/2 (the paper's Sec. 7 arm), a curled intrinsic shape
(|u_hat| ~ 0.2, quasi-periodic like two rings of different pitch), gravity transverse to the
base axis and scaled to a given gravity number rho g A L^3 / (E I). Reports the best and the
median wall time of ``--repeat`` solves (the best is the cost without machine noise).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from twin.model.statics import Perturbation, RodFields, solve_statics, statics_sensitivity
from twin.spec.loads import Loads

L, R0, E, NU = 10.0, 0.4, 1.0, 0.5
A = np.pi * R0**2
I_ = np.pi * R0**4 / 4


def arm() -> RodFields:
    def u_hat(Z):
        return np.stack(
            [0.15 * np.sin(0.4 * Z) + 0.05, -0.12 * np.cos(0.4 * Z), 0.04 + 0.0 * Z], axis=-1
        )

    return RodFields(
        length=L,
        zeta_hat=lambda Z: np.full(np.shape(Z), 0.95),
        u_hat=u_hat,
        stiffness=lambda Z: np.tile([E * A, E * I_, E * I_, E * I_ / (1 + NU)], (len(Z), 1)),
        weight=lambda Z: np.full(np.shape(Z), A),  # rho = 1
    )


def timed(fn, repeat):
    fn()  # warm-up (imports, caches)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return 1e3 * min(times), 1e3 * float(np.median(times)), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=30)
    parser.add_argument("--reference", action="store_true",
                        help="also time the numpy reference solver core (tests/reference.py)")
    args = parser.parse_args()
    fields = arm()
    unit = A * L**3 / I_  # the gravity number rho g A L^3 / (E I) at |g| = 1, rho = E = 1

    def loads(number):
        return Loads(gravity=(-number / unit, 0.0, 0.0))

    for number in (1.0, 5.0, 20.0):  # warm-up: the first solves pay for caches and imports
        solve_statics(fields, loads(number), n_steps=100)
    print(f"{'case':58s} {'best ms':>8s} {'median':>8s} {'iter':>5s} {'steps':>5s}")
    rows = []
    for number in (1.0, 5.0, 20.0):
        for n_steps in (100, 200, 400):
            rows.append((f"G = {number:4.1f}, n_steps = {n_steps}", number, n_steps, True))
    rows.append(("G =  5.0, n_steps = 200, check_stability=False", 5.0, 200, False))
    for label, number, n_steps, check in rows:
        best, med, res = timed(
            lambda number=number, n_steps=n_steps, check=check: solve_statics(
                fields, loads(number), n_steps=n_steps, check_stability=check
            ),
            args.repeat,
        )
        print(f"{label:58s} {best:8.2f} {med:8.2f} {res.iterations:5d} {res.load_steps:5d}")

    base = solve_statics(fields, loads(5.0))
    best, med, res = timed(
        lambda: solve_statics(fields, loads(5.1), warm_start=base, check_stability=False),
        args.repeat,
    )
    label = "warm start G 5.0 -> 5.1 (inverse-solver inner loop)"
    print(f"{label:58s} {best:8.2f} {med:8.2f} {res.iterations:5d} {res.load_steps:5d}")

    perts = [
        Perturbation(u_hat=lambda Z, j=j: np.eye(3)[j][None, :] * np.cos(0.4 * Z)[:, None])
        for j in range(3)
    ] + [
        Perturbation(u_hat=lambda Z, j=j: np.eye(3)[j][None, :] * np.sin(0.4 * Z)[:, None])
        for j in range(3)
    ]
    best, med, _ = timed(lambda: statics_sensitivity(fields, loads(5.0), base, perts), args.repeat)
    label = "statics_sensitivity, 6 perturbations (G = 5.0, n = 200)"
    print(f"{label:58s} {best:8.2f} {med:8.2f}")
    if args.reference:
        reference(fields, loads(5.0), args.repeat)


def reference(fields, loads, repeat) -> None:
    """The load continuation with its Jacobi tests, kernel vs the numpy reference."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.reference import statics_continuation_numpy
    from twin.model.statics.grid import build_grid
    from twin.model.statics.solve import _continuation

    print(f"\n{'solver core, G = 5.0':34s} {'kernel ms':>10s} {'numpy ms':>10s} {'ratio':>7s}")
    for n_steps in (100, 200, 400):
        grid = build_grid(fields, loads, n_steps, False)
        new = timed(lambda grid=grid: _continuation(grid, np.eye(3), True, 1, 1e-10, 20, 10, 64),
                    repeat)[0]
        old = timed(lambda grid=grid: statics_continuation_numpy(
            grid, np.eye(3), True, 1, 1e-10, 20, 10, 64), repeat)[0]
        print(f"{'n_steps = ' + str(n_steps):34s} {new:10.3f} {old:10.3f} {old / new:7.1f}")


if __name__ == "__main__":
    main()
