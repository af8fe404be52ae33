"""One execution layer for batch work: deterministic chunks on any executor, retried, resumable.

Every batch job of twin (reach clouds, compare-arms, design sweeps, Monte Carlo validation) is a
list of *chunks*, each the arguments of one pure, module-level function. :func:`run_chunks`
evaluates them

- in this process (``executor=None``), on a local process pool (:func:`process_pool`, the
  default for several workers) or on a Dask cluster (:func:`open_executor` with a scheduler
  address or ``local:N``), and returns the results **in chunk order** whatever ran them, so a
  result never depends on the executor or the number of workers;
- retrying a chunk whose worker died (``BrokenProcessPool`` from a local pool, which is rebuilt;
  Dask's ``KilledWorker`` once its own rescheduling gives up) up to ``retries`` times;
- reporting ``progress(done, total)`` as chunks complete (``sizes`` weights them, e.g. samples);
- skipping chunks already written to a :class:`ChunkStore` directory (resume): a chunk's file is
  named by a hash of the function and its arguments (:func:`fingerprint`), so a restarted run
  recomputes only what is missing, and a changed task never reads a stale chunk.

A chunk function returns a tuple of numpy arrays (scalars allowed): what a ``.npz`` holds.
Ctrl-C (``KeyboardInterrupt``) cancels the queued chunks; the executor's context manager
terminates the workers. A stop asked for by :func:`request_stop` (the CLI's SIGTERM handler)
ends the wait for chunks with a ``KeyboardInterrupt`` too: the exception the handler raises is
lost when the signal lands inside a hook Python runs with exceptions ignored (a fork's
at-fork handlers, as a local pool starts its workers, or a ``__del__``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from twin import interrupt
from twin.batch.blas import blas_threads, set_blas_threads, single_blas_thread
from twin.errors import BatchError, TwinError, UsageError
from twin.interrupt import request_stop, stop_requested

Progress = Callable[[int, int], None]  # (done, total), weighted by the chunk sizes

#: Worker deaths survived per chunk before the run fails.
DEFAULT_RETRIES = 3
#: The environment of the workers of a ``local:N`` cluster: no kernel threads on top of the
#: worker processes, and glibc's malloc told to keep freed blocks as :func:`tune_worker` does
#: (Dask's own default trims at 64 kB; paired runs: ~20% faster on two-ring clouds).
WORKER_ENV = {"TWIN_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MALLOC_TRIM_THRESHOLD_": str(1 << 31), "MALLOC_MMAP_THRESHOLD_": str(1 << 30)}
#: The one line that says how to get Dask.
CLUSTER_HINT = 'pip install -e ".[cluster]"'
#: How often :func:`run_chunks` looks for a stop request while it waits for chunks (s).
STOP_POLL_S = 0.2

# ---------------------------------------------------------------------------------------------
# local process pools


def tune_worker() -> None:
    """Initializer for worker processes that share the cores (no dependency, Linux/glibc; a
    no-op elsewhere): one BLAS thread per process (OpenBLAS via ctypes), and glibc's malloc
    keeps large freed blocks instead of returning them to the OS, so the multi-megabyte
    temporaries of each chunk do not page-fault afresh (measured: a spawned worker spent ~40%
    of its time in the kernel without this). Workers ignore SIGINT (Ctrl-C reaches the whole
    process group; the parent decides and terminates them) and die with their parent
    (``PR_SET_PDEATHSIG``), so a killed run leaves no idle workers behind."""
    import ctypes
    import signal

    os.environ["TWIN_THREADS"] = "1"  # the pool shares the cores: no kernel threads on top
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # and an OpenBLAS loaded later starts on one
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the CLI's handler a fork inherits

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 1 << 30)  # M_MMAP_THRESHOLD: serve blocks < 1 GiB from the heap
        libc.mallopt(-1, 1 << 31)  # M_TRIM_THRESHOLD: keep up to 2 GiB of free heap
        libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG: SIGTERM when the parent dies
    except (OSError, AttributeError):
        pass
    set_blas_threads(1)


class LocalPool(Executor):
    """A ``ProcessPoolExecutor`` of ``workers`` processes (initialised by :func:`tune_worker`)
    that rebuilds itself when a worker died: the chunks of the broken pool fail with
    ``BrokenProcessPool`` and :func:`run_chunks` resubmits them to the new one."""

    def __init__(self, workers: int):
        self.workers = int(workers)
        self._pool = self._new()
        self.rebuilds = 0

    def _new(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.workers, initializer=tune_worker)

    def submit(self, fn, /, *args, **kwargs) -> Future:
        try:
            return self._pool.submit(fn, *args, **kwargs)
        except BrokenProcessPool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new()
            self.rebuilds += 1
            return self._pool.submit(fn, *args, **kwargs)

    def pids(self) -> list[int]:
        """The current worker processes (for tests that kill one)."""
        return [p.pid for p in getattr(self._pool, "_processes", {}).values()]

    def terminate(self) -> None:
        """Cancel the queued chunks and terminate the workers at once, then wait for the
        pool's manager thread to wind down: it closes the pool's wake-up pipe, which
        ``concurrent.futures``' exit hook writes to otherwise, racing the close (CPython
        3.11: ``OSError: Bad file descriptor`` printed at exit; fixed upstream by gh-125451)."""
        procs = list((getattr(self._pool, "_processes", None) or {}).values())
        manager = getattr(self._pool, "_executor_manager_thread", None)
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(timeout=2.0)
        if manager is not None:
            manager.join(timeout=2.0)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)


@contextmanager
def process_pool(workers: int):
    """A :class:`LocalPool` of ``workers`` processes as a context manager.

    On an exception, Ctrl-C or SIGTERM (a ``KeyboardInterrupt`` in the CLI) the queued chunks
    are cancelled and the workers terminated at once: ``ProcessPoolExecutor.shutdown`` alone
    would wait for every queued chunk (minutes for a loaded cloud)."""
    ex = LocalPool(workers)
    try:
        yield ex
    except BaseException:
        ex.terminate()
        raise
    else:
        ex.shutdown(wait=True)


# ---------------------------------------------------------------------------------------------
# Dask


def import_distributed():
    """``dask.distributed``, or a one-line :class:`UsageError` saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise UsageError(f"--scheduler needs dask.distributed, which is not installed: "
                         f"{CLUSTER_HINT}") from None
    return distributed


