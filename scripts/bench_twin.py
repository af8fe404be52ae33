"""Benchmark the MuJoCo twin: step rate, rest-update cost, time to settle, batch throughput.

    python scripts/bench_twin.py [--markdown] [--batch 16]
    python scripts/bench_twin.py --issue13 [--compare OLD_TREE] [--rounds 5]
    python scripts/bench_twin.py --rollout [--batch 16] [--rounds 5]
    python scripts/bench_twin.py --warm-study [SCENARIO ...]

``--warm-study``: for shipped scenarios (names under models/scenarios/, default: those without
obstacles that the warm start applies to), at the scenario's solved activation: steps, wall
time and the distance of the tip and of the nodes (over L) from a reference cold settle at
tolerance 1e-10, of the cold settle and of the warm one at the scenario's tolerance; and
whether the warm start was taken (its iterations, 0: refused).

``--rollout`` (issue 16 item 6): ``--batch`` runs of the default scenario (N = 40) at random
activations, each from rest and stepped a fixed number of steps (the cold settle's ~27, and
200), through ``mujoco.rollout`` (twin.sim.segments) and through the threaded serial loop of
``settle_batch`` (a clone per thread, ``Twin.step``), 2 threads each; and ``settle_batch``
itself (cold and with ``warm_start=True``). Minimum of ``--rounds``, both in this process.

``--issue13``: the two twin rows of issue 13 (docs/benchmarks.md "Twin settle and rest update
(issue 13)"): a settle of the default scenario (models/scenarios/default.toml, N = 40) at
``gamma = (-1, -0.5, -2)``, from rest in the intrinsic shape and with ``warm_start=True``; and
the rest update of the two-ring arm fig3c (N = 40, ``rest_configuration`` + ``apply_rest``)
over 64 random activations in turn. ``--compare OLD_TREE`` runs the same measurement with
``PYTHONPATH=OLD_TREE`` (e.g. a ``git archive`` of the base commit with its kernel built) and
with this tree, alternately, ``--rounds`` times, and prints the minimum of each and the ratios.

Arm fig2b with gamma = (-1, -0.5, -2) (curved and twisted), gravity number 5 transverse, the
default parameters (discrete integrator, timestep tau1/2, damping tau1, ball_twist joints).
Wall-clock times on this machine; the load average is printed because the machine is shared.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import platform
import subprocess
import sys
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


def issue13() -> dict:
    """The two twin rows of issue 13 in this process's ``twin`` (ms, minima of 7 repeats)."""
    from twin.sim.params import params_from_scenario
    from twin.spec.scenario import load_scenario

    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "models" / "scenarios" / "default.toml")
    tw = Twin(sc.arm, params_from_scenario(sc))
    out = {"twin": str(Path(inspect.getfile(Twin)).parents[2])}
    res = settle(tw, GAMMA)
    out["settle_ms"] = 1e3 * best_of(lambda: settle(tw, GAMMA), 7)
    out["settle_steps"] = res.steps
    out["settle_tip"] = res.tip.tolist()
    if "warm_start" in inspect.signature(settle).parameters:
        warm = settle(tw, GAMMA, warm_start=True)
        out["warm_ms"] = 1e3 * best_of(lambda: settle(tw, GAMMA, warm_start=True), 7)
        out["warm_steps"] = warm.steps
        out["warm_tip_vs_cold"] = float(np.linalg.norm(warm.tip - res.tip) / sc.arm.length)
    arm3 = load_arm(root / "models" / "arms" / "fig3c.toml")
    t3 = Twin(arm3, params_for_gravity_number(arm3, 5.0, n_segments=40))
    G = np.random.default_rng(0).uniform(-2.0, 0.0, size=(64, arm3.n_gamma))

    def updates():
        for g in G:
            t3.apply_rest(rest_configuration(arm3, g, 40), g)

    out["rest_update_ms"] = 1e3 * best_of(updates, 7) / len(G)
    # the settle loop's Python work per step: a settle that never settles (tol 1e-30) minus
    # the same number of bare mj_step calls from the same reset, process time
    n = 150

    def bare():
        tw.reset(GAMMA, set_const=False)
        for _ in range(n):
            mujoco.mj_step(tw.model, tw.data)

    def cpu(fn):
        t = time.process_time()
        fn()
        return time.process_time() - t

    t_settle = min(cpu(lambda: settle(tw, GAMMA, tol=1e-30, max_steps=n)) for _ in range(5))
    t_bare = min(cpu(bare) for _ in range(5))
    out["python_us_per_step"] = 1e6 * (t_settle - t_bare) / n
    out["mj_step_us"] = 1e6 * t_bare / n
    return out


