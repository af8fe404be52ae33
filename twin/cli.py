"""The ``twin`` command line: parse, call the library, print text or ``--json``; nothing else.

Each subcommand lives in ``twin/commands/<name>.py`` with ``register(subparsers)``, which adds
its parser and sets ``run(args) -> CommandResult``. Exit codes: 0 success, 1 a verdict that
failed (goal not met, not settled, not verified), 2 a mistake the user can fix (every
:class:`twin.errors.TwinError`: one line on stderr), 130 interrupted (Ctrl-C, SIGINT), 143
terminated (SIGTERM), and :data:`EXIT_INTERNAL` for a bug in twin (the message says so and
names the file that holds the traceback; ``TWIN_TRACEBACK=1`` prints it instead).

SIGTERM is turned into :class:`Terminated`, a ``KeyboardInterrupt``, so both signals unwind
the same way: ``with`` blocks close recordings (marked as interrupted) and shut worker pools
down (their processes are terminated, none is left behind). The handlers also ask
:mod:`twin.batch.run` to stop: its wait for chunks ends the run even when the signal landed
where Python drops exceptions (a fork's at-fork hooks as a pool starts, a ``__del__``; the
swallowed interrupt is then not printed), and a command that finished anyway still reports
the signal.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import pkgutil
import signal
import sys
import tempfile
import traceback

import twin
import twin.commands
from twin import interrupt
from twin.commands import CommandResult
from twin.errors import TwinError
from twin.interrupt import request_stop, stop_requested

#: Exit code of an internal error (a bug), from BSD's sysexits EX_SOFTWARE.
EXIT_INTERNAL = 70
#: Exit codes of an interrupted run: 128 + the signal number, as a shell reports it.
EXIT_SIGINT = 128 + signal.SIGINT
EXIT_SIGTERM = 128 + signal.SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the main thread is, so it unwinds like Ctrl-C."""


#: The signal that asked the running command to stop (set by :func:`_on_signal`).
_signalled: dict[str, int] = {}


def _on_signal(signum, frame):
    """SIGINT and SIGTERM: record which, ask the batch loop to stop (the exception raised here
    is lost where Python drops exceptions: twin.batch.run's module docstring), unwind."""
    _signalled["signum"] = signum
    request_stop()
    if interrupt.defer(signum):  # inside a section a signal must not cut (a recorder's write)
        return
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _unraisable(info) -> None:
    """``sys.unraisablehook`` during a command: an interrupt that a hook swallowed is carried
    on by the stop request, so it is not printed as a traceback; anything else is."""
    if isinstance(info.exc_value, KeyboardInterrupt) and stop_requested():
        return
    sys.__unraisablehook__(info)


