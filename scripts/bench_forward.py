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

Issue 27's 2e6-tip rows paired against another tree (``git archive`` of it, its kernel built
with ``python setup.py build_ext --inplace``), child processes alternating between the trees:

    python scripts/bench_forward.py --old /tmp/fwd_base [--rounds 3] [--rows one-ring,two-ring]
                                    [--check-bits]

(``--check-bits``: first the two trees' compiled kernels, loaded side by side, bit for bit on
every shipped arm.)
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
# the slow references live in tests/; appended, so that PYTHONPATH's twin (a tree paired
# against this one, --old) is the one imported
sys.path.append(str(ROOT))

TWO_MILLION = 2_000_000


def _references():
    from tests.reference import helix_numpy, magnus_numpy, shape_ivp

    return helix_numpy, magnus_numpy, shape_ivp


def baseline(arm, gamma, Z):
    """Eq. 1 by scipy's DOP853 at rtol 1e-10 (tests/reference.py)."""
    return _references()[2](arm, gamma, Z, rtol=1e-10, atol=1e-12)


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


def _helix_reference(constants, x, Z, *, jac=False, frames=True, strains=True,
                     slice_rows=None, threads=None):
    """:func:`twin.model.helix.helix_shape` by the numpy array formula (tests/reference.py)
    and the strains by numpy: ``u_hat(Z)`` rotated from ``U0 x`` (docs/physics.md Eqs. 4-6)."""
    from twin.model.helix import HelixShape, helix_shape  # not in a tree before issue 27

    if jac:  # derivatives are not benchmarked against a reference
        return helix_shape(constants, x, Z, jac=True, frames=frames, strains=strains,
                           slice_rows=slice_rows)
    x = np.asarray(x, dtype=float)
    batch = x.shape[:-1]
    flat = x.reshape(-1, x.shape[-1])
    r, D = _references()[0](constants, flat, Z, frames=frames)
    U0, dzeta, k = constants
    z = 1.0 + flat @ dzeta
    u = None
    if strains:
        u0 = flat @ U0.T
        c, s = np.cos(k * Z), np.sin(k * Z)
        u = np.stack([c * u0[:, :1] - s * u0[:, 1:2], s * u0[:, :1] + c * u0[:, 1:2],
                      np.broadcast_to(u0[:, 2:], (len(flat), len(Z)))], axis=-1)
        u = u.reshape(batch + u.shape[1:])
    return HelixShape(r.reshape(batch + r.shape[1:]), D.reshape(batch + D.shape[1:]),
                      z.reshape(batch), None, None, u, int(np.count_nonzero(~(z > 0))))


@contextlib.contextmanager
def numpy_references():
    """``intrinsic_shape`` and the solvers' Problem on the numpy references."""
    magnus_numpy = _references()[1]
    saved = kinematics_module.magnus, kinematics_module.helix_shape, problem_module.magnus
    kinematics_module.magnus = magnus_numpy
    kinematics_module.helix_shape = _helix_reference
    problem_module.magnus = magnus_numpy
    try:
        yield
    finally:
        kinematics_module.magnus, kinematics_module.helix_shape, problem_module.magnus = saved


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
    ref = timed(lambda: _references()[1](field, sub, Z, max_step=None))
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
            _references()[0](C, c, Z)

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
    for label, fn in (("kernel", magnus), ("numpy", _references()[1])):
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


PAIRED_ROWS = ("one-ring", "two-ring")


