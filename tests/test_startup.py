"""Start-up of the ``twin`` program: what ``twin --help`` / ``twin --version`` import.

Every command pays its start-up before it does anything, so the parser (``twin.cli`` and every
``twin/commands`` module's ``register``) imports only what building it needs: the commands'
own option code and two constant modules (twin.spec.defaults, twin.record.layout); the
packages' exports are imported on first use (twin._lazy). numpy (~0.1 s), scipy, MuJoCo and
matplotlib (0.2-0.5 s each: docs/benchmarks.md), the model and the stages after it are
imported by the command that runs; ``--version`` loads the kernels it names (the compiled
extension without numpy; the numpy kernels where it is not built), nothing later. A fresh
interpreter per check: the test process itself has imported everything already.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

#: Imported by no command before it runs.
HEAVY = ("scipy", "mujoco", "matplotlib", "mcap")
#: Not needed to build the parser nor for ``--help`` (``--version`` loads the kernels).
NUMPY = ("numpy",)
#: The stages a parser must not need (twin.batch.run is imported once a command runs).
LATE_STAGES = ("twin.control", "twin.sim", "twin.loop", "twin.batch", "twin.analysis",
               "twin.viz")

PROBE = """
import json, sys
import twin.cli
{action}
print(json.dumps(sorted(sys.modules)), file=sys.__stderr__)
"""


def modules_after(action: str, **env: str) -> set[str]:
    """The modules a fresh interpreter holds after ``import twin.cli`` and ``action``."""
    out = subprocess.run([sys.executable, "-c", PROBE.format(action=action)],
                         capture_output=True, text=True, timeout=60,
                         env={**os.environ, **env})
    assert out.returncode in (0, 2), out.stderr
    return set(json.loads(out.stderr.strip().splitlines()[-1]))


def late(mods: set[str]) -> list[str]:
    return sorted(m for m in mods if m.split(".")[0] in HEAVY
                  or any(m == s or m.startswith(s + ".") for s in LATE_STAGES))


PARSE = "twin.cli.build_parser()"
HELP = "try:\n    twin.cli.main(['--help'])\nexcept SystemExit:\n    pass"
VERSION = "try:\n    twin.cli.main(['--version'])\nexcept SystemExit:\n    pass"


@pytest.mark.parametrize("action", [PARSE, HELP, VERSION])
def test_the_parser_imports_no_heavy_package_nor_a_late_stage(action):
    mods = modules_after(action)
    assert "twin.commands.simulate" in mods  # the parser was built
    assert late(mods) == []


@pytest.mark.parametrize("action", [PARSE, HELP])
def test_the_parser_and_help_import_neither_numpy_nor_the_model(action):
    mods = modules_after(action)
    assert "twin.commands.validate" in mods
    assert sorted(m for m in mods if m.split(".")[0] in NUMPY) == []
    assert sorted(m for m in mods if m == "twin.model" or m.startswith("twin.model.")) == []
    assert "twin.spec.arm" not in mods


def test_version_on_the_native_kernels_imports_neither_numpy_nor_the_model():
    from twin.model import kernels

    if not kernels.native_available():
        pytest.skip("the compiled kernels are not built here (numpy kernels: numpy is loaded)")
    mods = modules_after(VERSION, TWIN_KERNELS="native")
    assert "twin.model.kernels._native" in mods  # the kernels it names were loaded
    assert sorted(m for m in mods if m.split(".")[0] in NUMPY) == []
    assert "twin.model.kernels._entries" not in mods and "twin.model.kinematics" not in mods


def test_import_twin_is_cheap_and_its_exports_arrive_on_first_use():
    probe = ("import sys, twin\nbefore = 'numpy' in sys.modules\nf = twin.intrinsic_shape\n"
             "print(before, 'numpy' in sys.modules, f.__module__, twin.__version__ != '')")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True", "twin.model.kinematics", "True"]


def test_the_check_sees_a_late_import():
    # the guard can fail: a command that imports the twin at parse time is caught
    assert "mujoco" in {m.split(".")[0] for m in late(modules_after("import twin.sim"))}
    assert "twin.sim" in late(modules_after("import twin.sim"))
