"""The execution layer: chunk order independent of the executor, a dead worker costs only a
retry of its chunk, finished chunks are read back instead of recomputed."""

import os
import subprocess
import sys
import threading
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pytest

from twin.analysis.reach import reach_cloud
from twin.batch import ChunkStore, fingerprint, open_executor, process_pool, run_chunks
from twin.batch.run import STOP_POLL_S, parse_scheduler, request_stop, stop_requested
from twin.errors import SpecError, TwinError
from twin.spec.arm import load_arm

ARMS = Path(__file__).resolve().parents[2] / "models" / "arms"


def square_chunk(k, x):
    """A chunk whose result identifies it: (k, x^2)."""
    return (np.asarray(k), np.asarray(x, dtype=float) ** 2)


class _Unpicklable(RuntimeError):
    def __init__(self, message, *, code):  # a keyword-only argument: pickle cannot rebuild it
        super().__init__(message)
        self.code = code


class _UnpicklableSpecError(SpecError):
    def __init__(self, k, *, code):  # as above: pickle cannot rebuild it
        super().__init__(f"chunk{k}", "bad value")
        self.code = code


def fail_unpicklably(k):
    raise _Unpicklable(f"chunk {k} failed", code=k)


def refuse_unpicklably(k):
    raise _UnpicklableSpecError(k, code=k)


def test_an_unpicklable_chunk_error_is_named_not_a_dead_worker():
    """Without the wrapper the parent fails to unpickle the exception, the pool reports a dead
    worker, and the chunk is retried until BrokenProcessPool hides the cause. A bug stays a bug
    (ChunkCrash, not a TwinError); a deliberate error stays one (ChunkError, a TwinError)."""
    from twin.batch import ChunkCrash, ChunkError

    with process_pool(1) as ex:
        with pytest.raises(ChunkCrash, match="_Unpicklable: chunk 0") as bug:
            run_chunks(fail_unpicklably, [(0,)], executor=ex)
        assert not isinstance(bug.value, TwinError)
        with pytest.raises(ChunkError, match="_UnpicklableSpecError: chunk1: bad value") as e:
            run_chunks(refuse_unpicklably, [(1,)], executor=ex)
        assert isinstance(e.value, TwinError)
    with pytest.raises(_Unpicklable):  # in this process it is the chunk's own exception
        run_chunks(fail_unpicklably, [(0,)])