def child_row(row: str) -> dict:
    """One of issue 27's 2e6-tip rows in this process (``--child``), with the twin that
    PYTHONPATH gives (this tree or the one paired against it): the same activations in every
    process (seed 27). one-ring: 20 calls of 1e5 ``intrinsic_shape(fig2b, gamma, [L])``, best
    of 7 by process CPU (the parent sets ``TWIN_THREADS=1``); two-ring: one call of 2e6
    ``intrinsic_shape(fig3c, gamma, [L])`` on 1 and on 2 threads."""
    import twin.model.kinematics as kin

    rng = np.random.default_rng(27)
    if row == "one-ring":
        arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
        Z = np.array([arm.length])
        chunks = np.array_split(rng.uniform(-4, 0, (TWO_MILLION, arm.n_gamma)), 20)

        def run():
            for chunk in chunks:  # each result dropped: its memory is reused
                kin.intrinsic_shape(arm, chunk, Z)

        run()
        best = min((timed(run) for _ in range(7)), key=lambda t: t[2])
        return {"row": row, "wall": best[0], "cpu": best[2], "threads": default_threads()}
    arm = load_arm(ROOT / "models" / "arms" / "fig3c.toml")
    Z = np.array([arm.length])
    g = rng.uniform(-3, 0, (TWO_MILLION, arm.n_gamma))
    out = {"row": row}
    for n in (1, 2):
        with threads(n):
            kin.intrinsic_shape(arm, g[:1000], Z)
            t = timed(lambda: kin.intrinsic_shape(arm, g, Z))
        out[f"wall{n}"], out[f"cpu{n}"] = t[0], t[2]
    return out


