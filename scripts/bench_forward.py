"""Forward-model speed: twin's compiled closed form / Magnus kernels against the slow numpy
references (tests/reference.py: the package's numpy evaluators before the kernels) and a
solve_ivp baseline, all in the same run.

* per activation, for one call and for batches of 1, 1e3, 1e5 activations, for the tip only
  and for a 17-point centerline, on a one-ring (Fig. 2(b), closed form) and a two-ring
  (Fig. 3(c), sixth-order Magnus) arm, through ``intrinsic_shape`` with the compiled
  evaluators and with the numpy references swapped in; the baseline integrates Eq. 1 with
  scipy's DOP853 at rtol 1e-10 (the accuracy class of twin's default) for a few activations;
* 2e6 two-ring tips (Fig. 3(c), ``intrinsic_shape(arm, gamma, Z=[L])``) on 1 and 2 threads
  (``TWIN_THREADS``), and the Magnus kernel alone against the numpy reference (the reference
  on ``--reference-rows`` of them, scaled to 2e6: the whole set takes it about a minute);
* 2e6 one-ring tips (Fig. 2(b), 20 calls of 1e5) and the helix alone against its reference;
* one evaluation with Jacobians of the Fig. 3(a) target-curve problem
  (models/scenarios/fig3a_curve.toml, the solvers' inner loop), compiled and numpy.

Wall times on a machine shared with other jobs carry their load (printed); CPU times of the
calling thread (one-thread runs) do not.

    python scripts/bench_forward.py [--max-batch 100000] [--reference-rows 100000]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import twin.control.problem as problem_module
import twin.model.kinematics as kinematics_module
from twin.control.problem import Problem
from twin.model import kernels
from twin.model.activation import fourier_coefficients
from twin.model.helix import helix, rows_per_slice
from twin.model.kinematics import intrinsic_shape, tip
from twin.model.magnus import default_threads, magnus
from twin.model.strains import gamma_constants, strain_field, unit_coefficients
from twin.spec.arm import load_arm
from twin.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the slow references live in tests/
from tests.reference import helix_numpy, magnus_numpy, shape_ivp  # noqa: E402

TWO_MILLION = 2_000_000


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


def timed(fn):
    """``(wall, cpu of this thread, cpu of the process)`` seconds of one call."""
    t0, c0, p0 = time.perf_counter(), time.thread_time(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.thread_time() - c0, time.process_time() - p0


def _helix_reference(constants, x, Z, *, jac=False, frames=True, slice_rows=None):
    if jac:  # derivatives are not benchmarked against a reference
        return helix(constants, x, Z, jac=True, frames=frames, slice_rows=slice_rows)
    x = np.asarray(x, dtype=float)
    batch = x.shape[:-1]
    r, D = helix_numpy(constants, x.reshape(-1, x.shape[-1]), Z, frames=frames)
    return r.reshape(batch + r.shape[1:]), D.reshape(batch + D.shape[1:]), None, None, None


@contextlib.contextmanager
def numpy_references():
    """``intrinsic_shape`` and the solvers' Problem on the numpy references."""
    saved = kinematics_module.magnus, kinematics_module.helix, problem_module.magnus
    kinematics_module.magnus = magnus_numpy
    kinematics_module.helix = _helix_reference
    problem_module.magnus = magnus_numpy
    try:
        yield
    finally:
        kinematics_module.magnus, kinematics_module.helix, problem_module.magnus = saved


@contextlib.contextmanager
def threads(n):
    old = os.environ.get("TWIN_THREADS")
    os.environ["TWIN_THREADS"] = str(n)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("TWIN_THREADS")
        else:
            os.environ["TWIN_THREADS"] = old


