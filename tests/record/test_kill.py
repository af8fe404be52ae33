"""A killed run keeps its recording: every finished chunk is in the file, not in a buffer."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

from twin.cli import main
from twin.record.errors import RecordingWarning
from twin.record.reader import open_recording
from twin.record.writer import Recorder, encode_json

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "models" / "scenarios" / "default.toml"


def _read_live(path: Path):
    """Open a file another writer still holds (it has no footer yet)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        rec = open_recording(path)
    return rec, [m.data["step"] for m in rec.messages() if m.topic == "/twin/settle"]


def test_path_recorder_puts_every_finished_record_in_the_file(tmp_path):
    """Read the file from disk while the recorder is still open: the header and metadata are
    there at once, and all messages but those of the chunk in progress. (With an 8 KiB Python
    buffer in between, small compressed chunks would sit in memory and a kill would lose
    them all.)"""
    path = tmp_path / "live.mcap"
    chunk = 1024
    rec = Recorder(path, chunk_size=chunk)
    try:
        rec.add_metadata("twin.run", {"command": "test"})
        live, steps = _read_live(path)
        assert live.metadata == {"twin.run": {"command": "test"}} and steps == []
        sizes = []
        for k in range(400):
            msg = {"step": k, "kinetic_energy": 1.0 / (k + 1), "max_velocity": 0.0,
                   "settled": False}
            sizes.append(len(encode_json(msg)))
            rec.write("/twin/settle", msg, k * 1000)
        live, steps = _read_live(path)
        assert not live.complete
        assert steps == list(range(len(steps))), "what is in the file is exactly the start"
        # the chunk in progress holds at most `chunk` bytes of records, each longer than its
        # message's JSON
        assert 400 - len(steps) <= chunk // min(sizes) + 1
    finally:
        rec.finish()
    assert _read_live(path)[0].complete


def test_kill_9_mid_run_leaves_a_readable_recording(tmp_path, capsys):
    """A real `twin validate --record` killed with SIGKILL: inspect and replay read what it
    wrote, warn about the truncation in one line, and the recovered states replay."""
    out = tmp_path / "run.mcap"
    cwd = tmp_path / "cwd"  # the run's working directory: nothing may appear there
    cwd.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "twin", "validate", str(DEFAULT), "--record", str(out),
         "--record-every", "1"],
        cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONPATH": str(ROOT)})
    # The metadata and MJCF attachment take ~45 KB, each zstd chunk of this run ~55 KB: past
    # 200 KB at least two chunks are complete, and the run (3.2 MB in all) is far from done.
    threshold = 200_000
    deadline = time.monotonic() + 60
    try:
        while not (out.exists() and out.stat().st_size > threshold):
            assert proc.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline, "the recording never grew"
            time.sleep(0.005)
        assert proc.poll() is None
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL

    done = subprocess.run([sys.executable, "-m", "twin", "inspect", str(out), "--json"],
                          capture_output=True, text=True, timeout=60, cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    err = done.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("twin inspect: warning: ") and \
        "truncated" in err[0], err
    info = json.loads(done.stdout)
    assert info["complete"] is False and info["command"] == "validate"
    assert info["message_count"] > 0 and info["channels"]["/twin/state"]["messages"] > 1

    assert main(["replay", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["verified"] is True and res["complete"] is False
    assert res["states_compared"] == info["channels"]["/twin/state"]["messages"]
    assert res["model_matches_attachment"] is True
    assert sorted(os.listdir(cwd)) == []
