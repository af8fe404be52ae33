"""Installing twin where there is no compiler (issue 23), the way a user would: the sdist and
the wheel built by ``python -m build``, installed into a fresh virtual environment whose PATH
has no C compiler (``CC=/bin/false``, no ``cc`` on the PATH), then the README's main job.

* the sdist installs there (its kernels fail to compile, the build says so) and runs on the
  numpy kernels (``twin --version``: ``kernels: numpy``, one warning line per command);
* the abi3 wheel (``cp311-abi3``) installs over it with the native kernels.

Slow (a build and an environment: about a minute), so it runs only when ``TWIN_TEST_INSTALL=1``
(.ci/run sets it) and needs ``build`` (the test extra) and a package index for the
dependencies.
"""

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAIN_JOB = ["validate", "models/scenarios/default.toml", "--under-loads", "--no-record"]

pytestmark = pytest.mark.skipif(os.environ.get("TWIN_TEST_INSTALL") != "1",
                                reason="the install test runs with TWIN_TEST_INSTALL=1")


def _no_compiler_env(env_dir: Path) -> dict:
    """The fresh environment's bin directory and a tool directory with no compiler in it."""
    tools = env_dir / "tools"
    tools.mkdir()
    for name in ("sh", "uname", "env"):  # what pip and setuptools shell out to besides cc
        found = shutil.which(name)
        if found:
            (tools / name).symlink_to(found)
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "TWIN_KERNELS", "VIRTUAL_ENV", "CC", "CXX", "LDSHARED")}
    env.update(PATH=f"{env_dir / 'bin'}{os.pathsep}{tools}", CC="/bin/false",
               CXX="/bin/false", LDSHARED="/bin/false", VIRTUAL_ENV=str(env_dir))
    return env


def _run(cmd, env, cwd):
    return subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=600)


def test_sdist_without_a_compiler_then_the_wheel(tmp_path):
    dist = tmp_path / "dist"
    built = subprocess.run([sys.executable, "-m", "build", "--outdir", str(dist), str(ROOT)],
                           capture_output=True, text=True, timeout=600)
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    sdist = next(dist.glob("twin-*.tar.gz"))
    wheel = next(dist.glob("twin-*.whl"))
    assert "-cp311-abi3-" in wheel.name  # one wheel for every CPython >= 3.11 on the platform

    env_dir = tmp_path / "env"
    venv.create(env_dir, with_pip=True)
    env = _no_compiler_env(env_dir)
    assert shutil.which("cc", path=env["PATH"]) is None
    assert shutil.which("gcc", path=env["PATH"]) is None
    py = str(env_dir / "bin" / "python")

    # the sdist: no compiler, so the numpy kernels, and the build says why
    inst = _run([py, "-m", "pip", "install", "-v", str(sdist)], env, tmp_path)
    assert inst.returncode == 0, inst.stdout[-3000:] + inst.stderr[-3000:]
    assert "twin: the compiled kernels were not built" in inst.stdout + inst.stderr
    twin = str(env_dir / "bin" / "twin")
    ver = _run([twin, "--version"], env, ROOT)
    assert ver.returncode == 0 and ver.stdout.splitlines()[-1] == "kernels: numpy", ver
    assert ver.stderr.count("\n") == 1 and "numpy kernels" in ver.stderr
    job = _run([twin, *MAIN_JOB], env, ROOT)
    assert job.returncode == 0 and "goal MET under load" in job.stdout, job.stderr[-2000:]

    # the wheel over it: the native kernels, no compiler needed
    inst = _run([py, "-m", "pip", "install", "--force-reinstall", "--no-deps", str(wheel)], env,
                tmp_path)
    assert inst.returncode == 0, inst.stderr[-3000:]
    ver = _run([twin, "--version"], env, ROOT)
    assert ver.returncode == 0 and ver.stderr == ""
    assert ver.stdout.splitlines()[-1] in ("kernels: native", "kernels: native (avx2)")
    job = _run([twin, *MAIN_JOB], env, ROOT)
    assert job.returncode == 0 and "goal MET under load" in job.stdout, job.stderr[-2000:]
