"""Start-up of the ``twin`` program: what ``twin --help`` / ``twin --version`` import.

Every command pays its start-up before it does anything, so the parser (``twin.cli`` and every
``twin/commands`` module's ``register``) imports only what building it needs: the top-level
``twin`` (numpy, the specs and the model) and the commands' own option code. scipy, MuJoCo
and matplotlib (0.2-0.5 s each to import: docs/benchmarks.md) and the stages after the model
are imported by the command that runs. A fresh interpreter per check: the test process itself
has imported everything already.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

#: Imported by no command before it runs.
HEAVY = ("scipy", "mujoco", "matplotlib")
#: The stages a parser must not need (twin.batch.run is imported once a command runs).
LATE_STAGES = ("twin.control", "twin.sim", "twin.loop", "twin.batch", "twin.analysis",
               "twin.viz")

PROBE = """
import json, sys
import twin.cli
{action}
print(json.dumps(sorted(sys.modules)), file=sys.__stderr__)
"""


def modules_after(action: str) -> set[str]:
    """The modules a fresh interpreter holds after ``import twin.cli`` and ``action``."""
    out = subprocess.run([sys.executable, "-c", PROBE.format(action=action)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode in (0, 2), out.stderr
    return set(json.loads(out.stderr.strip().splitlines()[-1]))


def late(mods: set[str]) -> list[str]:
    return sorted(m for m in mods if m.split(".")[0] in HEAVY
                  or any(m == s or m.startswith(s + ".") for s in LATE_STAGES))


@pytest.mark.parametrize("action", [
    "twin.cli.build_parser()",
    "try:\n    twin.cli.main(['--help'])\nexcept SystemExit:\n    pass",
    "try:\n    twin.cli.main(['--version'])\nexcept SystemExit:\n    pass",
])
def test_the_parser_imports_no_heavy_package_nor_a_late_stage(action):
    mods = modules_after(action)
    assert "twin.commands.simulate" in mods  # the parser was built
    assert late(mods) == []


def test_the_check_sees_a_late_import():
    # the guard can fail: a command that imports the twin at parse time is caught
    assert "mujoco" in {m.split(".")[0] for m in late(modules_after("import twin.sim"))}
    assert "twin.sim" in late(modules_after("import twin.sim"))