def parse_scheduler(text: str) -> str:
    """``local:N`` (N >= 1) or a scheduler address (``tcp://host:port``, ``host:port``, a
    ``scheduler.json`` file); raises ``ValueError`` naming the expected forms."""
    text = text.strip()
    if text.startswith("local:"):
        n = text.removeprefix("local:")
        if not (n.isdigit() and int(n) >= 1):
            raise ValueError(f"got {text!r}, expected local:N with N >= 1 workers")
        return f"local:{int(n)}"
    if not text or any(c.isspace() for c in text):
        raise ValueError(f"got {text!r}, expected a scheduler address (tcp://HOST:PORT) or "
                         "local:N")
    return text


def _kill_children() -> None:
    """SIGKILL every process this one started with :mod:`multiprocessing` (a starting
    cluster's workers), after forbidding new ones: the cluster's start goes on in its threads
    and would spawn more (a process marked daemonic may not start children; the attempt
    fails inside Dask, whose logs and thread errors are silenced: the run is being ended)."""
    import logging
    import multiprocessing
    import signal
    import time

    logging.disable(logging.CRITICAL)
    threading.excepthook = lambda args: None
    multiprocessing.current_process()._config["daemon"] = True
    for _ in range(3):  # again, for a child whose spawn was under way
        for child in multiprocessing.active_children():
            with contextlib.suppress(OSError, ValueError):
                os.kill(child.pid, signal.SIGKILL)
        for child in multiprocessing.active_children():
            child.join(0.5)
        time.sleep(0.02)