def rollout_bench(batch: int, rounds: int) -> None:
    """``--rollout``: fixed-activation segments through mujoco.rollout against the threaded
    serial loop, and settle_batch, on 2 threads (module docstring)."""
    from concurrent.futures import ThreadPoolExecutor

    from twin.sim.params import params_from_scenario
    from twin.sim.segments import rollout_segments, state_parts
    from twin.spec.scenario import load_scenario

    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "models" / "scenarios" / "default.toml")
    tw = Twin(sc.arm, params_from_scenario(sc))
    G = np.random.default_rng(0).uniform(-2.0, 0.0, size=(batch, tw.n_gamma))

    def serial(n):
        blocks = np.array_split(np.arange(batch), 2)

        def work(idx):
            c = tw.clone()
            out = []
            for i in idx:
                c.reset(G[i], set_const=False)
                c.step(n)
                out.append(c.data.qpos.copy())
            return out

        with ThreadPoolExecutor(max_workers=2) as ex:
            return [q for part in ex.map(work, blocks) for q in part]

    print(f"nproc {os.cpu_count()}, {_cpu()}, MuJoCo {mujoco.__version__}, load average "
          f"{os.getloadavg()[0]:.2f}; {batch} runs, default scenario (N = 40), 2 threads, "
          f"minimum of {rounds}\n")
    print("| work | serial loop (s) | mujoco.rollout (s) | rollout / serial | bitwise |")
    print("|---|---:|---:|---:|---|")
    for n in (27, 200):
        ref = serial(n)
        q = state_parts(tw, rollout_segments(tw, G, n, set_const=False))["qpos"][:, -1]
        same = all(np.array_equal(a, b) for a, b in zip(ref, q, strict=True))
        t_s = best_of(lambda n=n: serial(n), rounds)
        t_r = best_of(lambda n=n: rollout_segments(tw, G, n, set_const=False), rounds)
        print(f"| {batch} runs x {n} steps | {t_s:.3f} | {t_r:.3f} | {t_r / t_s:.2f} | {same} |")
    t_b = best_of(lambda: settle_batch(tw, G, nthread=2), rounds)
    t_w = best_of(lambda: settle_batch(tw, G, nthread=2, warm_start=True), rounds)
    steps = [r.steps for r in settle_batch(tw, G, nthread=2)]
    wsteps = [r.steps for r in settle_batch(tw, G, nthread=2, warm_start=True)]
    print(f"| settle_batch, {batch} runs ({min(steps)}-{max(steps)} steps) | {t_b:.3f} | | | |")
    print(f"| settle_batch, warm_start ({min(wsteps)}-{max(wsteps)} steps) | {t_w:.3f} | | | |")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


WARM_STUDY = ("default", "trunk", "si_two_ring_air", "si_one_ring_water", "si_two_ring_water",
              "si_octopus_water", "si_one_ring_air", "fig3b_curve")


