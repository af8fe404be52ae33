"""Every user mistake is one line on stderr (or argparse's usage + error), exit code 2, no
traceback, and nothing written, checked before any expensive work.

The cases run in a scratch directory (the current directory of the call) so that "nothing
written" is checked on the whole tree a mistaken command could touch.
"""

import os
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
]


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    (tmp_path / "figs").mkdir()
    (tmp_path / "typo.toml").write_text(TYPO.format(arm=ARM))
    (tmp_path / "enclosed.toml").write_text(ENCLOSED.format(arm=ARM))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TWIN_RECORD_DIR", str(tmp_path / "recordings"))
    return tmp_path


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
