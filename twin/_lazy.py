"""Package exports imported on first use (PEP 562), so that importing a package costs only
what its caller touches: ``twin --help`` builds every command's parser without numpy, and
``import twin`` does not import the model until ``twin.intrinsic_shape`` is looked up.

A package lists each exported name with the module that defines it; ``twin.X`` and
``from twin import X`` import that module and return its attribute, the same object an eager
import gives (tests/test_architecture.py checks every table). A name is never also a
submodule's name, so ``twin.control.solve`` cannot be a module one day and a function the
next (the reason the old attribute-resolving ``twin.control`` was removed).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def exports(package: str, table: Mapping[str, str],
            eager: Mapping[str, object]) -> tuple[Callable[[str], object], Callable[[], list]]:
    """``(__getattr__, __dir__)`` for ``package``: ``table`` maps each lazily exported name to
    its defining module; ``eager`` holds the package's own globals (for ``__dir__``)."""

    def __getattr__(name: str) -> object:
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        eager[name] = value  # bound once: later lookups are ordinary global lookups
        return value

    def __dir__() -> list:
        return sorted(set(eager) | set(table))

    return __getattr__, __dir__