def warm_study(names) -> None:
    """``--warm-study`` (module docstring)."""
    from twin.control import solve
    from twin.sim.params import params_from_scenario, settle_options_from_scenario
    from twin.spec.scenario import load_scenario

    root = Path(__file__).resolve().parents[1]
    print("| scenario | cold steps | cold ms | cold off (L) | warm steps | warm iterations | "
          "warm ms | warm off (L) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name in names or WARM_STUDY:
        sc = load_scenario(root / "models" / "scenarios" / f"{name}.toml")
        g = np.asarray(solve(sc).gamma, dtype=float)
        p, opts = params_from_scenario(sc), settle_options_from_scenario(sc)
        L = sc.arm.length
        runs = {}
        for key, kw in (("cold", opts), ("warm", dict(opts, warm_start=True)),
                        ("ref", dict(tol=1e-10, max_steps=200000))):
            tw = Twin(sc.arm, p, g)
            res = settle(tw, g, **kw)
            ms = 1e3 * best_of(lambda tw=tw, kw=kw, g=g: settle(tw, g, **kw),
                               3 if key != "ref" else 1)
            runs[key] = (res, ms, tw.node_positions().copy())
        off = {k: float(np.max(np.abs(runs[k][2] - runs["ref"][2])) / L) for k in runs}
        (c, cm, _), (w, wm, _) = runs["cold"], runs["warm"]
        print(f"| {name} | {c.steps} | {cm:.1f} | {off['cold']:.1e} | {w.steps} | "
              f"{w.warm_iterations} | {wm:.1f} | {off['warm']:.1e} |", flush=True)


def compare(old_tree: str, rounds: int) -> None:
    """:func:`issue13` under ``old_tree`` and this tree, alternately; minima and ratios."""
    here = str(Path(__file__).resolve().parents[1])
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    for _ in range(rounds):
        for side, tree in (("old", old_tree), ("new", here)):
            env = dict(os.environ, PYTHONPATH=tree)
            cp = subprocess.run([sys.executable, __file__, "--issue13"], env=env, check=True,
                                capture_output=True, text=True)
            runs[side].append(json.loads(cp.stdout.strip().splitlines()[-1]))
    best = {s: {k: min(r[k] for r in v) for k in v[0] if k.endswith(("_ms", "_us", "_per_step"))}
            for s, v in runs.items()}
    print(f"nproc {os.cpu_count()}, {_cpu()}, load average {os.getloadavg()[0]:.2f}; "
          f"minimum of {rounds} rounds x 7 repeats\n")
    print("| work | old (ms) | new (ms) | new / old |")
    print("|---|---:|---:|---:|")
    o, n = best["old"], best["new"]
    print(f"| settle, default scenario, N = 40 ({runs['old'][0]['settle_steps']} steps) | "
          f"{o['settle_ms']:.2f} | {n['settle_ms']:.2f} | {n['settle_ms'] / o['settle_ms']:.2f} |")
    if "warm_ms" in n:
        w = runs["new"][0]
        print(f"| settle, `warm_start=True` ({w['warm_steps']} steps) | {o['settle_ms']:.2f} | "
              f"{n['warm_ms']:.2f} | {n['warm_ms'] / o['settle_ms']:.2f} |")
    if "python_us_per_step" in o:
        print(f"| settle loop, Python work per step (us; mj_step {n['mj_step_us']:.0f} us) | "
              f"{o['python_us_per_step']:.1f} | {n['python_us_per_step']:.1f} | "
              f"{n['python_us_per_step'] / o['python_us_per_step']:.2f} |")
    print(f"| rest update, fig3c, N = 40 | {o['rest_update_ms']:.3f} | "
          f"{n['rest_update_ms']:.3f} | {n['rest_update_ms'] / o['rest_update_ms']:.2f} |")
    same = runs["old"][0]["settle_tip"] == runs["new"][0]["settle_tip"]
    print(f"\ncold settle tip bitwise equal old/new: {same}")
    if "warm_tip_vs_cold" in runs["new"][0]:
        print(f"|tip(warm) - tip(cold)| / L = {runs['new'][0]['warm_tip_vs_cold']:.2g}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--batch", type=int, default=16, help="activations in the batch benchmark")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--issue13", action="store_true",
                    help="the settle and rest-update rows of issue 13 (JSON on the last line)")
    ap.add_argument("--compare", metavar="OLD_TREE",
                    help="with --issue13: old tree vs this one, alternately")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--rollout", action="store_true",
                    help="fixed-activation segments via mujoco.rollout vs the serial loop")
    ap.add_argument("--warm-study", nargs="*", metavar="SCENARIO",
                    help="cold vs warm settles of shipped scenarios against a tight reference")
    args = ap.parse_args(argv)
    if args.warm_study is not None:
        warm_study(args.warm_study)
        return
    if args.rollout:
        rollout_bench(args.batch, args.rounds)
        return
    if args.issue13:
        if args.compare:
            compare(args.compare, args.rounds)
        else:
            print(json.dumps(issue13()))
        return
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
