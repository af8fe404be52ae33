"""`twin inspect / replay / export`: nothing recoverable is an error, and bad paths are refused
in one line before any work."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.record.mcap_spec_reader import read_mcap
from twin.cli import main
from twin.record.run_log import RunLogger
from twin.sim import Twin, TwinParams, settle
from twin.spec.loads import Loads

ROOT = Path(__file__).resolve().parents[2]
GAMMA = np.array([-1.0, -0.5, -2.0])


def cli(argv: list[str]) -> int:
    """``twin ARGV``'s exit code, whether the parser exits (SystemExit) or main returns."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code)


def _twin(arms) -> Twin:
    return Twin(arms["fig2b"], TwinParams(n_segments=5, loads=Loads(density=2e-4,
                                                                      gravity=(0, -1.0, 0))),
                GAMMA)


@pytest.fixture(scope="module")
def recording(arms) -> bytes:
    """A small complete run, in memory (chunks of 2 KiB: several of them)."""
    tw = _twin(arms)
    buf = io.BytesIO()
    with RunLogger(buf, tw, record_every=2, command="test", chunk_size=2048) as log:
        log.describe(build_gamma=GAMMA)
        log.settle_results([settle(tw, GAMMA, on_step=log.on_step)])
    return buf.getvalue()


def _cuts(data: bytes) -> dict[str, bytes]:
    records = read_mcap(data).records
    _, h_off, h_len = next(r for r in records if r[0] == "Header")
    _, c_off, _ = next(r for r in records if r[0] == "Chunk")
    return {"after the header": data[: h_off + h_len],
            "before the first chunk": data[:c_off]}  # metadata and model, no message


COMMANDS = {"inspect": [], "replay": [], "csv": ["--csv", "{out}"],
            "png": ["--png", "{out}", "--no-render"]}


def _argv(kind: str, path: Path, out: Path) -> list[str]:
    command = "export" if kind in ("csv", "png") else kind
    return [command, str(path), *(a.format(out=out) for a in COMMANDS[kind])]


@pytest.mark.parametrize("kind", list(COMMANDS))
@pytest.mark.parametrize("cut", ["after the header", "before the first chunk"])
def test_nothing_recoverable_is_an_error(tmp_path, capsys, recording, kind, cut):
    path = tmp_path / "cut.mcap"
    path.write_bytes(_cuts(recording)[cut])
    out = tmp_path / "out"
    assert cli(_argv(kind, path, out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    command = "export" if kind in ("csv", "png") else kind
    assert len(err) == 1 and err[0].startswith(f"twin {command}: error: ") and \
        "nothing recoverable" in err[0] and "truncated" in err[0], err
    assert not out.exists(), "a refused export writes nothing, not even its directory"


@pytest.mark.parametrize("kind", list(COMMANDS))
def test_complete_recording_without_messages_is_an_error(tmp_path, capsys, arms, kind):
    path = tmp_path / "empty.mcap"
    with RunLogger(path, _twin(arms), command="test") as log:
        log.describe(build_gamma=GAMMA)  # the run ends before its first step
    out = tmp_path / "out"
    assert cli(_argv(kind, path, out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing recoverable: the recording holds no messages" in err[0]
    assert not out.exists()


def test_export_writes_when_there_is_something(tmp_path, capsys, recording):
    """The same command on the whole file succeeds (the refusals above are about the cut)."""
    path = tmp_path / "run.mcap"
    path.write_bytes(recording)
    assert cli(["export", str(path), "--csv", str(tmp_path / "c"), "--png",
                str(tmp_path / "p"), "--no-render"]) == 0
    assert {p.name for p in (tmp_path / "c").iterdir()} == {
        "twin_centerline.csv", "model_centerline.csv", "activation.csv"}
    assert [p.name for p in (tmp_path / "p").iterdir()] == ["centerlines.png"]


@pytest.mark.parametrize("option", ["--csv", "--png"])
@pytest.mark.parametrize("case", ["a file", "parent is a file"])
def test_export_refuses_unusable_directories_first(tmp_path, capsys, option, case):
    notes = tmp_path / "notes.md"
    notes.write_text("not a directory\n")
    target = {"a file": notes, "parent is a file": notes / "sub"}[case]
    # a corrupt recording: if it were read first, the error would be about it
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n\x01garbage")
    before = sorted(os.listdir(tmp_path))
    assert cli(["export", str(bad), option, str(target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    # argparse's usage, then the one error line naming the option
    assert err[-1].startswith(f"twin export: error: argument {option}: "), err
    assert "is a file" in err[-1]
    assert sorted(os.listdir(tmp_path)) == before and notes.read_text() == "not a directory\n"


def test_export_creates_missing_directories(tmp_path, recording):
    """Like --out and --record: missing parents of DIR are created (one policy for every
    output path, twin.commands._args)."""
    rec = tmp_path / "run.mcap"
    rec.write_bytes(recording)
    out = tmp_path / "new" / "tree"
    assert cli(["export", str(rec), "--csv", str(out)]) == 0
    assert (out / "twin_centerline.csv").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any directory")
def test_export_refuses_an_unwritable_parent(tmp_path, capsys, recording):
    path = tmp_path / "run.mcap"
    path.write_bytes(recording)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        assert cli(["export", str(path), "--csv", str(locked / "out")]) == 2
        assert "not writable" in capsys.readouterr().err
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


@pytest.mark.parametrize("command", ["export", "inspect", "replay"])
@pytest.mark.parametrize("case", ["directory", "missing"])
def test_recording_that_is_a_directory_or_missing(tmp_path, capsys, command, case):
    path = tmp_path / ("dir.mcap" if case == "directory" else "missing.mcap")
    if case == "directory":
        path.mkdir()
    extra = ["--csv", str(tmp_path / "out")] if command == "export" else []
    assert cli([command, str(path), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    # the last line is the error (argparse may print its usage line first), naming the file
    assert err and err[-1].startswith(f"twin {command}: error: ") and str(path) in err[-1]
    assert ("directory" if case == "directory" else "no such file") in err[-1]
    assert not any("Traceback" in line for line in err)
    assert not (tmp_path / "out").exists()


def test_fifo_is_refused_without_blocking(tmp_path):
    """A named pipe would block a reader forever; it is refused as not a regular file."""
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    done = subprocess.run([sys.executable, "-m", "twin", "inspect", str(fifo)],
                          capture_output=True, text=True, timeout=30,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 2
    err = done.stderr.strip().splitlines()  # argparse's usage lines, then the one error
    assert "not a regular file" in err[-1] and ": error:" in err[-1], err
    assert all(ln.startswith(("usage:", " ")) for ln in err[:-1]), err
