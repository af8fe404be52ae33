"""twin's kernels, one layer with two backends: the compiled extension (``native``,
twin/model/kernels/_native.c) and numpy (``numpy``, :mod:`twin.model.kernels._numpy`).

Every caller in the package imports this module, never a backend. The backend is chosen once,
at the first kernel call (so ``import twin`` never needs the extension):

* ``TWIN_KERNELS=native``: the extension; where it is not built, :class:`KernelsUnavailable`
  (a :class:`~twin.errors.TwinError`: the CLI prints it as one line and exits 2);
* ``TWIN_KERNELS=numpy``: numpy, silently;
* unset (or empty): native when the extension imports, else numpy with one warning line on
  stderr.

The entries (:mod:`twin.model.kernels._entries`, exported here on first use: choosing and
naming the backend needs no numpy) check every argument before a backend runs (the way MuJoCo's
``rollout.py`` does): shapes (sizes follow from the leading arrays' shapes, so a transposed
array of the right size is refused), ``float64`` (``int64`` for step and count arrays),
C-contiguity and writable outputs; a mistake raises :class:`KernelArgumentError` naming the
entry, the argument, what was expected and what arrived. The backends only compute. Entries
that return several numbers return named tuples (:class:`NewtonOut`, :class:`ModesOut`,
:class:`ContinuationOut`), so positional unpacking keeps working.

Where the two backends agree bit for bit and where only within a bound:
docs/benchmarks.md, "Kernel backends" (checked in tests/model/test_kernels.py).
"""

from __future__ import annotations

import importlib
import os
import sys
import threading

from twin._lazy import exports
from twin.errors import TwinError

#: The environment variable that picks the backend.
ENV = "TWIN_KERNELS"
BACKENDS = ("native", "numpy")


class KernelsUnavailable(TwinError):
    """The kernels asked for (``TWIN_KERNELS``) cannot be had here. A :class:`TwinError` (one
    line, exit 2) but not a :class:`~twin.errors.ModelError`: solvers that catch "no answer
    for these inputs" (a calibration's trial step) must not take it for one."""


class KernelArgumentError(ValueError):
    """A kernel was called with an argument of the wrong shape, dtype, layout or writability
    (a bug in the caller: the message names the entry and the argument)."""


_state: dict = {}
_resolving = threading.Lock()  # the first calls of several threads: one choice, one line


def _load_native():
    return importlib.import_module("twin.model.kernels._native")


def backend():
    """The backend module in use (resolved on first use, then fixed for the process)."""
    mod = _state.get("module")
    if mod is not None:
        return mod
    with _resolving:
        return _state.get("module") or _resolve()


def _resolve():
    want = os.environ.get(ENV, "").strip().lower()
    if want not in ("",) + BACKENDS:
        raise KernelsUnavailable(
            f"{ENV}={os.environ[ENV]!r}: expected one of {', '.join(BACKENDS)} (or unset: "
            "native when built, else numpy)")
    if want == "numpy":
        from twin.model.kernels import _numpy as mod
        name = "numpy"
    else:
        try:
            mod = _load_native()
            name = "native"
        except ImportError as exc:
            if want == "native":
                raise KernelsUnavailable(
                    f"{ENV}=native but twin's compiled kernels are not built here ({exc}); "
                    "install twin with a C compiler (pip install twin --no-binary twin, or "
                    f"pip install -e .), or set {ENV}=numpy") from None
            from twin.model.kernels import _numpy as mod
            name = "numpy"
            print("twin: the compiled kernels are not built; using the numpy kernels (about "
                  "as fast for one arm, several times slower for large batches and clouds; "
                  f"{ENV}=numpy silences this line)", file=sys.stderr)
            _state["said_slow"] = True  # that line said it
    _state.update(module=mod, name=name)
    return mod


#: Work (rows x steps x (1 + directions)) of one Magnus call, and rows of one statics batch,
#: from which the numpy backend is many times slower than the native one (docs/benchmarks.md,
#: "Kernel backends": 20-75x for Magnus batches, 25x for loaded solves) and says so once.
SLOW_MAGNUS_WORK = 1 << 21
SLOW_STATICS_ROWS = 32


def say_slow(what: str) -> None:
    """On numpy, one stderr line per process when a call is large enough that the native
    kernels would be many times faster (a cloud, a sweep, a two-ring plan)."""
    if _state.get("name") == "numpy" and not _state.get("said_slow"):
        _state["said_slow"] = True
        print(f"twin: {what} on the numpy kernels; the compiled ones (a C compiler and a "
              "reinstall, or a wheel) would be 10-100x faster here", file=sys.stderr)


def backend_name() -> str:
    """``"native"`` or ``"numpy"`` (resolving the backend if needed)."""
    backend()
    return _state["name"]


def describe() -> str:
    """``native (avx2)``, ``native`` (the portable build) or ``numpy``: ``twin --version``'s
    kernels line."""
    mod = backend()
    if _state["name"] == "numpy":
        return "numpy"
    return f"native ({mod.ISA})" if mod.ISA != "generic" else "native"


def native_available() -> bool:
    """Whether the compiled extension imports here (whatever the choice)."""
    try:
        _load_native()
    except ImportError:
        return False
    return True


def _use(name: str | None) -> None:
    """Switch the backend (``None``: choose again from the environment); for the tests and
    the cross-backend benchmarks."""
    _state.clear()
    if name is not None:
        if name not in BACKENDS:
            raise KernelsUnavailable(f"unknown kernels backend {name!r}")
        mod = _load_native() if name == "native" else importlib.import_module(
            "twin.model.kernels._numpy")
        _state.update(module=mod, name=name)


def lanes() -> int:
    """Rows per lane block of the Magnus kernel (a threaded batch splits on whole blocks)."""
    return backend().LANES


#: The entries and their results (twin.model.kernels._entries), imported on first use.
_EXPORTS = dict.fromkeys(
    ["ContinuationOut", "ModesOut", "NewtonOut", "ST_W", "affine_rows", "exp_coefficients",
     "helix_rows", "helix_tip_row", "magnus", "rest_frames", "rest_joints", "statics_batch",
     "statics_condense", "statics_continuation", "statics_modes", "statics_newton",
     "statics_tangents"], "twin.model.kernels._entries")
__getattr__, __dir__ = exports(__name__, _EXPORTS, globals())

__all__ = ["BACKENDS", "ENV", "KernelArgumentError", "KernelsUnavailable", "backend",
           "backend_name", "describe", "lanes", "native_available", "say_slow",
           *sorted(_EXPORTS)]
