"""Issue 27 rows: whole ``twin`` commands paired against an old tree, and the twin's cost by N.

    python scripts/bench_startup.py --cli --old OLD_TREE [--rounds 7] [--row NAME ...] [--bytecode]
    python scripts/bench_startup.py --twin-by-n [--old OLD_TREE] [--rounds 5] [--n 20,40,80,160]
    python scripts/bench_startup.py --floors [--rounds 5]

``--cli``: each row is a whole command (``python -m twin ...``, what a user waits for) run
alternately with ``PYTHONPATH=OLD_TREE`` and with this tree, ``--rounds`` times each, in the
same run (this machine is shared: its load changes within minutes, so only pairs compare).
Prints the median and minimum wall time of each, their ratio, and for commands with a
``--json`` ``time_s`` (the command's own work) its median too; and the process CPU time
(user + system of the child), which a loaded machine disturbs less than wall time. With
``--bytecode`` both trees run from compiled modules (each its own ``PYTHONPYCACHEPREFIX``,
filled by one untimed run of every row), as an installed twin does; without it the
environment decides (``PYTHONDONTWRITEBYTECODE=1`` compiles twin's sources in every command).

``--twin-by-n``: for the default scenario (fig2b, gravity number 5, gamma = (-1, -0.5, -2))
at each N: the build (``Twin(...)``) split into ``MjSpec.compile`` and the rest, and the warm
settle (``settle(warm_start=True)``, the first after the build and the best of ``--rounds``)
split into its parts measured alone: the reset (rest update, ``mj_resetData``, ``mj_forward``),
the warm start's static equilibrium (:func:`twin.sim.warm.static_equilibrium`, its
iterations), one ``mj_step`` (the settle takes ``steps`` of them and one ``mj_forward`` for its
result). With ``--old`` the build and the settle are also timed in the old tree, alternately.
Minima of ``--rounds``; the load average is printed.

``--floors``: what a row cannot go below without dropping a dependency or a check: the import of
each dependency alone in a fresh interpreter (with what it imports itself; an empty
interpreter's start is subtracted), and the README main job's own work split into the plan
(the loaded planner's SLSQP), the nine waypoint settles and the stability test of the rest
(the checks behind its verdict). Minima of ``--rounds``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The CLI rows of issue 27: (name, arguments after ``twin``).
ROWS = {
    "version": ["--version"],
    "help": ["--help"],
    "validate": ["validate", "models/scenarios/default.toml", "--under-loads", "--no-record",
                 "--json", "--quiet"],
    "solve": ["solve", "models/scenarios/fig3a_obstacle.toml", "--json"],
    "path": ["path", "models/scenarios/fig3c_obstacle.toml", "--json", "--quiet"],
    "reach": ["reach", "models/arms/fig2b.toml", "--samples", "8000", "--under-loads",
              "models/scenarios/default.toml", "--workers", "2", "--json", "--quiet",
              "--out", "{out}"],
    "simulate160": ["simulate", "models/scenarios/default.toml", "--segments", "160",
                    "--no-record", "--json", "--quiet"],
}


#: ``--bytecode``: each tree's compiled modules (and the libraries', compiled once per tree)
#: in a directory of their own, as an installed twin has them; else the environment decides
#: (``PYTHONDONTWRITEBYTECODE=1``: every command compiles twin's sources afresh).
BYTECODE: dict[str, str] = {}


def run_command(tree: str, args: list[str]) -> tuple[float, float, float | None]:
    """``(wall s, child CPU s, JSON time_s or None)`` of ``python -m twin ARGS`` in ``tree``."""
    env = {**os.environ, "PYTHONPATH": tree}
    if tree in BYTECODE:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = BYTECODE[tree]
    with tempfile.TemporaryDirectory() as tmp:  # a command's files go there, not into a tree
        argv = [a.replace("{out}", tmp) for a in args]
        before = os.times()
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "twin", *argv], cwd=tree, env=env,
                             capture_output=True, text=True)
        wall = time.perf_counter() - t0
        after = os.times()
    cpu = (after.children_user - before.children_user
           + after.children_system - before.children_system)
    if out.returncode not in (0, 1):
        raise SystemExit(f"{tree}: twin {' '.join(args)} exited {out.returncode}: "
                         f"{out.stderr.strip()[-400:]}")
    time_s = None
    if "--json" in args:
        data = json.loads(out.stdout)
        time_s = data.get("time_s") if isinstance(data, dict) else None
    return wall, cpu, time_s


def cli(old: str, rounds: int, rows: list[str], bytecode: bool = False) -> None:
    if bytecode:
        for tree in (old, str(ROOT)):
            BYTECODE[tree] = tempfile.mkdtemp(prefix="twin-bench-pyc-")
            for name in rows:  # compile every module the rows import, untimed
                run_command(tree, ROWS[name])
    print(f"machine load average {os.getloadavg()[0]:.2f}; old = {old}, new = {ROOT}; "
          f"bytecode: {'yes' if bytecode else os.environ.get('PYTHONDONTWRITEBYTECODE') != '1'}")
    print("| row | old wall median (min) | new wall median (min) | new/old | old CPU | new CPU "
          "| old time_s | new time_s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name in rows:
        res = {"old": [], "new": []}
        for _ in range(rounds):
            for key, tree in (("old", old), ("new", str(ROOT))):
                res[key].append(run_command(tree, ROWS[name]))

        def col(key, i, res=res):
            xs = [r[i] for r in res[key] if r[i] is not None]
            return (statistics.median(xs), min(xs)) if xs else (float("nan"), float("nan"))

        (ow, owm), (nw, nwm) = col("old", 0), col("new", 0)
        oc, nc = col("old", 1)[0], col("new", 1)[0]
        ot, nt = col("old", 2)[0], col("new", 2)[0]
        print(f"| {name} | {ow:.3f} ({owm:.3f}) | {nw:.3f} ({nwm:.3f}) | {nw / ow:.2f} "
              f"| {oc:.3f} | {nc:.3f} | {ot:.3f} | {nt:.3f} |", flush=True)
    print(f"machine load average {os.getloadavg()[0]:.2f} at the end")


def twin_by_n(ns: list[int], rounds: int) -> dict:
    """The build and warm-settle breakdown by N in this process's ``twin`` (ms)."""
    import dataclasses

    import mujoco
    import numpy as np

    from twin.sim import Twin, settle
    from twin.sim.params import params_from_scenario
    from twin.spec.scenario import load_scenario

    sc = load_scenario(ROOT / "models" / "scenarios" / "default.toml")
    G = np.array([-1.0, -0.5, -2.0])
    out = {}
    for N in ns:
        p = dataclasses.replace(params_from_scenario(sc), n_segments=N)
        row: dict = {}
        builds, compiles = [], []
        for _ in range(rounds):
            t = time.perf_counter()
            tw = Twin(sc.arm, p)
            builds.append(time.perf_counter() - t)
            t = time.perf_counter()
            tw.spec.compile()  # the spec it was built from, at its first rest
            compiles.append(time.perf_counter() - t)
        row["build_ms"] = 1e3 * min(builds)
        row["compile_ms"] = 1e3 * min(compiles)
        tw = Twin(sc.arm, p)
        t = time.perf_counter()
        first = settle(tw, G, warm_start=True)
        row["first_settle_ms"] = 1e3 * (time.perf_counter() - t)
        ts = []
        for _ in range(rounds):
            t = time.perf_counter()
            res = settle(tw, G, warm_start=True)
            ts.append(time.perf_counter() - t)
        row["settle_ms"] = 1e3 * min(ts)
        row["steps"] = res.steps
        row["warm_iterations"] = res.warm_iterations
        row["settled"] = bool(res.settled and first.settled)
        # the parts, each alone
        parts = {"reset": [], "warm": [], "step": [], "forward": []}
        have_warm = True
        try:
            from twin.sim.warm import static_equilibrium
        except ImportError:  # pragma: no cover - an old tree
            have_warm = False
        for _ in range(rounds):
            t = time.perf_counter()
            tw.reset(G, set_const=False)
            parts["reset"].append(time.perf_counter() - t)
            if have_warm:
                t = time.perf_counter()
                static_equilibrium(tw)
                parts["warm"].append(time.perf_counter() - t)
            t = time.perf_counter()
            mujoco.mj_step(tw.model, tw.data)
            parts["step"].append(time.perf_counter() - t)
            t = time.perf_counter()
            mujoco.mj_forward(tw.model, tw.data)
            parts["forward"].append(time.perf_counter() - t)
        for k, v in parts.items():
            if v:
                row[f"{k}_ms"] = 1e3 * min(v)
        row["nv"] = int(tw.model.nv)
        out[N] = row
    return out


