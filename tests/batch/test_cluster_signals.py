"""Signals under ``--scheduler local:N`` are as clean as under the local pool (issue 25,
finding 9): Ctrl-C or SIGTERM while the cluster starts or while it runs chunks ends the run
with exit 130 / 143 within 2 s, one line on stderr (no Dask traceback, no dashboard's "port
8787 in use" warning: the port is held by the test), and no worker left behind. Real
subprocesses, real signals."""

import contextlib
import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.test_interrupt import STOP_WITHIN_S, _alive, _children

# not imported in this process (the runs are subprocesses): its tblib pickling would change
# how other tests' exceptions cross a process pool
pytestmark = pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                                reason="no dask.distributed")

ROOT = Path(__file__).resolve().parents[2]
ARM = str(ROOT / "models" / "arms" / "fig2b.toml")
DEFAULT = str(ROOT / "models" / "scenarios" / "default.toml")


@contextlib.contextmanager
def _port_8787_taken():
    s = socket.socket()
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("", 8787))
        s.listen()
    except OSError:
        pass  # taken already: as good
    try:
        yield
    finally:
        s.close()


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        kids = _children(todo.pop())
        out += kids
        todo += kids
    return out


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find the workers")
@pytest.mark.parametrize("sig,when", [(signal.SIGINT, "starting"), (signal.SIGTERM, "starting"),
                                      (signal.SIGTERM, "running")])
def test_a_signal_stops_a_local_cluster_run_cleanly(tmp_path, sig, when):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    chunks = tmp_path / "chunks"
    with _port_8787_taken():
        proc = subprocess.Popen(
            [sys.executable, "-m", "twin", "reach", ARM, "--samples", "4000", "--under-loads",
             DEFAULT, "--chunk", "16", "--scheduler", "local:2", "--chunk-dir", str(chunks),
             "--allow-long", "--quiet", "--no-plot", "--out", str(tmp_path / "out")],
            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 90:
            if proc.poll() is not None:
                pytest.fail(f"exited early ({proc.returncode}): {proc.stderr.read()}")
            if when == "starting" and _children(proc.pid):
                break  # the first worker processes are being spawned
            if when == "running" and chunks.is_dir() and any(chunks.glob("*.npz")):
                break  # chunks are coming back from the workers
            time.sleep(0.02)
        else:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("never reached the state to interrupt")
        workers = _descendants(proc.pid)
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # Ctrl-C reaches the whole process group
        else:
            proc.send_signal(sig)
        t1 = time.monotonic()
        try:
            proc.wait(timeout=STOP_WITHIN_S + 5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("still running 7 s after the signal")
        stopped = time.monotonic() - t1
    err = proc.stderr.read()
    deadline = time.monotonic() + STOP_WITHIN_S
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [w for w in workers if _alive(w)]
    for w in left:
        with contextlib.suppress(OSError):
            os.kill(w, signal.SIGKILL)
    assert proc.returncode == 128 + sig, err
    assert stopped < STOP_WITHIN_S, (stopped, err)
    assert err.strip().splitlines() == [
        f"twin reach: {'interrupted' if sig == signal.SIGINT else 'terminated'}"], err
    assert not left, f"processes left behind: {left}"