def die_once(marker, k):
    """Kill this worker process the first time any chunk runs (a worker dying under it)."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return (np.asarray(k),)


def test_order_is_chunk_order_on_a_pool():
    chunks = [(k, np.arange(k + 1.0)) for k in range(12)]
    seen = []
    with process_pool(2) as ex:
        out = run_chunks(square_chunk, chunks, executor=ex,
                         progress=lambda d, t: seen.append((d, t)))
    assert [int(r[0]) for r in out] == list(range(12))
    for k, r in enumerate(out):
        assert np.array_equal(r[1], np.arange(k + 1.0) ** 2)
    # progress counts every chunk once, monotonically, up to the total
    assert [d for d, _ in seen] == list(range(1, 13)) and {t for _, t in seen} == {12}


def sleep_chunk(k, seconds):
    time.sleep(seconds)
    return (np.asarray(k),)


def test_a_stop_request_ends_the_wait_for_chunks():
    """The CLI's SIGTERM handler raises ``Terminated`` and also asks the batch loop to stop:
    the exception is lost when the signal lands in a hook Python runs with exceptions
    ignored (a fork's at-fork handlers as the pool starts). Here the request alone, from
    another thread, ends a run of 5 s chunks within the poll interval (plus the workers'
    termination), and the queued chunks never run."""
    chunks = [(k, 5.0) for k in range(6)]
    timer = threading.Timer(0.5, request_stop)
    t0 = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt, match="stop requested"), process_pool(2) as ex:
            timer.start()
            run_chunks(sleep_chunk, chunks, executor=ex)
        assert stop_requested()
    finally:
        timer.cancel()
        request_stop(False)
    assert time.monotonic() - t0 < 0.5 + STOP_POLL_S + 2.0
    assert not stop_requested()
    assert len(run_chunks(square_chunk, [(0, 1.0)])) == 1  # cleared: the next run runs


def test_a_dead_local_worker_costs_a_retry(tmp_path):
    marker = str(tmp_path / "died")
    with process_pool(2) as ex:
        out = run_chunks(die_once, [(marker, k) for k in range(6)], executor=ex)
        assert ex.rebuilds >= 1  # the broken pool was replaced
    assert os.path.exists(marker)
    assert [int(r[0]) for r in out] == list(range(6))
    # without retries the death is the run's error
    os.remove(marker)
    with process_pool(2) as ex, pytest.raises(BrokenProcessPool):
        run_chunks(die_once, [(marker, k) for k in range(4)], executor=ex, retries=0)


def test_the_store_skips_finished_chunks(tmp_path):
    calls = []

    def counted(k, x):
        calls.append(k)
        return square_chunk(k, x)

    chunks = [(k, np.full(3, float(k))) for k in range(5)]
    store = ChunkStore(tmp_path / "chunks")
    def ctrl_c_after_two(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # interrupted after two chunks
        run_chunks(counted, chunks, store=store, progress=ctrl_c_after_two)
    assert calls == [0, 1] and len(list(store.directory.glob("*.npz"))) == 2
    calls.clear()
    out = run_chunks(counted, chunks, store=ChunkStore(tmp_path / "chunks"))
    assert calls == [2, 3, 4]  # the two written chunks were read back, not recomputed
    for k, r in enumerate(out):
        assert int(r[0]) == k and np.array_equal(r[1], np.full(3, float(k)) ** 2)
    # a changed task definition is a different chunk
    assert ChunkStore.key(counted, (0, np.zeros(3))) != ChunkStore.key(counted, (0, np.ones(3)))


def test_fingerprint_ignores_caches_not_values():
    a = load_arm(ARMS / "fig3c.toml")  # a fresh arm: nothing cached yet
    before = fingerprint(a)
    _ = a.tapered  # a cached_property fills the instance dict
    assert fingerprint(a) == before
    assert fingerprint(load_arm(ARMS / "fig3b.toml")) != before


def test_resumed_cloud_is_bit_identical(tmp_path, arms):
    arm = arms["fig3c"]
    ref = reach_cloud(arm, 3000, chunk=1000)
    store = ChunkStore(tmp_path)
    first = reach_cloud(arm, 3000, chunk=1000, store=store)
    again = reach_cloud(arm, 3000, chunk=1000, store=store)
    assert store.hits == 3
    for c in (first, again):
        assert np.array_equal(c.tip, ref.tip) and np.array_equal(c.zeta_hat, ref.zeta_hat)
        assert c.rejected == ref.rejected and c.count == ref.count


def test_scheduler_strings():
    assert parse_scheduler("local:2") == "local:2"
    assert parse_scheduler("tcp://10.0.0.1:8786") == "tcp://10.0.0.1:8786"
    for bad in ("local:0", "local:x", "", "a b"):
        with pytest.raises(ValueError):
            parse_scheduler(bad)
    with open_executor(None, 1) as ex:
        assert ex is None  # one worker, no scheduler: this process


def _twin_without_dask(argv, tmp_path):
    """``twin ARGV`` in a Python where ``import distributed`` fails (the [cluster] extra
    absent); prints whether twin imported it."""
    code = ("import sys; sys.modules['distributed'] = None\n"
            "from twin.cli import main\n"
            f"rc = main({argv!r})\n"
            "print('IMPORTED' if sys.modules.get('distributed') else 'ABSENT')\n"
            "sys.exit(rc)\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path)


def test_twin_runs_without_dask(tmp_path):
    arm = str(ARMS / "fig2b.toml")
    ok = _twin_without_dask(["reach", arm, "--samples", "64", "--no-plot", "--quiet"],
                            tmp_path)
    assert ok.returncode == 0 and ok.stdout.strip().endswith("ABSENT"), ok.stderr
    bad = _twin_without_dask(["reach", arm, "--samples", "64", "--scheduler", "local:2"],
                             tmp_path)
    assert bad.returncode == 2
    err = bad.stderr.strip().splitlines()
    assert len(err) == 1 and 'pip install -e ".[cluster]"' in err[0]
