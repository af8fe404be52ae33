"""Attack the ``twin`` CLI as a new user would: every mistake of the mistake table plus runs
that must succeed, each as a real subprocess with a timeout; then count.

Usage::

    python scripts/mistakes_attack.py [--jobs 2] [--timeout 90] [--json]

A *mistake* (tests/test_cli_mistakes.py CASES, issue 25's attack included) must be a clean
refusal: exit 2, one ``twin ...: error:`` line on stderr (argparse's usage lines before it
allowed), no traceback, nothing on stdout. A *correct run* (CORRECT below) must exit 0 or 1
(a verdict) without a traceback. Anything else is a failure: an internal error (exit 70), a
traceback, a hang past ``--timeout`` (a FIFO read, a blocked cluster), a mistake that ran,
or a run that was refused. Prints the counts and every failure; exits 1 if there was any.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.test_cli_mistakes import (  # noqa: E402  (the table is the tests')
    ARM,
    BAG,
    CASES,
    DEFAULT,
    ENCLOSED,
    SAMPLE,
    SI_ARM,
    TYPO,
    _issue_25_files,
)

MAPPING = str(ROOT / "recordings" / "measured" / "si_one_ring_synthetic_ros.toml")
SMALL = ['--samples', '64', '--no-plot']

#: Runs that must succeed (exit 0, or 1 for a verdict that failed), each a row of issue 25:
#: a BOM, integers written as floats, capped workers, a bag directory, NaN under --json.
CORRECT = [
    ["forward", "bom.toml", "--gamma=-1,-0.5,-2"],
    ["forward", ARM, "--gamma=-1,-0.5,-2", "--points", "1e3", "--json"],
    ["solve", DEFAULT, "--starts", "4", "--json"],
    ["solve", DEFAULT, "--plot", "solve.png"],
    ["reach", ARM, *SMALL, "--workers", "1000000000", "--out", "r1"],
    ["reach", ARM, *SMALL, "--scheduler", "local:1000000000", "--out", "r2"],
    ["reach", ARM, *SMALL, "--gamma-max", "1e11", "--out", "r3", "--json"],
    ["compare-arms", ARM, str(ROOT / "models" / "arms" / "fig2a.toml"), "--samples", "64",
     "--out", "c1"],
    ["sweep", "design.toml", "--out", "s1.csv", "--no-plot", "--json"],
    ["sweep", "design.toml", "--out", "s2.csv", "--no-plot", "--workers", "2"],
    ["sweep", "heavy.toml", "--out", "s3.csv", "--no-plot", "--json"],
    ["calibrate", SI_ARM, "bagdir", "--mapping", MAPPING, "--fit", "gain", "--json"],
    ["calibrate", SI_ARM, BAG, "--mapping", MAPPING, "--fit", "gain"],
    ["calibrate", SI_ARM, "one_marker.csv", "--fit", "gain,helix_angle", "--json"],
    ["inspect", SAMPLE, "--json"],
    ["replay", SAMPLE],
    ["export", SAMPLE, "--csv", "e1", "--png", "e2", "--no-render"],
    ["simulate", DEFAULT, "--record", "run.mcap", "--max-steps", "200"],
    ["validate", DEFAULT, "--record", "val.mcap"],
]


def scratch() -> Path:
    """The working directory of the attack: the mistake table's files and the correct
    runs' inputs."""
    d = Path(tempfile.mkdtemp(prefix="twin-attack-"))
    (d / "figs").mkdir()
    (d / "typo.toml").write_text(TYPO.format(arm=ARM))
    (d / "enclosed.toml").write_text(ENCLOSED.format(arm=ARM))
    _issue_25_files(d)
    (d / "bom.toml").write_bytes(b"\xef\xbb\xbf" + Path(ARM).read_bytes())
    bag = d / "bagdir"
    bag.mkdir()
    (bag / "run_0.mcap").write_bytes(Path(BAG).read_bytes())
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  storage_identifier: "
                                       "mcap\n")
    rows = (ROOT / "recordings" / "measured" / "si_one_ring_synthetic.csv").read_text()
    lines = rows.splitlines()
    head = [r for r in lines if r.startswith("#") or r.startswith("sample,")]
    first = next(r for r in lines if r.startswith("0,"))
    (d / "one_marker.csv").write_text("\n".join([*head, first]) + "\n")
    goal = ROOT / "models" / "designs" / "fig2b_goals" / "goal1.toml"
    (d / "heavy.toml").write_text(  # high gravity numbers: NaN goal errors under --json
        f'arm = "{ROOT}/models/arms/fig2b.toml"\n[[parameters]]\nname = "gravity_number"\n'
        f'values = [32.0, 64.0]\n[[goals]]\nscenario = "{goal}"\nunder_loads = true\n'
        'starts = 2\n')
    return d