def batch_table(rng, max_batch):
    rows = []
    for name in ("fig2b", "fig3c"):
        arm = load_arm(ROOT / "models" / "arms" / f"{name}.toml")
        for label, Z in (("tip", np.array([arm.length])),
                         ("17-point centerline", np.linspace(0, arm.length, 17))):
            g1 = rng.uniform(-3, 0, arm.n_gamma)
            t_base = np.median([per_call(lambda g=g, a=arm, z=Z: baseline(a, g, z), 0.2)
                                for g in rng.uniform(-3, 0, (3, arm.n_gamma))])
            for B in (1, 1000, max_batch):
                g = g1 if B == 1 else rng.uniform(-3, 0, (B, arm.n_gamma))
                budget = 0.5 if B < 10**4 else 0.0
                t = per_call(lambda g=g, a=arm, z=Z: intrinsic_shape(a, g, z), budget)
                with numpy_references():
                    t_ref = per_call(lambda g=g, a=arm, z=Z: intrinsic_shape(a, g, z), budget)
                rows.append((name, label, B, t, t_ref, t_base))
                print(f"{name:6s} {label:20s} batch {B:>7d}: {t * 1e3:10.3f} ms/call "
                      f"{t / B * 1e6:9.3f} us/activation (numpy {t_ref / B * 1e6:9.3f}, "
                      f"{t_ref / t:5.1f}x)  solve_ivp {t_base * 1e3:7.2f} ms "
                      f"-> {t_base / (t / B):8.0f}x", flush=True)
    return rows


def two_ring_tips(rng, reference_rows):
    arm = load_arm(ROOT / "models" / "arms" / "fig3c.toml")
    field = strain_field(arm)
    Z = np.array([arm.length])
    g = rng.uniform(-3, 0, (TWO_MILLION, arm.n_gamma))
    out = {}
    for n in (1, 2):
        with threads(n):
            intrinsic_shape(arm, g[:1000], Z)
            out[n] = timed(lambda n=n: intrinsic_shape(arm, g, Z))
        print(f"2,000,000 two-ring tips, intrinsic_shape, {n} thread(s): wall {out[n][0]:.2f} s "
              f"(cpu of all threads {out[n][2]:.2f} s)", flush=True)
    coef = fourier_coefficients(arm, g)
    k1 = timed(lambda: magnus(field, coef, Z, threads=1))
    sub = coef[:reference_rows]
    ref = timed(lambda: magnus_numpy(field, sub, Z, max_step=None))
    scale = TWO_MILLION / len(sub)
    print(f"  Magnus kernel alone, 1 thread: {k1[0]:.2f} s wall, {k1[1]:.2f} s cpu "
          f"({k1[1] / TWO_MILLION * 1e6:.3f} us/tip, {kernels.describe()}); numpy reference on "
          f"{len(sub)} tips: {ref[1]:.2f} s cpu -> {ref[1] * scale:.1f} s for 2e6 "
          f"({ref[1] / len(sub) * 1e6:.2f} us/tip, {ref[1] * scale / k1[1]:.0f}x)", flush=True)
    return out, k1, ref[1] * scale


def one_ring_tips(rng):
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
    Z = np.array([arm.length])
    g = rng.uniform(-4, 0, (TWO_MILLION, arm.n_gamma))  # [-8, 0] includes zeta_hat <= 0
    chunks = np.array_split(g, 20)

    def run():
        for chunk in chunks:
            intrinsic_shape(arm, chunk, Z)

    run()
    with threads(1):  # the row: one core
        full = min((timed(run) for _ in range(7)), key=lambda t: t[2])
    full2 = min((timed(run) for _ in range(7)), key=lambda t: t[0])  # on every core
    with numpy_references():
        full_ref = timed(run)
    C = gamma_constants(arm)
    rows = rows_per_slice(len(Z))  # intrinsic_shape's slices

    def alone_new():
        for c in chunks:  # each result dropped, as in run(): its memory is reused
            helix(C, c, Z, slice_rows=rows)

    def alone_numpy():
        for c in chunks:
            helix_numpy(C, c, Z)

    alone_new()
    alone, alone_ref = timed(alone_new), timed(alone_numpy)
    print(f"2,000,000 one-ring tips, intrinsic_shape (20 calls of 1e5): 1 thread (best of 7) "
          f"wall {full[0]:.3f} s, cpu {full[2]:.3f} s; {default_threads()} threads wall "
          f"{full2[0]:.3f} s (numpy reference: wall {full_ref[0]:.2f} s, cpu "
          f"{full_ref[2]:.2f} s); the helix alone: cpu {alone[2]:.3f} s (numpy "
          f"{alone_ref[2]:.3f} s)", flush=True)
    return full, full2, full_ref, alone, alone_ref


