"""A sweep has the same bits whatever runs it: ``--workers 1`` (in this process, with a threaded
BLAS), ``--workers 2`` (a pool of single-threaded workers), ``--scheduler local:2`` (Dask) and
a resumed run (issue 25, finding 1). The design is the loaded planning of docs/sweeps.md's
gravity sweep at high gravity numbers, where SLSQP's iterations amplify any difference in
the last bit of SciPy's BLAS into a different goal error (measured: 0.5654344967463489
against ...490 at G = 16 between OPENBLAS_NUM_THREADS=1 and 2, before the fix)."""

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _design(tmp_path) -> Path:
    p = tmp_path / "design.toml"
    p.write_text(f'name = "heavy"\narm = "{ROOT}/models/arms/fig2b.toml"\n'
                 '[[parameters]]\nname = "gravity_number"\nvalues = [16.0, 32.0]\n'
                 f'[[goals]]\nscenario = "{ROOT}/models/designs/fig2b_goals/goal1.toml"\n'
                 'under_loads = true\nstarts = 2\n')
    return p


def _sweep(tmp_path, name, *extra):
    """``twin sweep`` in a subprocess whose BLAS has two threads (what a 2-core machine's main
    process has; the pool's workers have one); its table and every chunk's bits."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "2"}
    env.pop("TWIN_THREADS", None)
    out = tmp_path / f"{name}.csv"
    p = subprocess.run([sys.executable, "-m", "twin", "sweep", str(_design(tmp_path)), "--out",
                        str(out), "--no-plot", "--quiet", *extra], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    chunks = tmp_path / f"{name}_chunks"
    bits = {}
    for f in sorted(chunks.glob("*.npz")):
        with np.load(f) as z:
            bits[f.name] = b"".join(z[k].tobytes() for k in sorted(z.files))
    return out.read_bytes(), bits


def test_a_sweep_has_the_same_bits_on_any_executor_and_when_resumed(tmp_path):
    one = _sweep(tmp_path, "one")
    assert len(one[1]) == 2
    assert _sweep(tmp_path, "two", "--workers", "2") == one
    # resumed: design 1's chunk is gone (the run was killed after design 0), it is recomputed
    # in this process while design 0 is read back
    shutil.copytree(tmp_path / "one_chunks", tmp_path / "resumed_chunks")
    (tmp_path / "resumed_chunks" / sorted(one[1])[1]).unlink()
    assert _sweep(tmp_path, "resumed") == one
    if importlib.util.find_spec("distributed") is None:  # not imported here: its tblib
        pytest.skip("no dask.distributed")  # pickling would change other tests' exceptions
    assert _sweep(tmp_path, "dask", "--scheduler", "local:2") == one


def test_chunks_run_on_one_blas_thread_and_the_count_is_restored():
    from twin.batch.run import blas_threads, run_chunks, set_blas_threads

    if blas_threads() is None:
        pytest.skip("no OpenBLAS loaded")
    before = blas_threads()
    set_blas_threads(2)
    try:
        assert run_chunks(_threads, [()]) == [(1,)]
        assert blas_threads() == 2
    finally:
        set_blas_threads(before)


def _threads():
    from twin.batch.run import blas_threads

    return (blas_threads(),)


def test_the_openblas_scan_finds_every_loaded_library_once_per_import_state():
    # the libraries are those a regular expression finds in /proc/self/maps (the scan before
    # issue 27), numpy's and SciPy's; the cached answer is the scan's, and a scan is made
    # again only when the imports that load OpenBLAS changed
    import re
    import sys
    from pathlib import Path

    import scipy.linalg  # noqa: F401  (its OpenBLAS is loaded)

    from twin.batch import blas

    maps = Path("/proc/self/maps")
    if not maps.exists():
        pytest.skip("no /proc/self/maps")
    libs = sorted(set(re.findall(r"\S*openblas\S*\.so\S*", maps.read_text())))
    if not libs:
        pytest.skip("no OpenBLAS loaded")
    found = blas._scan("get_num_threads")
    assert len(found) == len(libs) >= 1  # one function per library, numpy's and SciPy's
    blas._FOUND.clear()
    first = blas._openblas_calls("get_num_threads")
    assert blas._openblas_calls("get_num_threads") is first  # cached
    key = ("get_num_threads", "numpy" in sys.modules, "scipy.linalg" in sys.modules)
    assert list(blas._FOUND) == [key]
    assert [fn() for fn in first] == [fn() for fn in found]


def _blas_probe(env_threads: str | None) -> tuple[int, int | None]:
    """``(exit code, OpenBLAS threads after the command)`` of ``twin forward`` in a fresh
    interpreter, with ``OPENBLAS_NUM_THREADS`` unset or set to ``env_threads``."""
    import json

    arm = ROOT / "models" / "arms" / "fig2b.toml"
    probe = ("import contextlib, io, json, twin.cli\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             f"    code = twin.cli.main(['forward', {str(arm)!r}, '--gamma=-1,-0.5,-2',"
             " '--json'])\n"
             "from twin.batch.blas import blas_threads\n"
             "print(json.dumps([code, blas_threads()]))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if env_threads is not None:
        env["OPENBLAS_NUM_THREADS"] = env_threads
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    code, threads = json.loads(out.stdout.strip().splitlines()[-1])
    return code, threads


def test_every_command_runs_on_one_blas_thread_unless_the_user_says_otherwise():
    # a command's numbers must not depend on the machine's cores (SciPy's threaded products
    # split their sums by the thread count): the CLI sets one thread before numpy loads
    code, threads = _blas_probe(None)
    if threads is None:
        pytest.skip("no OpenBLAS loaded")
    assert (code, threads) == (0, 1)
    if (os.cpu_count() or 1) >= 2:
        assert _blas_probe("2") == (0, 2)  # the user's own setting is kept


def test_a_command_called_in_process_runs_on_one_blas_thread_and_restores_the_count(
        monkeypatch):
    import twin.spec.arm as spec_arm
    from twin import cli
    from twin.batch.blas import blas_threads, set_blas_threads

    if blas_threads() is None:
        pytest.skip("no OpenBLAS loaded")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    seen = []
    real = spec_arm.load_arm

    def load_and_look(path):
        seen.append(blas_threads())
        return real(path)

    monkeypatch.setattr(spec_arm, "load_arm", load_and_look)
    before = blas_threads()
    set_blas_threads(2)
    try:
        arm = str(ROOT / "models" / "arms" / "fig2b.toml")
        assert cli.main(["forward", arm, "--gamma=-1,-0.5,-2", "--json"]) == 0
        assert seen == [1] and blas_threads() == 2
    finally:
        set_blas_threads(before)