def run_one(argv: list[str], cwd: Path, timeout: float, tree: Path = ROOT) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "TWIN_RECORD_DIR": str(cwd / "recordings")}
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-m", "twin", *argv], cwd=cwd, env=env,
                           capture_output=True, text=True, timeout=timeout,
                           stdin=subprocess.DEVNULL)
        code, out, err = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as e:
        code, out, err = None, e.stdout or "", e.stderr or ""
        out, err = (x.decode() if isinstance(x, bytes) else x for x in (out, err))
    return {"argv": argv, "code": code, "stdout": out, "stderr": err,
            "time_s": time.perf_counter() - t0}


def refusal_problem(r: dict, cause: str) -> str | None:
    """Why ``r`` is not a clean refusal naming ``cause`` (None: it is one)."""
    err = r["stderr"]
    if r["code"] is None:
        return "hung (timeout)"
    if "Traceback" in err or "internal error" in err:
        return f"traceback / internal error (exit {r['code']})"
    if r["code"] != 2:
        return f"exit {r['code']}, expected 2"
    lines = err.strip().splitlines()
    if sum(": error:" in ln for ln in lines) != 1 or ": error:" not in lines[-1]:
        return "not one error line"
    if cause not in err:
        return f"the message does not name the cause ({cause!r})"
    if r["stdout"]:
        return "printed on stdout"
    return None


def run_problem(r: dict) -> str | None:
    """Why ``r`` is not a correct run (None: it is one)."""
    if r["code"] is None:
        return "hung (timeout)"
    if "Traceback" in r["stderr"] or "internal error" in r["stderr"]:
        return f"traceback / internal error (exit {r['code']})"
    if r["code"] not in (0, 1):
        return f"exit {r['code']}: {r['stderr'].strip().splitlines()[-1:]}"
    if "--json" in r["argv"] and r["code"] == 0:
        try:
            json.loads(r["stdout"], parse_constant=lambda c: (_ for _ in ()).throw(
                ValueError(f"{c} in the JSON")))
        except ValueError as e:
            return f"--json output is not strict JSON: {e}"
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="commands run at once (default 2)")
    ap.add_argument("--timeout", type=float, default=90.0, help="seconds before a hang")
    ap.add_argument("--json", action="store_true", help="print the counts as JSON")
    ap.add_argument("--tree", type=Path, default=ROOT, help="the twin source tree to attack "
                    "(default this one; another checkout shows its own counts)")
    args = ap.parse_args()
    d = scratch()
    jobs = [("mistake", argv, cause) for argv, cause in CASES]
    jobs += [("correct", argv, None) for argv in CORRECT]
    with ThreadPoolExecutor(args.jobs) as ex:
        results = list(ex.map(lambda j: (j, run_one(j[1], d, args.timeout, args.tree)),
                              jobs))
    counts = {"clean refusals": 0, "correct runs": 0, "failures": 0}
    failures = []
    for (kind, argv, cause), r in results:
        why = refusal_problem(r, cause) if kind == "mistake" else run_problem(r)
        if why is None:
            counts["clean refusals" if kind == "mistake" else "correct runs"] += 1
        else:
            counts["failures"] += 1
            failures.append({"kind": kind, "argv": " ".join(argv), "why": why})
    total = sum(counts.values())
    if args.json:
        print(json.dumps({"cases": total, **counts, "failed": failures}, indent=1))
    else:
        print(f"{total} cases: {counts['clean refusals']} clean refusals, "
              f"{counts['correct runs']} correct runs, {counts['failures']} failures")
        for f in failures:
            print(f"  FAIL ({f['kind']}) twin {f['argv']}: {f['why']}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