def fig3a_jacobian():
    P = Problem.from_scenario(load_scenario(ROOT / "models" / "scenarios" / "fig3a_curve.toml"))
    g = np.linspace(-2.0, -0.5, P.n)
    coef = fourier_coefficients(P.arm, g[None])
    field, dirs, p = strain_field(P.arm), unit_coefficients(P.arm), P.plan
    res = {}
    for label, fn in (("kernel", magnus), ("numpy", magnus_numpy)):
        res[label] = (per_call(lambda fn=fn: fn(field, coef, p.Zs, max_step=p.max_step,
                                                directions=dirs), 0.3),
                      per_call(lambda fn=fn: fn(field, coef, p.Zs, max_step=p.max_step), 0.3))
    ev = per_call(lambda: P.evaluate(g, jac=True), 0.5)
    with numpy_references():
        ev_ref = per_call(lambda: P.evaluate(g, jac=True), 0.5)
    steps = int(round(P.arm.length / p.max_step + 0.5))
    print(f"Fig. 3(a) evaluation with Jacobians ({len(p.Zs)} points, ~{steps} steps, "
          f"{P.n} directions): Problem.evaluate {ev * 1e6:.0f} us (numpy {ev_ref * 1e6:.0f} us); "
          f"magnus with tangents {res['kernel'][0] * 1e6:.0f} us (numpy "
          f"{res['numpy'][0] * 1e6:.0f} us), values only {res['kernel'][1] * 1e6:.0f} us "
          f"(numpy {res['numpy'][1] * 1e6:.0f} us)", flush=True)
    return ev, ev_ref, res


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-batch", type=int, default=100_000)
    ap.add_argument("--reference-rows", type=int, default=100_000,
                    help="two-ring tips the numpy Magnus reference evaluates (scaled to 2e6)")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    load = os.getloadavg()[0]
    rows = batch_table(rng, args.max_batch)
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
    g1 = rng.uniform(-3, 0, arm.n_gamma)
    t_tip = per_call(lambda: tip(arm, g1), 0.5)
    print(f"fig2b tip(), one activation: {t_tip * 1e6:.2f} us")
    two, k1, ref2m = two_ring_tips(rng, args.reference_rows)
    full, full2, full_ref, alone, alone_ref = one_ring_tips(rng)
    ev, ev_ref, res = fig3a_jacobian()
    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
               f"Python {platform.python_version()}, numpy {np.__version__}, kernels "
               f"{kernels.describe()}; load average {load:.1f} at the start, "
               f"{os.getloadavg()[0]:.1f} at the end")
    print("\n| arm | output | batch | ms per call | us per activation | numpy reference us "
          "| speed-up vs numpy | solve_ivp ms | speed-up vs solve_ivp |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, label, B, t, t_ref, base in rows:
        print(f"| {name} | {label} | {B} | {t * 1e3:.3f} | {t / B * 1e6:.3f} | "
              f"{t_ref / B * 1e6:.3f} | {t_ref / t:.1f}x | {base * 1e3:.2f} | "
              f"{base / (t / B):.0f}x |")
    print(f"\nOne fig2b tip through `twin.tip` (scalar path): {t_tip * 1e6:.2f} us.")
    print(f"\n2,000,000 two-ring tips (fig3c, gamma in [-3, 0], `intrinsic_shape(arm, gamma, "
          f"Z=[L])`): {two[1][0]:.2f} s on 1 thread, {two[2][0]:.2f} s on 2 (wall); the "
          f"kernel alone {k1[1]:.2f} s cpu on one thread, the numpy reference "
          f"{ref2m:.0f} s (scaled from {args.reference_rows}).")
    print(f"\n2,000,000 one-ring tips (fig2b, gamma in [-4, 0], 20 calls): {full[2]:.3f} s cpu on "
          f"1 thread ({full[0]:.3f} s wall), {full2[0]:.3f} s wall on {default_threads()} "
          f"(numpy reference {full_ref[0]:.2f} s wall, {full_ref[2]:.2f} s cpu).")
    print(f"\nFig. 3(a) target-curve evaluation with Jacobians: {ev * 1e6:.0f} us "
          f"(numpy reference {ev_ref * 1e6:.0f} us); its Magnus part "
          f"{res['kernel'][0] * 1e6:.0f} us (numpy {res['numpy'][0] * 1e6:.0f} us).")
    print(f"\nMachine: {machine}.")


if __name__ == "__main__":
    main()
