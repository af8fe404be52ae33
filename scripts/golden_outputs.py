"""Capture the ``--json`` output of every ``twin`` command on every shipped arm and scenario, and
compare two captures.

A refactor that must not change behaviour is checked by capturing before and after::

    python scripts/golden_outputs.py capture /tmp/golden-before      # on the old code
    python scripts/golden_outputs.py capture /tmp/golden-after       # on the new code
    python scripts/golden_outputs.py compare /tmp/golden-before /tmp/golden-after

``compare`` walks both JSON trees and reports every value that differs by more than
``--rtol`` (default 1e-12) relative to ``max(1, |before|)``; wall-clock fields (``wall_s``,
``time_s`` where it is wall time, ``samples_per_s``) and file paths are skipped. Keys renamed on
purpose are mapped with ``--rename COMMAND:OLD=NEW`` so that the values are still compared.
Each case also records the exit code, which must not change.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ARMS = sorted((ROOT / "models" / "arms").glob("*.toml"))
SCENARIOS = sorted((ROOT / "models" / "scenarios").glob("*.toml"))
LOADED = ("default", "trunk")  # scenarios with [loads]

#: Keys whose values are wall-clock (never reproducible) or machine paths. ``time_s`` is wall
#: time (it was simulated time at the top of twin 0.1's simulate/validate output: compare that
#: with ``--rename simulate:time_s=sim_time``).
SKIP_KEYS = {"wall_s", "samples_per_s", "recording", "cloud", "csv", "plot", "path", "files",
             "versions", "mjcf", "time_s"}


def _n_gamma(arm_path: Path) -> int:
    sys.path.insert(0, str(ROOT))
    from twin.spec.arm import load_arm

    return load_arm(arm_path).n_gamma


def cases(out: Path) -> list[tuple[str, str, list[str]]]:
    """``(name, command kind, argv)`` of every captured run."""
    c: list[tuple[str, str, list[str]]] = []
    for arm in ARMS:
        n = _n_gamma(arm)
        gamma = ",".join(f"{-0.25 - 1.5 * ((3 * i) % n) / max(n - 1, 1):.6g}" for i in range(n))
        c.append((f"forward_{arm.stem}", "forward",
                  ["forward", str(arm), f"--gamma={gamma}", "--points", "20"]))
        c.append((f"reach_{arm.stem}", "reach",
                  ["reach", str(arm), "--samples", "4096", "--out", str(out / "reach"),
                   "--no-plot", "--csv", "no", "--quiet"]))
    c.append(("reach-loaded_fig2b", "reach-loaded",
              ["reach", str(ROOT / "models/arms/fig2b.toml"), "--samples", "48", "--workers",
               "1", "--under-loads", str(ROOT / "models/scenarios/default.toml"), "--out",
               str(out / "reach"), "--no-plot", "--csv", "no", "--quiet"]))
    c.append(("compare-arms_fig2", "compare-arms",
              ["compare-arms", *(str(ROOT / f"models/arms/fig2{x}.toml") for x in "abcd"),
               "--samples", "4096", "--out", str(out / "compare"), "--quiet"]))
    for sc in SCENARIOS:
        s = str(sc)
        c.append((f"solve_{sc.stem}", "solve", ["solve", s]))
        c.append((f"path_{sc.stem}", "path", ["path", s]))
        c.append((f"simulate_{sc.stem}", "simulate", ["simulate", s, "--no-record"]))
        c.append((f"validate_{sc.stem}", "validate", ["validate", s, "--no-record", "--quiet"]))
        if sc.stem in LOADED:
            c.append((f"solve-loaded_{sc.stem}", "solve-loaded", ["solve", s, "--under-loads"]))
            c.append((f"validate-loaded_{sc.stem}", "validate",
                      ["validate", s, "--under-loads", "--no-record", "--quiet"]))
    rec = out / "default.mcap"
    c.append(("simulate-recorded_default", "simulate",
              ["simulate", str(ROOT / "models/scenarios/default.toml"), "--record", str(rec)]))
    c.append(("inspect_default", "inspect", ["inspect", str(rec)]))
    c.append(("replay_default", "replay", ["replay", str(rec)]))
    sample = str(ROOT / "recordings" / "sample_default.mcap")
    c.append(("inspect_sample", "inspect", ["inspect", sample]))
    c.append(("replay_sample", "replay", ["replay", sample]))
    return c


def _run(case, out: Path) -> dict:
    name, kind, argv = case
    t0 = time.perf_counter()
    env = {**os.environ, "TWIN_RECORD_DIR": str(out / "recordings")}
    done = subprocess.run([sys.executable, "-m", "twin", *argv, "--json"], capture_output=True,
                          text=True, cwd=ROOT, env=env)
    try:
        data = json.loads(done.stdout) if done.stdout.strip() else None
    except json.JSONDecodeError:
        data = {"_unparsed_stdout": done.stdout}
    return {"name": name, "kind": kind, "argv": argv, "exit_code": done.returncode,
            "stderr_tail": done.stderr.strip().splitlines()[-3:], "data": data,
            "wall": time.perf_counter() - t0}


def capture(out: Path, jobs: int, only: str | None) -> int:
    out.mkdir(parents=True, exist_ok=True)
    todo = [c for c in cases(out) if only is None or only in c[0]]
    # the recorded run must exist before it is inspected and replayed
    needs = ("inspect_default", "replay_default")
    first = [c for c in todo if c[0] == "simulate-recorded_default"]
    late = [c for c in todo if c[0] in needs]
    rest = [c for c in todo if c not in first and c not in late]
    results = {}
    for group in (first, rest, late):
        with ThreadPoolExecutor(jobs) as ex:
            for r in ex.map(lambda c: _run(c, out), group):
                results[r["name"]] = r
                print(f"{r['name']:40s} exit {r['exit_code']}  {r['wall']:7.1f} s",
                      file=sys.stderr, flush=True)
    (out / "golden.json").write_text(json.dumps(results, indent=1, sort_keys=True))
    return 0


def _diff(a, b, path: str, kind: str, rtol: float, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in SKIP_KEYS:
                continue
            if k not in a:
                out.append(f"{path}.{k}: added")
            elif k not in b:
                out.append(f"{path}.{k}: removed")
            else:
                _diff(a[k], b[k], f"{path}.{k}", kind, rtol, out)
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} -> {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff(x, y, f"{path}[{i}]", kind, rtol, out)
        return
    if isinstance(a, bool) or isinstance(b, bool) or not (
            isinstance(a, int | float) and isinstance(b, int | float)):
        if a != b:
            out.append(f"{path}: {a!r} -> {b!r}")
        return
    if math.isnan(a) and math.isnan(b):
        return
    if abs(a - b) > rtol * max(1.0, abs(a)):
        out.append(f"{path}: {a!r} -> {b!r} (rel {abs(a - b) / max(1.0, abs(a)):.2e})")


def compare(before: Path, after: Path, rtol: float, renames: list[str]) -> int:
    A = json.loads((before / "golden.json").read_text())
    B = json.loads((after / "golden.json").read_text())
    rename: dict[str, dict[str, str]] = {}  # kind -> {old: new}
    for r in renames:
        kind, pair = r.split(":", 1)
        old, new = pair.split("=", 1)
        rename.setdefault(kind, {})[old] = new
    bad = 0
    for name in sorted(set(A) | set(B)):
        if name not in A or name not in B:
            print(f"{name}: only in {'before' if name in A else 'after'}")
            bad += 1
            continue
        a, b = A[name], B[name]
        diffs: list[str] = []
        if a["exit_code"] != b["exit_code"]:
            diffs.append(f"exit code {a['exit_code']} -> {b['exit_code']}")
        da, db = a["data"], b["data"]
        if isinstance(da, dict):  # compare the old key's value under its new name
            for old, new in rename.get(a["kind"], {}).items():
                if old in da:
                    da = {**{k: v for k, v in da.items() if k != old}, new: da[old]}
        _diff(da, db, "", a["kind"], rtol, diffs)
        status = "same" if not diffs else f"{len(diffs)} differences"
        print(f"{name}: {status}")
        for d in diffs[:40]:
            print(f"    {d}")
        if len(diffs) > 40:
            print(f"    ... {len(diffs) - 40} more")
        bad += bool(diffs)
    print(f"{bad} of {len(set(A) | set(B))} cases differ (rtol {rtol:g})")
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("capture", help="run every case, write DIR/golden.json")
    c.add_argument("dir", type=Path)
    c.add_argument("--jobs", type=int, default=1)
    c.add_argument("--only", default=None, help="only cases whose name contains this")
    k = sub.add_parser("compare", help="compare two captures")
    k.add_argument("before", type=Path)
    k.add_argument("after", type=Path)
    k.add_argument("--rtol", type=float, default=1e-12)
    k.add_argument("--rename", action="append", default=[], metavar="KIND:OLD=NEW")
    args = ap.parse_args(argv)
    if args.cmd == "capture":
        return capture(args.dir, args.jobs, args.only)
    return compare(args.before, args.after, args.rtol, args.rename)


if __name__ == "__main__":
    sys.exit(main())