def _local_cluster(distributed, n: int):
    import logging

    cluster = distributed.LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
        # the scheduler serves HTTP (health, metrics) even without a dashboard, on :8787 by
        # default ("Port 8787 is already in use" when taken): a private port, no dashboard
        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR, env=WORKER_ENV)
    try:
        client = distributed.Client(cluster)
        pids = list(client.run(os.getpid).values())
    except BaseException:
        cluster.close(timeout=2)
        raise
    return client, cluster, pids


_WRAPPER: list[str] = []


def _sigint_ignoring_python() -> str | None:
    """A tiny ``/bin/sh`` script that execs this Python with SIGINT ignored: what a
    ``local:N`` cluster's workers are spawned with (``multiprocessing``'s spawn executable).
    A Ctrl-C reaches the whole process group, and this process decides: it closes the cluster.
    An ignored signal is kept across ``exec`` and CPython leaves it ignored, so a worker
    ignores Ctrl-C from its first instruction (before Dask's imports, where it printed a
    ``KeyboardInterrupt`` traceback), while this process keeps its own handler. None where
    no script can be made (not POSIX, no writable temporary directory)."""
    import atexit
    import shlex
    import sys
    import tempfile

    if _WRAPPER:
        return _WRAPPER[0]
    if os.name != "posix" or not os.path.exists("/bin/sh"):
        return None
    try:
        fd, path = tempfile.mkstemp(prefix="twin-worker-", suffix=".sh")
        with os.fdopen(fd, "w") as f:
            f.write(f"#!/bin/sh\ntrap '' INT\nexec {shlex.quote(sys.executable)} \"$@\"\n")
        os.chmod(path, 0o700)
    except OSError:
        return None
    atexit.register(lambda: os.path.exists(path) and os.unlink(path))
    _WRAPPER.append(path)
    return path


def _start_local(distributed, n: int):
    """``(client, cluster, worker pids)`` of a new ``local:N`` cluster, interruptible.

    Starting takes seconds (6 s for two workers on a busy 2-core machine). It runs in a helper
    thread while this (the main) thread waits, so that a Ctrl-C or SIGTERM raises here and not
    inside Dask's start-up: there the interrupt used to be ignored (SIGINT was ignored for the
    whole start, so that the workers inherited it) or raised inside Dask, which printed its
    tracebacks (``AssertionError: Status.init``) and held the exit for 10 s (issue 25). The
    workers ignore Ctrl-C by :func:`_sigint_ignoring_python` instead. On either signal the
    workers started so far are killed and `twin.interrupt.on_startup_signal` (the CLI: its one line,
    exit 130 or 143 at once) or the ``KeyboardInterrupt`` ends the run; nothing of the run is
    lost, since no chunk has run on the cluster yet (chunks computed before are in their
    store)."""
    import multiprocessing.spawn
    import signal
    import threading

    wrapper = _sigint_ignoring_python()
    if wrapper is not None:
        multiprocessing.spawn.set_executable(wrapper)
    if threading.current_thread() is not threading.main_thread():
        return _local_cluster(distributed, n)
    box: dict = {}

    def start():
        try:
            box["value"] = _local_cluster(distributed, n)
        except BaseException as e:  # handed to the main thread
            box["error"] = e

    try:
        helper = threading.Thread(target=start, name="twin-local-cluster", daemon=True)
        helper.start()
        while helper.is_alive():
            helper.join(0.05)  # a signal's handler raises here, in this thread
    except BaseException as e:
        _kill_children()
        hook = interrupt.on_startup_signal
        if hook is not None and isinstance(e, KeyboardInterrupt):
            hook(signal.SIGTERM if type(e).__name__ == "Terminated"
                              else signal.SIGINT)
        raise
    if "error" in box:
        raise box["error"]
    return box["value"]


def _client(distributed, scheduler: str):
    """``(client, cluster or None, pids of workers started here)`` for a parsed scheduler."""
    if scheduler.startswith("local:"):
        return _start_local(distributed, int(scheduler.removeprefix("local:")))
    kw = {"scheduler_file": scheduler} if scheduler.endswith(".json") else {"address": scheduler}
    try:
        return distributed.Client(timeout="10s", **kw), None, []
    except (OSError, TimeoutError, ValueError) as e:
        raise UsageError(f"--scheduler {scheduler}: cannot connect ({e})") from None


