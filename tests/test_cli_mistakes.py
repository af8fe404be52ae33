"""Every user mistake is one line on stderr (or argparse's usage + error), exit code 2, no
traceback, and nothing written, checked before any expensive work.

The cases run in a scratch directory (the current directory of the call) so that "nothing
written" is checked on the whole tree a mistaken command could touch.
"""

import os
import re
from pathlib import Path

import pytest

from tests.conftest import ARMS
from twin.cli import main

ROOT = Path(__file__).resolve().parents[1]
SC = ROOT / "models" / "scenarios"
ARM = str(ARMS / "fig2b.toml")
DEFAULT = str(SC / "default.toml")
SAMPLE = str(ROOT / "recordings" / "sample_default.mcap")
README = str(ROOT / "README.md")
SI_ARM = str(ARMS / "si_one_ring.toml")
MEASURED = str(ROOT / "recordings" / "measured" / "si_one_ring_synthetic.csv")
BAG = str(ROOT / "recordings" / "measured" / "si_one_ring_synthetic.mcap")
GOAL1 = ROOT / "models" / "designs" / "fig2b_goals" / "goal1.toml"

TYPO = """name = "typo"
arm = "{arm}"
[objective]
type = "endpoint"
targt = [1.0, 2.0, 8.0]
"""
ENCLOSED = """name = "enclosed"
arm = "{arm}"
[objective]
type = "endpoint"
target = [1.0, 2.0, 8.0]
[[obstacles]]
type = "sphere"
name = "boulder"
center = [0.0, 0.0, 0.0]
radius = 1.0
"""