def _install_handlers() -> dict | None:
    """Install :func:`_on_signal` for SIGINT and SIGTERM; the previous handlers, or None when
    this is not the main thread (``main()`` called from a library user's thread)."""
    try:
        return {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:
        return None


def _to_json(obj):
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def version_text() -> str:
    """``twin --version``: twin's version and those of what it runs on, and which kernels
    (:func:`twin.model.kernels.describe`). Cheap: versions from the installed metadata, no
    import of MuJoCo, scipy or (on the native kernels) numpy."""
    from importlib.metadata import PackageNotFoundError, version

    from twin.model import kernels

    def of(dist: str) -> str:
        try:
            return version(dist)
        except PackageNotFoundError:
            return "not installed"

    return "\n".join([f"twin {twin.__version__}", f"MuJoCo {of('mujoco')}",
                      f"numpy {of('numpy')}", f"scipy {of('scipy')}",
                      f"Python {sys.version.split()[0]}", f"kernels: {kernels.describe()}"])


class _Version(argparse.Action):
    """``--version``: :func:`version_text`, exit 0; a kernels choice that cannot be had
    (``TWIN_KERNELS=native`` without the build) is the usual one-line error, exit 2."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="print the versions of twin, MuJoCo, numpy, scipy, Python and the "
                      "kernels in use, then exit"):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        try:
            text = version_text()
        except TwinError as e:
            parser.exit(2, f"twin: error: {e}\n")
        print(text)
        parser.exit(0)


def json_safe(obj):
    """``obj`` with every NaN or infinity (a goal error with no equilibrium, an unreached
    metric) as ``null``: JSON has no such numbers, and ``--json`` output must parse anywhere
    (the encoder is strict: ``allow_nan=False``)."""
    import numpy as np

    if isinstance(obj, float | np.floating):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist()) if obj.dtype.kind in "fc" else obj.tolist()
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="twin",
        description="Physics-informed control of fiber-reinforced soft arms: forward model, "
        "inverse solver, MuJoCo digital twin, MCAP recordings.",
    )
    parser.add_argument("--version", action=_Version)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(twin.commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"twin.commands.{info.name}").register(sub)
    return parser


def _internal_error(command: str, error: BaseException) -> int:
    """A bug: say so, keep the traceback, exit :data:`EXIT_INTERNAL`."""
    text = "".join(traceback.format_exception(error))
    if os.environ.get("TWIN_TRACEBACK"):
        print(text, file=sys.stderr, end="")
        where = "above"
    else:
        fd, where = tempfile.mkstemp(prefix=f"twin-{command}-", suffix=".traceback.txt")
        with os.fdopen(fd, "w") as f:
            f.write(text)
    print(f"twin {command}: internal error (a bug in twin, please report it): "
          f"{type(error).__name__}: {error}; traceback: {where}", file=sys.stderr)
    return EXIT_INTERNAL


def _interrupted(command: str, terminated: bool) -> int:
    """Exit of a command a signal stopped: 143 for SIGTERM, 130 for SIGINT."""
    term = terminated or _signalled.get("signum") == signal.SIGTERM
    print(f"twin {command}: {'terminated' if term else 'interrupted'}", file=sys.stderr)
    return EXIT_SIGTERM if term else EXIT_SIGINT


def _exit_during_cluster_start(command: str, signum: int) -> None:
    """A signal while a ``local:N`` cluster starts (:func:`twin.batch.run._start_local`, which
    killed its workers): nothing of the run exists yet, and Dask's half-started threads would
    print tracebacks at exit or hold it for seconds, so the process ends here, at once."""
    import multiprocessing.util

    code = _interrupted(command, signum == signal.SIGTERM)
    # multiprocessing's exit hook (its workers are killed: fast): it unlinks the cluster's
    # semaphores, which its resource tracker would otherwise report as leaked
    try:
        multiprocessing.util._exit_function()
    except Exception:  # noqa: BLE001  (a best effort on the way out)
        pass
    sys.stderr.flush()
    os._exit(code)


@contextlib.contextmanager
def _blas_as_the_environment_says():
    """Where numpy was loaded before :func:`main` (a library caller, the tests), its OpenBLAS
    runs the command on the threads ``OPENBLAS_NUM_THREADS`` says, then gets its count back."""
    n = os.environ.get("OPENBLAS_NUM_THREADS", "")
    if "numpy" not in sys.modules or not n.isdigit():
        yield
        return
    from twin.batch.blas import blas_threads_for

    with blas_threads_for(int(n)):
        yield


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # One BLAS thread in every command, as in every batch chunk (twin.batch.blas): SciPy's
    # threaded products split their sums by the thread count, so a plan's last bits (and,
    # amplified, a goal error) would depend on the machine's cores, and a command would
    # disagree with the same work in a sweep; on a shared machine idle BLAS threads also spin
    # against the work (docs/benchmarks.md). Set before numpy loads (the parser loads none);
    # a variable the user set is kept.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    request_stop(False)
    _signalled.clear()
    previous = _install_handlers()
    if previous is not None:  # the main thread of the process: the CLI owns it
        interrupt.on_startup_signal = lambda signum: _exit_during_cluster_start(args.command,
                                                                                 signum)
    hook, sys.unraisablehook = sys.unraisablehook, _unraisable
    try:
        with _blas_as_the_environment_says():
            result: CommandResult = args.run(args)
        if stop_requested():  # a signal whose exception was lost where nothing polled for it
            raise KeyboardInterrupt
    except TwinError as e:
        print(f"twin {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        return _interrupted(args.command, isinstance(e, Terminated))
    except Exception as e:  # anything else is a bug, shown as one
        if stop_requested():  # unless a signal broke it (e.g. a module init it interrupted)
            return _interrupted(args.command, False)
        return _internal_error(args.command, e)
    finally:
        for sig, handler in (previous or {}).items():
            signal.signal(sig, handler)
        interrupt.on_startup_signal = None
        sys.unraisablehook = hook
        request_stop(False)
    try:
        if getattr(args, "json", False):
            print(json.dumps(json_safe(result.data), default=_to_json, allow_nan=False))
        elif result.text:
            print(result.text)
        sys.stdout.flush()
    except BrokenPipeError:  # `twin ... | head`: the reader left; not an error of ours
        sys.stdout = None
    return result.exit_code


if __name__ == "__main__":
    sys.exit(main())