#: ``--floors``: the dependencies a row's command imports (MPLBACKEND=Agg for matplotlib, as a
#: headless reach writes its PNG).
FLOOR_IMPORTS = ("numpy", "scipy.optimize", "scipy.stats", "mujoco", "matplotlib.pyplot")


def floors(rounds: int) -> None:
    """Print the import floors and the README main job's phases (module docstring)."""
    print(f"machine load average {os.getloadavg()[0]:.2f}")
    import_floors(rounds)
    main_job_phases(rounds)
    print(f"machine load average {os.getloadavg()[0]:.2f} at the end")


def import_floors(rounds: int) -> None:
    """Each of :data:`FLOOR_IMPORTS` alone in a fresh interpreter: the import and the whole
    process (minima of ``rounds``)."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    code = "import time; t = time.perf_counter(); {}; print(time.perf_counter() - t)"

    def alone(stmt: str) -> tuple[float, float]:
        out = []
        for _ in range(rounds):
            t = time.perf_counter()
            cp = subprocess.run([sys.executable, "-c", code.format(stmt)], env=env,
                                capture_output=True, text=True, check=True)
            out.append((time.perf_counter() - t, float(cp.stdout)))
        return min(w for w, _ in out), min(i for _, i in out)

    start, _ = alone("pass")
    print(f"| import (fresh interpreter; its start {start:.3f} s) | import s | whole process s |")
    print("|---|---:|---:|")
    for mod in FLOOR_IMPORTS:
        whole, imp = alone(f"import {mod}")
        print(f"| `{mod}` | {imp:.3f} | {whole:.3f} |", flush=True)


def main_job_phases(rounds: int) -> None:
    """The README main job in this process, on one BLAS thread as every twin command runs
    (docs/sweeps.md; on a shared two-core machine the default two threads made the stability
    test's 205 x 205 Cholesky ~150 ms): whole, the plan, the waypoint settles and the
    stability test (minima of ``rounds`` after one untimed run)."""
    import importlib

    import scipy.linalg  # noqa: F401 (its OpenBLAS is loaded before the count is set)

    from twin.batch.blas import blas_threads_for
    from twin.spec.scenario import load_scenario

    v = importlib.import_module("twin.loop.validate")  # the module (twin.loop.validate is
    # also the function's name in twin.loop)
    sc = load_scenario(ROOT / "models" / "scenarios" / "default.toml")
    spent: dict[str, list[float]] = {}

    def timed(name, fn):
        def wrapper(*args, **kw):
            t = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                spent.setdefault(name, []).append(time.perf_counter() - t)
        return wrapper

    parts = {"plan": "plan_path", "settles": "play_path", "stability": "_refine"}
    saved = {attr: getattr(v, attr) for attr in parts.values()}
    whole = []
    try:
        for name, attr in parts.items():
            setattr(v, attr, timed(name, saved[attr]))
        with blas_threads_for(1):
            v.validate(sc, under_loads=True)  # warm: imports, caches
            spent.clear()
            for _ in range(rounds):
                t = time.perf_counter()
                res = v.validate(sc, under_loads=True)
                whole.append(time.perf_counter() - t)
    finally:
        for attr, fn in saved.items():
            setattr(v, attr, fn)
    print(f"\nREADME main job in process ({res.verdict}, one BLAS thread): whole "
          f"{min(whole):.3f} s; " + ", ".join(f"{k} {min(x):.3f} s" for k, x in spent.items()))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cli", action="store_true")
    ap.add_argument("--twin-by-n", action="store_true")
    ap.add_argument("--floors", action="store_true")
    ap.add_argument("--old", default=None, metavar="OLD_TREE")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--bytecode", action="store_true",
                    help="--cli with compiled modules, as an installed twin has them")
    ap.add_argument("--row", action="append", choices=sorted(ROWS), default=None)
    ap.add_argument("--n", default="20,40,80,160")
    ap.add_argument("--json-out", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.cli:
        if a.old is None:
            ap.error("--cli needs --old OLD_TREE")
        cli(a.old, a.rounds, a.row or list(ROWS), a.bytecode)
    if a.floors:
        floors(a.rounds)
    if a.twin_by_n:
        ns = [int(x) for x in a.n.split(",")]
        if a.json_out:
            print(json.dumps(twin_by_n(ns, a.rounds)))
            return
        print(f"machine load average {os.getloadavg()[0]:.2f}")
        trees = [("new", str(ROOT))] + ([("old", a.old)] if a.old else [])
        results = {}
        for key, tree in trees:
            env = {**os.environ, "PYTHONPATH": tree}
            cp = subprocess.run([sys.executable, __file__, "--twin-by-n", "--json-out",
                                 "--n", a.n, "--rounds", str(a.rounds)], env=env, cwd=tree,
                                capture_output=True, text=True, check=True)
            results[key] = json.loads(cp.stdout)
        print("| N | nv | build ms (old) | compile ms | first settle ms (old) | warm settle ms "
              "(old) | steps | warm it. | reset ms | warm start ms | mj_step ms | mj_forward ms |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for N in ns:
            r = results["new"][str(N)]
            o = results.get("old", {}).get(str(N), {})

            def pair(k, r=r, o=o):
                return f"{r[k]:.1f}" + (f" ({o[k]:.1f})" if k in o else "")

            print(f"| {N} | {r['nv']} | {pair('build_ms')} | {r['compile_ms']:.1f} "
                  f"| {pair('first_settle_ms')} | {pair('settle_ms')} | {r['steps']} "
                  f"| {r['warm_iterations']} | {r['reset_ms']:.2f} | {r.get('warm_ms', 0):.2f} "
                  f"| {r['step_ms']:.2f} | {r['forward_ms']:.2f} |")
        print(f"machine load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
