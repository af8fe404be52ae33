"""Nothing lost (issue 25, finding 8): a recording another run is writing is refused, not
silently overwritten; a run killed with ``kill -9`` leaves no stale lock; a recorder stopped
before its header leaves no empty file; two default names taken in the same second differ.
Real subprocesses and real signals where the fault is a process's."""

import datetime as dt
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twin.record.errors import RecordingInUse
from twin.record.replay import load_run
from twin.record.run_log import default_recording_path
from twin.record.writer import Recorder, check_not_in_use

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = str(ROOT / "models" / "scenarios" / "default.toml")


def test_a_second_recorder_on_the_same_file_is_refused_and_the_first_kept(tmp_path):
    path = tmp_path / "same.mcap"
    with Recorder(path) as first:
        first.add_metadata("twin.run", {"command": "first"})
        with pytest.raises(RecordingInUse, match="being recorded by another run"):
            Recorder(path)
        with pytest.raises(RecordingInUse):
            check_not_in_use(path)
    check_not_in_use(path)  # finished: free again
    from twin.record.reader import open_recording

    rec = open_recording(path)
    assert rec.metadata["twin.run"]["command"] == "first"  # not emptied by the refused one


def test_a_recorder_stopped_before_its_header_leaves_no_file(tmp_path, monkeypatch):
    from mcap.writer import Writer

    def interrupted(self, *a, **kw):  # Ctrl-C between the open and the header
        raise KeyboardInterrupt

    monkeypatch.setattr(Writer, "start", interrupted)
    path = tmp_path / "run.mcap"
    with pytest.raises(KeyboardInterrupt):
        Recorder(path)
    assert not path.exists()


def test_default_names_taken_in_the_same_second_differ(tmp_path):
    now = dt.datetime(2026, 12, 24, 0, 0, 0)
    a = default_recording_path("validate", "default", tmp_path, now=now)
    b = default_recording_path("validate", "default", tmp_path, now=now)
    assert a != b and a.exists() and b.exists()


def _start(argv, cwd):
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "twin", *argv], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _until_playing(proc):
    """Read the run's progress until the twin plays its path (the recorder is open)."""
    lines = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        line = proc.stderr.readline()
        lines.append(line)
        if "waypoint 2/" in line:
            return lines
        if not line and proc.poll() is not None:
            break
    proc.kill()
    pytest.fail("never played: " + "".join(lines))


@pytest.mark.parametrize("fault", ["concurrent", "kill -9"])
def test_recording_faults_on_real_processes(tmp_path, fault):
    rec = tmp_path / "same.mcap"
    # a long path (many waypoints), so the first run still records while the second starts
    # on a loaded machine; it is interrupted once the second was refused
    first = _start(["validate", DEFAULT, "--steps", "80", "--allow-long", "--record", str(rec),
                    "--record-every", "1"], tmp_path)
    lines = _until_playing(first)
    if fault == "concurrent":
        second = subprocess.run([sys.executable, "-m", "twin", "validate", DEFAULT, "--record",
                                 str(rec)], cwd=tmp_path, capture_output=True, text=True,
                                env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
        assert first.poll() is None, "the first run ended before the second started"
        assert second.returncode == 2, second.stderr
        assert "being recorded by another run" in second.stderr
        assert "Traceback" not in second.stderr
        os.killpg(first.pid, signal.SIGINT)  # the first run ends now, its recording whole
        first.wait(timeout=10)
        err = "".join(lines) + first.stderr.read()
        assert first.returncode == 130, err
        run = load_run(rec)
        assert run.recording.complete and run.outcome["status"] == "interrupted"
    else:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait(timeout=10)
        assert rec.stat().st_size > 0  # every finished chunk is in the file
        check_not_in_use(rec)  # the kernel dropped the dead run's lock: no stale lock
        with Recorder(rec) as again:  # and a new run records there
            again.add_metadata("twin.run", {"command": "again"})
