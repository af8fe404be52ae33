"""The one place a command says which of a host model's options the twin changed (issue 24:
once per run, on stderr; the JSON result and the recording keep both values)."""

from __future__ import annotations

import sys


def say_host_options(command: str, changes) -> None:
    """One stderr line naming every host option the twin changed
    (``twin.sim.host.HostOption``), nothing when it changed none."""
    if changes:
        print(f"twin {command}: the twin changed the host's options: "
              + "; ".join(o.describe() for o in changes), file=sys.stderr)


__all__ = ["say_host_options"]