@contextmanager
def open_executor(scheduler: str | None = None, workers: int = 1):
    """The executor of a batch run, as a context manager: ``None`` (this process) for one
    worker and no scheduler; a :func:`process_pool` of ``workers``; or, with ``scheduler``
    (an address or ``local:N``), a Dask ``Client.get_executor()`` (a ``local:N`` cluster is
    started here and closed on leaving, also on Ctrl-C). Dask is imported only then."""
    if scheduler is None:
        if workers <= 1:
            yield None
            return
        with process_pool(workers) as ex:
            yield ex
        return
    distributed = import_distributed()
    # a cluster started here is ours to stop: on Ctrl-C its workers are killed at once (a
    # graceful close would wait for the running chunks)
    client, cluster, pids = _client(distributed, parse_scheduler(scheduler))
    try:
        yield client.get_executor()
    except BaseException:
        import signal

        for pid in pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        if cluster is not None:
            # the nannies would restart the killed workers, and the close of futures that
            # can no longer finish logs tornado's and the scheduler's errors: no new
            # workers, no logs, the workers dead (the run ends with the exception)
            _kill_children()
        raise
    finally:
        with contextlib.suppress(Exception):
            client.close(timeout=1)
            if cluster is not None:
                cluster.close(timeout=1)


# ---------------------------------------------------------------------------------------------
# resume: chunks on disk