def kernel_bits(old: str) -> None:
    """The compiled kernels of this tree against those of ``old`` (a tree before issue 27:
    ``helix_rows`` without the strains output), both loaded in this process: the helix rows
    (values, frames or d3, with the derivatives' coefficients) of every one-rate arm and the
    Magnus rows (with and without tangents, both instruction-set variants) of every other
    shipped arm on random activations, compared bit for bit (``tobytes``)."""
    import glob
    import importlib.util

    from twin.model.helix import coefficient_constants
    from twin.model.magnus import _direction_plan, _setup, batch_rate_bound

    def load(path):
        spec = importlib.util.spec_from_file_location("_native", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod

    paths = [sorted(glob.glob(str(Path(t) / "twin/model/kernels/_native*.so")))
             for t in (old, ROOT)]
    if not all(paths):
        raise SystemExit(f"no built kernel in {old} or {ROOT}")
    was, now = load(paths[0][0]), load(paths[1][0])
    rng = np.random.default_rng(27)
    arrays = 0
    for path in sorted((ROOT / "models" / "arms").glob("*.toml")):
        arm = load_arm(path)
        field = strain_field(arm)
        Zs = (np.array([arm.length]), np.linspace(0, arm.length, 9))
        if field.single_rate:
            for C in (gamma_constants(arm), coefficient_constants(arm)):
                U0, dz, k = C
                x = rng.uniform(-6, 1, (1003, len(dz)))
                x[:40] *= 1e-4  # the series regime
                for Z in Zs:
                    ck, sk = np.cos(k * Z), np.sin(k * Z)
                    for frames in (True, False):
                        for jac in (False, True):
                            got = []
                            for mod, variant in ((was, None), (now, 0), (now, 1)):
                                B, nZ = len(x), len(Z)
                                o = [np.empty((B, nZ, 3)), np.empty(
                                    (B, nZ, 3, 3) if frames else (B, nZ, 3)), np.empty(B)]
                                j = ([np.empty((B, 3)), np.empty((5, B, nZ)),
                                      np.empty((B, nZ, 3))] if jac else [None] * 3)
                                if variant is None:
                                    mod.helix_rows(x, U0, dz, k, Z, ck, sk, *o, *j, 0, B, frames)
                                else:
                                    mod.helix_rows(x, U0, dz, k, Z, ck, sk, *o, *j,
                                                   np.empty((B, nZ, 3)), 0, B, frames, variant)
                                got.append([a.tobytes() for a in o + j if a is not None])
                            if not got[0] == got[1] == got[2]:
                                raise SystemExit(f"helix rows of {arm.name} differ")
                            arrays += 2 * len(got[0])
            continue
        coef = np.ascontiguousarray(fourier_coefficients(arm, rng.uniform(
            -3, 0.5, (203, arm.n_gamma))))
        B, K = len(coef), 3 * len(arm.rings)
        for Z in Zs:
            plan = _setup(field, Z.tobytes(), float(0.15 / batch_rate_bound(field, coef)))
            for tan in (False, True):
                if tan:
                    d = np.ascontiguousarray(unit_coefficients(arm)).reshape(-1, K)
                    n, (du, dzs) = len(d), _direction_plan(field, plan.key, plan.m, d.tobytes())
                else:
                    n, du, dzs = 0, None, None
                got = []
                for mod, variant in ((was, 0), (now, 0), (now, 1)):
                    o = [np.empty((B, len(Z), 3)), np.empty((B, len(Z), 3, 3))]
                    t = [np.empty((B, len(Z), 3, n)) for _ in range(2)] if tan else [None] * 2
                    mod.magnus(coef.reshape(B, K), plan.ub, plan.zs, plan.h, plan.rec, *o, du,
                               dzs, *t, K, n, 0, B, variant)
                    got.append([a.tobytes() for a in o + t if a is not None])
                if not got[0] == got[1] == got[2]:
                    raise SystemExit(f"Magnus rows of {arm.name} differ")
                arrays += 2 * len(got[0])
    print(f"kernels bitwise the same as {paths[0][0]}'s: {arrays} arrays compared "
          f"(every shipped arm, both instruction-set variants)", flush=True)


def paired(old: str, rounds: int, rows) -> None:
    """Issue 27's rows against the tree ``old`` (a ``git archive`` with its kernel built):
    child processes alternate between the trees (the order swapped every round), each
    importing its tree's twin through PYTHONPATH; medians and minima of the rounds."""
    import json
    import statistics
    import subprocess

    trees = {"old": str(Path(old).resolve()), "new": str(ROOT)}
    res = {(row, t): [] for row in rows for t in trees}
    load0 = os.getloadavg()
    for k in range(rounds):
        for row in rows:
            for t in (("old", "new") if k % 2 == 0 else ("new", "old")):
                env = dict(os.environ, PYTHONPATH=trees[t])
                if row == "one-ring":
                    env["TWIN_THREADS"] = "1"
                p = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child",
                                    row], env=env, capture_output=True, text=True, check=True)
                res[row, t].append(json.loads(p.stdout.strip().splitlines()[-1]))
                print(f"round {k + 1} {row} {t}: {res[row, t][-1]}", flush=True)
    load1 = os.getloadavg()
    keys = {"one-ring": [("cpu", "2e6 one-ring tips, 1 thread, process CPU s (best of 7)"),
                         ("wall", "the same, wall s")],
            "two-ring": [("wall1", "2e6 two-ring tips, 1 thread, wall s"),
                         ("cpu1", "the same, process CPU s"),
                         ("wall2", "2e6 two-ring tips, 2 threads, wall s")]}
    print(f"\n{rounds} rounds, load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the "
          f"end; old = {trees['old']}\n")
    print("| row | old median (min) | new median (min) | new / old (medians) |")
    print("|---|---:|---:|---:|")
    for row in rows:
        for key, label in keys[row]:
            o = [r[key] for r in res[row, "old"]]
            n = [r[key] for r in res[row, "new"]]
            print(f"| {label} | {statistics.median(o):.3f} ({min(o):.3f}) | "
                  f"{statistics.median(n):.3f} ({min(n):.3f}) | "
                  f"{statistics.median(n) / statistics.median(o):.2f} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-batch", type=int, default=100_000)
    ap.add_argument("--reference-rows", type=int, default=100_000,
                    help="two-ring tips the numpy Magnus reference evaluates (scaled to 2e6)")
    ap.add_argument("--old", metavar="TREE",
                    help="pair issue 27's 2e6-tip rows against this tree (kernel built) "
                         "instead of the full run")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of --old")
    ap.add_argument("--rows", default=",".join(PAIRED_ROWS),
                    help="rows of --old, comma-separated: one-ring, two-ring")
    ap.add_argument("--check-bits", action="store_true",
                    help="with --old: first compare the two trees' compiled kernels bitwise")
    ap.add_argument("--child", choices=PAIRED_ROWS, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        import json

        print(json.dumps(child_row(args.child)))
        return
    if args.old:
        rows = [r.strip() for r in args.rows.split(",") if r.strip()]
        bad = [r for r in rows if r not in PAIRED_ROWS]
        if bad or not rows:
            ap.error(f"--rows takes {', '.join(PAIRED_ROWS)}, got {args.rows!r}")
        if args.check_bits:
            kernel_bits(args.old)
        paired(args.old, args.rounds, rows)
        return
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
