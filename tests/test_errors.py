"""One error root: every exception class twin defines for a deliberate error derives from
:class:`twin.errors.TwinError` (the CLI prints those as one line and exits 2), so a caller can
tell "the input or the physics said no" from a bug."""

import importlib
import inspect
import pkgutil

import twin
from twin.errors import TwinError

#: Exceptions that are bugs by design, not deliberate errors: they must stay out of TwinError
#: (the CLI reports them as internal errors, exit 70).
#: A kernel wrapper refusing an array of the wrong shape, dtype or layout is refusing twin's own
#: caller (users never reach the kernels directly): a bug.
BUGS = {"twin.batch.run.ChunkCrash", "twin.model.kernels.KernelArgumentError"}


def defined_exceptions():
    """``{dotted name: class}`` of every public exception class defined in a twin module."""
    out = {}
    for info in pkgutil.walk_packages(twin.__path__, "twin."):
        if info.name.endswith("__main__"):  # importing it runs the CLI
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if (inspect.isclass(obj) and issubclass(obj, Exception)  # signals are not errors
                    and obj.__module__ == info.name and not name.startswith("_")
                    and not issubclass(obj, Warning)):
                out[f"{info.name}.{name}"] = obj
    return out


def test_every_deliberate_error_is_a_twin_error():
    found = defined_exceptions()
    assert "twin.batch.run.ChunkError" in found and "twin.sim.errors.TwinUnstable" in found
    stray = sorted(n for n, cls in found.items() if not issubclass(cls, TwinError)
                   and n not in BUGS)
    assert not stray, f"not under TwinError: {stray}"
    assert not any(issubclass(found[n], TwinError) for n in BUGS)