def fingerprint(obj, h=None) -> str:
    """A stable hash of a task definition: arrays by dtype, shape and bytes, dataclasses by
    their fields (not their caches), containers element by element, other values by
    ``repr`` (exact for floats)."""
    top = h is None
    h = h or hashlib.sha256()
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        h.update(f"nd{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        h.update(type(obj).__qualname__.encode())
        for f in dataclasses.fields(obj):
            h.update(f.name.encode())
            fingerprint(getattr(obj, f.name), h)
    elif isinstance(obj, list | tuple):
        h.update(f"{type(obj).__name__}{len(obj)}(".encode())
        for x in obj:
            fingerprint(x, h)
        h.update(b")")
    elif isinstance(obj, dict):
        h.update(f"dict{len(obj)}(".encode())
        for k in sorted(obj, key=repr):
            fingerprint(k, h)
            fingerprint(obj[k], h)
        h.update(b")")
    else:
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
    return h.hexdigest() if top else ""


class ChunkStore:
    """A directory of finished chunks, one ``<hash>.npz`` each (written atomically: a killed
    run leaves no half chunk). ``hits`` counts chunks read back instead of computed."""

    def __init__(self, directory: str | Path):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.hits = 0

    @staticmethod
    def key(fn, args: tuple) -> str:
        return fingerprint((f"{fn.__module__}.{fn.__qualname__}", args))[:32]

    def path(self, key: str) -> Path:
        return self.directory / f"{key}.npz"

    def load(self, key: str) -> tuple | None:
        p = self.path(key)
        if not p.is_file():
            return None
        try:
            with np.load(p, allow_pickle=False) as f:
                out = tuple(f[f"r{i}"] for i in range(int(f["n"])))
        except (OSError, ValueError, KeyError):
            return None  # unreadable: compute it again
        self.hits += 1
        return out

    def save(self, key: str, result: tuple) -> None:
        tmp = self.directory / f".{key}.{os.getpid()}.tmp.npz"
        np.savez(tmp, n=len(result), **{f"r{i}": np.asarray(r) for i, r in enumerate(result)})
        os.replace(tmp, self.path(key))


# ---------------------------------------------------------------------------------------------
# running chunks


class ChunkError(BatchError, RuntimeError):
    """A chunk's deliberate error (a :class:`~twin.errors.TwinError`) that cannot cross a
    process boundary (it does not survive pickling), re-raised with its type and message: still
    a one-line error for the user."""


class ChunkCrash(RuntimeError):
    """A chunk's other exception (a bug) that cannot cross a process boundary, re-raised with
    its type and message; not a :class:`~twin.errors.TwinError`, so a bug stays a bug."""


def _portable(fn: Callable, *args):
    """``fn(*args)`` in a worker; an exception that would not unpickle in the parent (which a
    process pool then reports as a dead worker) is raised as :class:`ChunkError` (a deliberate
    error) or :class:`ChunkCrash` (a bug) instead."""
    import pickle

    try:
        with single_blas_thread():
            return fn(*args)
    except Exception as e:
        try:
            pickle.loads(pickle.dumps(e))
        except Exception:
            message = f"{type(e).__module__}.{type(e).__name__}: {e}"
            deliberate = isinstance(e, TwinError)
        else:
            raise
    # raised outside the handler, so without a __context__ (which a pickler such as tblib's,
    # installed by dask.distributed, would carry along)
    raise (ChunkError if deliberate else ChunkCrash)(message)


def _retriable(exc: BaseException) -> bool:
    """A worker died under the chunk (not the chunk's own error)."""
    return isinstance(exc, BrokenProcessPool) or type(exc).__name__ == "KilledWorker"


def run_chunks(fn: Callable, chunks: Sequence[tuple], *, executor: Executor | None = None,
               progress: Progress | None = None, sizes: Sequence[int] | None = None,
               store: ChunkStore | None = None, retries: int = DEFAULT_RETRIES) -> list:
    """``[fn(*args) for args in chunks]``, in chunk order, on ``executor`` (module docstring).

    ``sizes`` weights each chunk in ``progress(done, total)`` (default 1 each); ``store``
    reads finished chunks back and writes new ones; ``retries`` worker deaths are survived per
    chunk. The chunk's own exceptions propagate (the queued chunks are cancelled)."""
    sizes = list(sizes) if sizes is not None else [1] * len(chunks)
    total, done = int(sum(sizes)), 0
    results: list = [None] * len(chunks)
    keys = [store.key(fn, args) for args in chunks] if store is not None else None
    todo = []
    for i in range(len(chunks)):
        hit = store.load(keys[i]) if store is not None else None
        if hit is None:
            todo.append(i)
        else:
            results[i] = hit
            done += sizes[i]
    if progress is not None and done:
        progress(done, total)

    def finish(i, r):
        nonlocal done
        if store is not None:
            store.save(keys[i], r)
        results[i] = r
        done += sizes[i]
        if progress is not None:
            progress(done, total)

    if executor is None:
        for i in todo:
            with single_blas_thread():  # the bits of a worker's (single_blas_thread)
                r = fn(*chunks[i])
            finish(i, r)
        return results
    pending = {executor.submit(_portable, fn, *chunks[i]): i for i in todo}
    tries = dict.fromkeys(todo, 0)
    try:
        while pending:
            finished, _ = wait(pending, timeout=STOP_POLL_S, return_when=FIRST_COMPLETED)
            if stop_requested():
                raise KeyboardInterrupt("stop requested")
            for fut in sorted(finished, key=pending.get):
                i = pending.pop(fut)
                exc = fut.exception()
                if exc is None:
                    finish(i, fut.result())
                elif _retriable(exc) and tries[i] < retries:
                    tries[i] += 1
                    pending[executor.submit(_portable, fn, *chunks[i])] = i
                else:
                    raise exc
    except BaseException:
        # a Dask executor's cancel is a round trip to the scheduler per chunk (seconds for a
        # cloud's hundreds): closing the client (open_executor) cancels them all at once
        if not type(executor).__module__.startswith("distributed"):
            for fut in pending:
                fut.cancel()
        raise
    return results


__all__ = ["CLUSTER_HINT", "ChunkCrash", "ChunkError", "ChunkStore", "DEFAULT_RETRIES",
           "LocalPool", "STOP_POLL_S", "blas_threads", "fingerprint", "import_distributed",
           "open_executor", "parse_scheduler", "process_pool", "request_stop", "run_chunks",
           "set_blas_threads", "single_blas_thread", "stop_requested", "tune_worker"]
