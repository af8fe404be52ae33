"""Ctrl-C and SIGTERM stop a command within 2 s with exit 130 / 143, worker processes included,
and a recording being written is finished: real subprocesses, real signals."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twin.record.replay import load_run

ROOT = Path(__file__).resolve().parents[1]
ARM = str(ROOT / "models" / "arms" / "fig2b.toml")
DEFAULT = str(ROOT / "models" / "scenarios" / "default.toml")
#: The bar of the issue: stopped within this many seconds of the signal.
STOP_WITHIN_S = 2.0


def _children(pid: int) -> list[int]:
    """Direct children of ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited


def _start(argv, tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "twin", *argv], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for(proc, predicate, timeout=60.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if predicate():
            return
        if proc.poll() is not None:
            pytest.fail(f"exited early ({proc.returncode}): {proc.stderr.read()}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail("the command never reached the state to interrupt")


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find the workers")
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_loaded_reach_stops_with_its_workers(tmp_path, sig, code):
    proc = _start(["reach", ARM, "--samples", "20000", "--under-loads", DEFAULT, "--workers",
                   "2", "--allow-long", "--quiet", "--out", "out"], tmp_path)
    _wait_for(proc, lambda: len(_children(proc.pid)) >= 2)
    time.sleep(0.5)  # the workers are busy with chunks now
    workers = _children(proc.pid)
    # Ctrl-C reaches the whole process group; SIGTERM (a kill, a scheduler) only the parent
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    t0 = time.monotonic()
    try:
        proc.wait(timeout=STOP_WITHIN_S + 3)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("still running 5 s after the signal")
    stopped = time.monotonic() - t0
    deadline = time.monotonic() + STOP_WITHIN_S
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [w for w in workers if _alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    err = proc.stderr.read()
    assert proc.returncode == code, err
    assert stopped < STOP_WITHIN_S, stopped
    assert not left, f"workers left behind: {left}"
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("twin reach: ")


def test_interrupted_validate_finishes_its_recording(tmp_path):
    rec = tmp_path / "run.mcap"
    proc = _start(["validate", DEFAULT, "--record", str(rec), "--record-every", "1"], tmp_path)
    # interrupt while the twin is playing the path (the progress names the waypoints)
    lines = []

    def playing():
        line = proc.stderr.readline()
        lines.append(line)
        return "waypoint 3/" in line

    _wait_for(proc, playing)
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=STOP_WITHIN_S + 3)
    err = "".join(lines) + proc.stderr.read()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    run = load_run(rec)  # complete: summary and index written on the way out
    assert run.recording.complete
    assert run.outcome["status"] == "interrupted"
    assert "KeyboardInterrupt" in run.outcome["reason"]


_TERMINATE_AND_EXIT = """
import time
from twin.batch.run import LocalPool
pool = LocalPool(2)
futures = [pool.submit(time.sleep, 5) for _ in range(6)]
time.sleep(0.3)
pool.terminate()
"""


def test_a_terminated_pool_exits_without_a_traceback():
    """An interrupted run terminates its pool and exits at once. CPython 3.11's exit hook of
    ``concurrent.futures`` writes to the pool's wake-up pipe while the pool's manager thread
    may be closing it: ``OSError: Bad file descriptor`` printed after "terminated" in about 1
    exit in 13 before ``LocalPool.terminate`` waited for that thread (measured: 3 of 40; none
    of 100 after). Ten exits, two at a time: each must be silent and clean."""
    for _ in range(5):
        procs = [subprocess.Popen([sys.executable, "-c", _TERMINATE_AND_EXIT], cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for _ in range(2)]
        for p in procs:
            out, err = p.communicate(timeout=30)
            assert p.returncode == 0 and err == "", err


class _SignalInDel:
    """Delivers SIGTERM's handler inside ``__del__``, where Python drops the exception it
    raises (as it does in a fork's at-fork hooks): the case the stop request is there for."""

    def __del__(self):
        from twin import cli

        cli._on_signal(signal.SIGTERM, None)


def test_an_interrupt_lost_in_a_hook_still_ends_the_command(monkeypatch, capsys):
    """The handler's exception is swallowed (``__del__`` during the command); the command
    finishes, and main still reports the signal: exit 143, "terminated", no result printed,
    and no "Exception ignored" traceback. The stop request is cleared for the next call."""
    import twin.spec.arm as forward  # the command imports load_arm from there as it runs
    from twin import cli
    from twin.batch.run import stop_requested

    real = forward.load_arm

    def load_and_signal(path):
        _SignalInDel()  # collected at once: its __del__ runs here, inside the command
        return real(path)

    monkeypatch.setattr(forward, "load_arm", load_and_signal)
    code = cli.main(["forward", ARM, "--gamma=-1,-0.5,-2", "--json"])
    out, err = capsys.readouterr()
    assert code == 143 and out == ""
    assert err.strip() == "twin forward: terminated"
    assert not stop_requested()
    monkeypatch.setattr(forward, "load_arm", real)
    assert cli.main(["forward", ARM, "--gamma=-1,-0.5,-2", "--json"]) == 0


def test_an_error_a_signal_caused_is_not_reported_as_a_bug(monkeypatch, capsys):
    """A signal that lands in a C extension's module init makes the import fail
    (``ImportError: initialization failed``, seen in a stress loop of SIGTERMs): with a stop
    requested, main reports the signal (143), not an internal error (70)."""
    import twin.spec.arm as forward  # the command imports load_arm from there as it runs
    from twin import cli

    def broken_by_the_signal(path):
        _SignalInDel()
        raise ImportError("initialization failed")

    monkeypatch.setattr(forward, "load_arm", broken_by_the_signal)
    code = cli.main(["forward", ARM, "--gamma=-1,-0.5,-2", "--json"])
    _, err = capsys.readouterr()
    assert code == 143 and err.strip() == "twin forward: terminated"
    monkeypatch.setattr(forward, "load_arm", lambda path: (_ for _ in ()).throw(
        ImportError("initialization failed")))
    assert cli.main(["forward", ARM, "--gamma=-1,-0.5,-2"]) == cli.EXIT_INTERNAL  # a real bug
    assert "internal error" in capsys.readouterr().err


def _cli_handler():
    """Install the CLI's SIGINT handler (as ``twin`` does) for the test; return the old one."""
    from twin import cli

    return signal.signal(signal.SIGINT, cli._on_signal)


def test_a_signal_inside_a_deferred_section_arrives_at_its_end():
    from twin.interrupt import deferred_signals, request_stop, stop_requested

    old = _cli_handler()
    done = []
    try:
        with pytest.raises(KeyboardInterrupt):
            with deferred_signals():
                with deferred_signals():  # nested: held to the outermost end
                    signal.raise_signal(signal.SIGINT)
                    done.append("inner")
                assert stop_requested()  # the request is set at once, the raise waits
                done.append("outer")
        assert done == ["inner", "outer"]
        with pytest.raises(KeyboardInterrupt):  # outside a section: at once, as before
            signal.raise_signal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, old)
        request_stop(False)


def _interrupt_a_chunk(tmp_path, monkeypatch, handler):
    """Record 10,000 messages with ``handler`` on SIGINT and raise SIGINT inside the first
    chunk's compression; returns (messages started, the recording read back, SIGINT's handler
    after the recorder closed)."""
    import mcap.writer

    from twin.interrupt import request_stop
    from twin.record.reader import open_recording
    from twin.record.writer import Recorder

    if not hasattr(mcap.writer, "zstandard"):
        pytest.skip("no zstd in mcap here")
    real = mcap.writer.zstandard.compress
    fired = []

    def compress_and_signal(data, *a, **kw):
        if not fired:
            fired.append(len(data))
            signal.raise_signal(signal.SIGINT)  # Ctrl-C in the middle of the chunk
        return real(data, *a, **kw)

    monkeypatch.setattr(mcap.writer.zstandard, "compress", compress_and_signal)
    old = signal.signal(signal.SIGINT, handler)
    path = tmp_path / "run.mcap"
    started = 0
    try:
        with pytest.raises(KeyboardInterrupt):
            with Recorder(path, compression="zstd", chunk_size=4096) as rec:
                rec.channel("/x", "foxglove.Log")
                for k in range(10_000):
                    started += 1
                    rec.write_plain("/x", {"k": k, "pad": "x" * 200}, 1_000 + k)
        after = signal.getsignal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, old)
        request_stop(False)
    assert fired and started < 10_000  # it was interrupted inside a chunk's compression
    # open_recording raises unless the statistics agree with the file
    return started, open_recording(path), after


def test_a_recording_interrupted_while_it_compresses_a_chunk_keeps_the_chunk(
        tmp_path, monkeypatch):
    # The MCAP writer counts a message, then takes a full chunk's messages and compresses
    # them before writing: a Ctrl-C there lost the chunk and kept the count (statistics 1515,
    # the file 1477, seen in tests/record/test_in_use.py on a loaded machine). The signal now
    # waits for the write; the recording holds every message it counts.
    from twin import cli

    started, got, _ = _interrupt_a_chunk(tmp_path, monkeypatch, cli._on_signal)
    assert got.complete
    # every message whose write began is in, the interrupted one too (the signal waited)
    assert sum(1 for _ in got.messages(["/x"])) == started


def test_a_library_callers_ctrl_c_waits_for_the_chunk_too(tmp_path, monkeypatch):
    """The same interrupt with Python's default SIGINT handler (a script or a notebook using
    the library; the CLI's handler is not installed): while the recorder is open a stand-in
    holds the signal inside a write, the KeyboardInterrupt comes at the write's end, and the
    default is back once the recording is finished (twin.interrupt.hold_default_signals)."""
    started, got, after = _interrupt_a_chunk(tmp_path, monkeypatch, signal.default_int_handler)
    assert after is signal.default_int_handler  # restored
    assert got.complete
    assert sum(1 for _ in got.messages(["/x"])) == started