# (argv, a piece of the message that names the cause)
CASES = [
    # forward
    (["forward", "missing.toml", "--gamma=-1,-1,-1"], "no such file"),
    (["forward", str(ARMS), "--gamma=-1,-1,-1"], "is a directory"),
    (["forward", ARM, "--gamma=-1,-1"], "3 sectors"),
    (["forward", ARM, "--gamma=a,b,c"], "comma-separated numbers"),
    (["forward", ARM, "--gamma=nan,0,0"], "finite"),
    (["forward", ARM, "--gamma=1,0,0"], "outside [-8, 0]"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--points", "0"], "--points"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--points", "ten"], "integer"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--points", "30000000", "--json"], "--allow-long"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--points", "1000000000", "--allow-long"], "memory"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--plot", "figs"], "is a directory"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--plot", README + "/x.png"], "is a file"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--plot", "x.jpg"], ".png"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--view=1,2,3"], "ELEV,AZIM"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--gamma-min=0", "--gamma-max=-1"], "below"),
    (["forward", ARM, "--gamma", "-1,-1,-1"], "expected one argument"),
    # solve
    (["solve", "missing.toml"], "no such file"),
    (["solve", str(SC)], "is a directory"),
    (["solve", DEFAULT, "--starts", "0"], "--starts"),
    (["solve", DEFAULT, "--seed", "-1"], "--seed"),
    (["solve", DEFAULT, "--method", "newton"], "invalid choice"),
    (["solve", DEFAULT, "--plot", "figs"], "is a directory"),
    (["solve", "typo.toml"], "targt"),
    (["solve", "enclosed.toml"], "boulder"),
    # path
    (["path", DEFAULT, "--steps", "0"], "--steps"),
    (["path", DEFAULT, "--kind", "straight"], "invalid choice"),
    (["path", DEFAULT, "--steps", "100000"], "--allow-long"),
    (["path", "enclosed.toml"], "clamped base"),
    # simulate
    (["simulate", DEFAULT, "--segments", "1"], "--segments"),
    (["simulate", DEFAULT, "--segments", "1000"], "--allow-long"),
    (["simulate", DEFAULT, "--gamma=0.5,0,0"], "outside [-8, 0]"),
    (["simulate", DEFAULT, "--gamma=-1"], "3 sectors"),
    (["simulate", DEFAULT, "--max-steps", "0"], "--max-steps"),
    (["simulate", DEFAULT, "--record", "figs"], "is a directory"),
    (["simulate", DEFAULT, "--record", "/dev/null/run.mcap"], "is a file"),
    (["simulate", DEFAULT, "--record", "run.txt"], ".mcap"),
    (["simulate", DEFAULT, "--record", "r.mcap", "--no-record"], "not allowed with"),
    (["simulate", DEFAULT, "--record-every", "0"], "--record-every"),
    (["simulate", DEFAULT, "--mjcf", "figs"], "is a directory"),
    (["simulate", "enclosed.toml", "--gamma=-1,-1,-1"], "boulder"),
    # validate
    (["validate", DEFAULT, "--steps", "0"], "--steps"),
    (["validate", DEFAULT, "--segments", "1"], "--segments"),
    (["validate", DEFAULT, "--segments", "600"], "--allow-long"),
    (["validate", "typo.toml"], "did you mean 'target'"),
    # reach
    (["reach", ARM, "--samples", "0"], "--samples"),
    (["reach", ARM, "--seed", "-1"], "--seed"),
    (["reach", ARM, "--workers", "0"], "--workers"),
    (["reach", ARM, "--chunk", "0"], "--chunk"),
    (["reach", ARM, "--voxel", "0"], "--voxel"),
    (["reach", ARM, "--gamma-min=0", "--gamma-max=-1"], "below"),
    (["reach", ARM, "--color-by", "gamma_7"], "gamma_J"),
    (["reach", ARM, "--out", README], "is a file"),
    (["reach", ARM, "--out", "/dev/null/x"], "is a file"),
    (["reach", ARM, "--under-loads", "missing.toml"], "no such file"),
    (["reach", ARM, "--samples", "100000000", "--under-loads", DEFAULT], "--allow-long"),
    # compare-arms
    (["compare-arms", ARM, "--out", README], "is a file"),
    (["compare-arms", ARM, "--name", "a/b"], "without a directory"),
    (["compare-arms", ARM, "missing.toml"], "no such file"),
    # recordings
    (["replay", "missing.mcap"], "no such file"),
    (["replay", SAMPLE, "--tolerance", "-1"], "--tolerance"),
    (["replay", README], "README.md"),
    (["inspect", str(ROOT / "recordings")], "is a directory"),
    (["export", SAMPLE, "--csv", README], "README.md"),
    # the command itself
    (["simulat", DEFAULT], "invalid choice"),
    # -- issue 25: every text input decoded (binary, Latin-1), every blocking read bounded
    (["forward", "binary.toml", "--gamma=-1,-0.5,-2"], "not UTF-8"),
    (["forward", "latin1.toml", "--gamma=-1,-0.5,-2"], "byte 0xe9"),
    (["forward", "nul.toml", "--gamma=-1,-0.5,-2"], "binary file"),
    (["forward", "fifo.toml", "--gamma=-1,-0.5,-2"], "not a regular file"),
    (["forward", "/dev/zero", "--gamma=-1,-0.5,-2"], "not a regular file"),
    (["solve", "binary.toml"], "not UTF-8"),
    (["solve", "binary_arm.toml"], "not UTF-8"),
    (["solve", "fifo_arm.toml"], "not a regular file"),
    (["solve", "dir_arm.toml"], "is a directory"),
    (["reach", ARM, "--under-loads", "binary.toml"], "not UTF-8"),
    (["compare-arms", ARM, "binary.toml"], "not UTF-8"),
    (["sweep", "binary.toml"], "not UTF-8"),
    (["calibrate", SI_ARM, "binary.csv"], "not UTF-8"),
    (["calibrate", SI_ARM, "fifo.csv"], "not a regular file"),
    (["calibrate", SI_ARM, BAG, "--mapping", "binary.toml"], "not UTF-8"),
    (["replay-measured", SI_ARM, "binary.csv"], "not UTF-8"),
    (["inspect", "fifo.mcap"], "not a regular file"),
    (["calibrate", SI_ARM, "figs"], "without metadata.yaml"),
    (["forward", DEFAULT, "--gamma=-1,-1,-1"], "this is a scenario"),
    # every output path checked for writability before work
    (["forward", ARM, "--gamma=-1,-1,-1", "--plot", "/proc/x.png"], "cannot write into /proc"),
    (["simulate", DEFAULT, "--record", "/proc/x.mcap"], "cannot write into /proc"),
    (["simulate", DEFAULT, "--record", "/sys/x.mcap"], "cannot write into /sys"),
    (["simulate", DEFAULT, "--mjcf", "/proc/x.xml"], "cannot write into /proc"),
    (["sweep", "design.toml", "--out", "/dev/null"], "not a regular file"),
    (["reach", ARM, "--out", "/proc/r"], "cannot write into /proc"),
    (["reach", ARM, "--chunk-dir", "/proc/x"], "cannot write into /proc"),
    (["sweep", "design.toml", "--out", "/proc/x.csv"], "cannot write into /proc"),
    (["replay-measured", SI_ARM, MEASURED, "--record", "/proc/x.mcap"], "cannot write"),
    (["calibrate", SI_ARM, MEASURED, "--out", "/proc/x.toml"], "cannot write into /proc"),
    (["export", SAMPLE, "--csv", "/proc"], "cannot write into /proc"),
    (["export", SAMPLE, "--png", "/sys/x"], "cannot write into /sys"),
    # every number finite and in a sane range
    (["solve", "far.toml"], "magnitude"),
    (["forward", "long_arm.toml", "--gamma=-1,-1,-1"], "magnitude"),
    (["reach", ARM, "--gamma-max", "1e308"], "magnitude"),
    (["reach", ARM, "--gamma-min=-1e300"], "magnitude"),
    (["reach", ARM, "--voxel", "1e300"], "magnitude"),
    (["reach", ARM, "--voxel", "1e5"], "--voxel"),
    (["reach", ARM, "--voxel", "1e-9"], "--voxel"),
    (["replay-measured", SI_ARM, MEASURED, "--base-pose=1e300,0,0,0,0,0"], "magnitude"),
    (["calibrate", SI_ARM, "huge_cell.csv"], "magnitude"),
    (["calibrate", SI_ARM, MEASURED, "--noise", "1e300"], "magnitude"),
    (["validate", DEFAULT, "--duration", "1e300"], "magnitude"),
    (["validate", DEFAULT, "--duration", "inf"], "finite"),
    (["view", DEFAULT, "--speed", "1e300"], "magnitude"),
    (["forward", ARM, "--gamma=1e300,0,0"], "magnitude"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--points", "1e8"], "memory"),
    (["forward", ARM, "--gamma=-1,-1,-1", "--points", "1e100"], "memory"),
    # huge work refused up front, with an estimate or a memory check
    (["solve", DEFAULT, "--starts", "100000000"], "memory"),
    (["solve", DEFAULT, "--starts", "1e8"], "memory"),
    (["solve", DEFAULT, "--starts", "100000"], "--allow-long"),
    (["solve", "many_starts.toml"], "memory"),
    (["path", "many_starts.toml"], "memory"),
    (["validate", "many_starts.toml"], "memory"),
    (["sweep", "huge_grid.toml"], "designs"),
    (["sweep", "huge_points.toml"], "points"),
    (["reach", ARM, "--scheduler", "missing.json"], "no such file"),
    (["sweep", "design.toml", "--scheduler", "local:x"], "local:N"),
]


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    (tmp_path / "figs").mkdir()
    (tmp_path / "typo.toml").write_text(TYPO.format(arm=ARM))
    (tmp_path / "enclosed.toml").write_text(ENCLOSED.format(arm=ARM))
    _issue_25_files(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TWIN_RECORD_DIR", str(tmp_path / "recordings"))
    return tmp_path


def _issue_25_files(d: Path) -> None:
    """The inputs of issue 25's attack: binary, Latin-1 and NUL text, FIFOs, a scenario whose
    arm is binary, a FIFO or a directory, numbers far out of range, huge multistarts and
    design grids."""
    noise = bytes(range(128, 256)) * 32  # never valid UTF-8 (a lone continuation byte first)
    (d / "binary.toml").write_bytes(noise)
    (d / "binary.csv").write_bytes(noise)
    (d / "latin1.toml").write_bytes('[arm]\nname = "caf\u00e9"\n'.encode("latin-1"))
    (d / "nul.toml").write_bytes(b"[arm]\x00\n")
    for name in ("fifo.toml", "fifo.csv", "fifo.mcap"):
        os.mkfifo(d / name)
    goal = GOAL1.read_text().replace('"../../arms/', f'"{ARMS}/')
    (d / "binary_arm.toml").write_text(goal.replace(f'"{ARMS}/fig2b.toml"', '"binary.toml"'))
    (d / "fifo_arm.toml").write_text(goal.replace(f'"{ARMS}/fig2b.toml"', '"fifo.toml"'))
    (d / "dir_arm.toml").write_text(goal.replace(f'"{ARMS}/fig2b.toml"', '"figs"'))
    (d / "far.toml").write_text(goal.replace("target = [5.0, 0.0, 5.0]",
                                             "target = [1e300, 0.0, 5.0]"))
    (d / "many_starts.toml").write_text(goal.replace("starts = 8", "starts = 100000000"))
    arm = (ARMS / "fig2b.toml").read_text()
    (d / "long_arm.toml").write_text(re.sub(r"(?m)^length = .*$", "length = 1e308", arm))
    rows = Path(MEASURED).read_text().splitlines()
    first = next(i for i, r in enumerate(rows) if r.startswith("0,"))
    cells = rows[first].split(",")
    cells[6] = "1e308"
    rows[first] = ",".join(cells)
    (d / "huge_cell.csv").write_text("\n".join(rows) + "\n")
    head = f'arm = "{ARMS}/fig2b.toml"\n'
    task = f'[[goals]]\nscenario = "{GOAL1}"\nstarts = 1\n'
    (d / "design.toml").write_text(head + '[[parameters]]\nname = "length"\n'
                                   'values = [9.0, 10.0]\n' + task)
    (d / "huge_points.toml").write_text(head + '[[parameters]]\nname = "length"\n'
                                        'range = [5.0, 10.0]\npoints = 100000000\n' + task)
    (d / "huge_grid.toml").write_text(head + "".join(
        f'[[parameters]]\nname = "{p}"\nrange = [1.0, 2.0]\npoints = 1000\n'
        for p in ("length", "core_young")) + task)


def test_there_are_at_least_forty_cases():
    assert len(CASES) >= 40
    assert len({tuple(a) for a, _ in CASES}) == len(CASES)


@pytest.mark.parametrize("argv,cause", CASES, ids=[" ".join(Path(x).name for x in a)
                                                   for a, _ in CASES])
def test_mistake_is_one_line_exit_2_nothing_written(scratch, capsys, argv, cause):
    before = _tree(scratch)
    repo_before = _tree(ROOT / "recordings")
    try:
        code = main(argv)
    except SystemExit as e:  # argparse: usage + one error line
        code = e.code
    out, err = capsys.readouterr()
    assert code == 2, (code, err)
    assert "Traceback" not in err and "internal error" not in err
    lines = err.strip().splitlines()
    error_lines = [ln for ln in lines if ": error:" in ln]
    assert len(error_lines) == 1, err
    # argparse prints its usage lines first; twin's own errors are the only line
    assert all(ln.startswith(("usage:", " ")) for ln in lines[:-1]) or len(lines) == 1, err
    assert lines[-1] == error_lines[0]
    assert cause in err, err
    assert out == ""
    assert _tree(scratch) == before and _tree(ROOT / "recordings") == repo_before
    assert not (Path(os.getcwd()) / "MUJOCO_LOG.TXT").exists()
