"""Planning rows of issue 13: whole ``twin`` commands, old tree vs this one, paired.

Each command runs as a fresh process (``python -m twin ...``, imports included: what a user
waits for) in the old tree and in this one alternately (working directory and ``PYTHONPATH``
both set to the tree: ``-m`` puts the working directory first on ``sys.path``), ``--rounds``
times; the table gives each side's minimum and median wall time and the ratio of the minima.
The JSON answers of the two sides are printed too (verdicts, costs; the loaded cloud's
``samples_per_s`` is its own ``time_s``, the pool's start included), so a speed-up that changed
an answer shows.

    python scripts/bench_plan.py --compare /tmp/base_ctl [--rounds 5] [--only path]

``--compare OLD_TREE``: a checkout of the old code with its compiled kernel built in place
(``git archive BASE | tar -x -C OLD_TREE``, then ``python setup.py build_ext --inplace``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: (name, twin arguments, JSON keys compared between the two sides)
CASES = [
    ("solve fig3a_obstacle", ["solve", "models/scenarios/fig3a_obstacle.toml"],
     ("reached", "feasible", "cost")),
    ("path fig3c_obstacle", ["path", "models/scenarios/fig3c_obstacle.toml", "--quiet"],
     ("clear", "at_goal", "end_error")),
    ("reach fig2b under loads, 2 workers",
     ["reach", "models/arms/fig2b.toml", "--under-loads", "models/scenarios/default.toml",
      "--workers", "2", "--out", "OUT", "--quiet"], ("count", "failed", "volume", "samples_per_s")),
]


def run(tree: Path, args: list[str]) -> tuple[float, dict]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    with tempfile.TemporaryDirectory() as tmp:
        args = [tmp if x == "OUT" else x for x in args]
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "twin", *args, "--json"],
                             cwd=tree, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    try:
        data = json.loads(out.stdout)
    except json.JSONDecodeError:
        data = {"exit": out.returncode, "stderr": out.stderr[-300:]}
    return wall, data


def _keys(data: dict, keys) -> dict:
    return {k: data.get(k) for k in keys if k in data}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", metavar="OLD_TREE", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--only", default=None, help="only cases whose name contains this")
    a = ap.parse_args(argv)
    print(f"nproc {os.cpu_count()}, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, load average {os.getloadavg()[0]:.2f}")
    rows = []
    for name, args, keys in CASES:
        if a.only and a.only not in name:
            continue
        times = {"old": [], "new": []}
        answers = {}
        for _ in range(a.rounds):
            for side, tree in (("old", a.compare.resolve()), ("new", ROOT)):
                wall, data = run(tree, args)
                times[side].append(wall)
                answers[side] = _keys(data, keys)
                if "samples_per_s" in data:  # the best throughput over the rounds
                    rate = max(data["samples_per_s"], answers.get(side + " best", 0.0))
                    answers[side + " best"] = rate
                    answers[side]["samples_per_s"] = rate
        lo, ln = min(times["old"]), min(times["new"])
        rows.append((name, lo, statistics.median(times["old"]), ln,
                     statistics.median(times["new"]), ln / lo, answers))
    print("\n| command | old min (s) | old median | new min (s) | new median | new / old |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, lo, mo, ln, mn, ratio, _ in rows:
        print(f"| `twin {name}` | {lo:.2f} | {mo:.2f} | {ln:.2f} | {mn:.2f} | {ratio:.2f} |")
    print(f"\nload average after the run {os.getloadavg()[0]:.2f}")
    for name, *_, answers in rows:
        print(f"{name}: old {answers.get('old')}\n{' ' * len(name)}  new {answers.get('new')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
