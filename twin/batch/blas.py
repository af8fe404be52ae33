"""OpenBLAS thread counts, read and set through ctypes (no dependency): every batch chunk runs
on one BLAS thread (:func:`single_blas_thread`), so its result has the same bits wherever and
however many threads ran it (docs/sweeps.md "Same bits everywhere")."""

from __future__ import annotations

from contextlib import contextmanager

#: The OpenBLAS functions found so far, by (name, which of numpy and SciPy's linalg were
#: imported): the scan reads /proc/self/maps (~70 kB; 3-30 ms), and a batch asks three times
#: per chunk (issue 27: 1-3 s of a 34-chunk reach cloud). The libraries are loaded by
#: numpy's and scipy.linalg's imports, so a new import is a new key and a new scan.
_FOUND: dict[tuple, list] = {}


def _openblas_calls(name: str) -> list:
    """The ``{name}`` functions of every OpenBLAS this process has loaded (numpy's and
    scipy's may be two libraries; found in ``/proc/self/maps``, no dependency), under any of
    its symbol spellings (``scipy_openblas_..64_``, ``openblas_...``)."""
    import sys

    key = (name, "numpy" in sys.modules, "scipy.linalg" in sys.modules)
    calls = _FOUND.get(key)
    if calls is None:
        calls = _FOUND[key] = _scan(name)
    return calls


def _scan(name: str) -> list:
    import ctypes

    try:
        with open("/proc/self/maps") as f:
            # the path is the sixth field (it may hold spaces); the line test is ~10x faster
            # than a regular expression over the whole text
            libs = sorted({parts[5].strip() for line in f if "openblas" in line
                           and len(parts := line.split(maxsplit=5)) == 6
                           and ".so" in parts[5]})
    except OSError:
        return []
    calls = []
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas_", "openblas_"):
            fn = getattr(lib, f"{prefix}{name}64_", None) or getattr(lib, f"{prefix}{name}",
                                                                         None)
            if fn is not None:
                calls.append(fn)
                break
    return calls


def blas_threads() -> int | None:
    """The largest thread count of the loaded OpenBLAS libraries (None where there is none)."""
    calls = _openblas_calls("get_num_threads")
    return max(int(fn()) for fn in calls) if calls else None


def set_blas_threads(n: int) -> None:
    """Set every loaded OpenBLAS to ``n`` threads (a no-op without OpenBLAS)."""
    for fn in _openblas_calls("set_num_threads"):
        fn(int(n))


@contextmanager
def single_blas_thread():
    """Run the body with OpenBLAS on one thread, then restore its count.

    Why: SciPy's SLSQP (the planner's :func:`twin.control.solver.solve` and the loaded
    re-plan :func:`twin.control.loaded.solve_loaded`) solves its subproblems with SciPy's own
    OpenBLAS (not numpy's), whose threaded products split their sums between threads; the last
    bits then depend on the thread count, and the iterations amplify them (issue 25: at
    gravity number 16 a goal error of 0.551 against 0.436, at 32 goals flipping between
    feasible and "no equilibrium", between ``--workers 1`` and 2). Pinning numpy's OpenBLAS
    alone changes nothing, so SciPy's is loaded here before it is pinned. Every chunk runs
    inside this context (:func:`run_chunks`), in this process, a pool worker or a Dask worker
    alike, so a result has the same bits wherever and on however many threads it ran."""
    import os
    import sys

    if "scipy.linalg" not in sys.modules and os.environ.get("OPENBLAS_NUM_THREADS") != "1":
        # SciPy's OpenBLAS is loaded now, so that it is pinned too; where the environment
        # says one thread (the pool's and Dask's workers) a later load takes it from there,
        # and a worker is spared the import (1.5 s on a busy machine) in chunks without SciPy
        import scipy.linalg  # noqa: F401

    with blas_threads_for(1):
        yield


@contextmanager
def blas_threads_for(n: int):
    """Run the body with every loaded OpenBLAS on ``n`` threads, then restore their count (a
    no-op without OpenBLAS, or where the count is ``n`` already)."""
    before = blas_threads()
    if before is None or before == n:
        yield
        return
    set_blas_threads(n)
    try:
        yield
    finally:
        set_blas_threads(before)


__all__ = ["blas_threads", "blas_threads_for", "set_blas_threads", "single_blas_thread"]
