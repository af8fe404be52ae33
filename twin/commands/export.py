"""``twin export RECORDING.mcap --csv DIR | --png DIR``: centerlines as CSV, pictures as PNG
(a ``twin control`` run: its history as CSV, commanded against measured error as PNG).

``--csv`` writes the twin's, the model's and the statics' centerlines (long format) and the
activations; ``--png`` a matplotlib figure of the final state (centerlines, base, target,
obstacles) and, when offscreen OpenGL works headless (EGL, in a child process unless
``MUJOCO_GL=egl`` is set), MuJoCo's render of the last state.

Every path is checked while parsing, before anything is read or written
(:mod:`twin.commands._args`): a ``DIR`` that is a file or cannot be created, and a recording
that is missing or a directory, are errors with exit 2. So is a recording with nothing to
export (e.g. a run killed before its first chunk reached the file): an export that writes
nothing is not a success.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from twin.commands import CommandResult, command_parser
from twin.commands._args import output_dir
from twin.commands.replay import open_run, user_error, warn_truncated
from twin.errors import RecordingError, UsageError


def register(sub) -> None:
    p = command_parser(sub, "export", run, input="recording",
                       help="export a twin recording: centerlines as CSV, PNG pictures")
    p.add_argument("--csv", metavar="DIR", type=output_dir,
                   help="write CSV files into DIR (created if missing)")
    p.add_argument("--png", metavar="DIR", type=output_dir,
                   help="write PNG pictures into DIR (created if missing)")
    p.add_argument("--no-render", action="store_true",
                   help="with --png: matplotlib only, no offscreen MuJoCo render")


def _export_control(args: argparse.Namespace) -> CommandResult:
    """A ``twin control`` recording: ``--csv`` its history
    (:func:`twin.record.export.export_control_csv`), ``--png`` the commanded against measured
    error over the measurements (:func:`twin.viz.control.export_control_png`)."""
    from twin.commands.inspect import open_control_run
    from twin.record.export import export_control_csv
    from twin.viz.control import export_control_png

    rec = open_control_run(args.recording, "export")
    files: list[str] = []
    try:
        if args.csv:
            files += export_control_csv(rec, args.csv)
        if args.png:
            files += export_control_png(rec, args.png)
    except OSError as e:
        raise UsageError(f"cannot write {e.filename or 'the export'}: "
                         f"{e.strerror or e}") from None
    files = [_shown(f) for f in files]
    return CommandResult(data={"recording": rec.path, "kind": "control", "files": files},
                         text="\n".join(f"wrote {f}" for f in files))


def _shown(path: str) -> str:
    """One form for every file written (the CSV writer returned them relative, the PNG one
    absolute): relative to the working directory when inside it, else absolute."""
    import os

    full = os.path.abspath(path)
    rel = os.path.relpath(full)
    return full if rel.startswith(os.pardir) else rel


def run(args: argparse.Namespace) -> CommandResult:
    if not args.csv and not args.png:
        raise UsageError("give --csv DIR and/or --png DIR")
    from twin.record.control_log import is_control_run

    if is_control_run(args.recording):
        return _export_control(args)
    from twin.record.export import export_csv
    from twin.record.replay import check_recoverable
    from twin.viz.recording import check_plottable, export_png

    rec = open_run(args.recording)
    files: list[str] = []
    caught: list = []
    try:
        check_recoverable(rec)
        if args.png:  # before the CSV files, so a refused export writes nothing at all
            check_plottable(rec)
        if args.csv:
            files += export_csv(rec, args.csv)
        if args.png:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                files += export_png(rec, args.png, render=not args.no_render)
    except RecordingError as e:
        raise user_error(rec, e) from None
    except OSError as e:  # the disk filled up, a race with another process: not a bug of ours
        raise UsageError(f"cannot write {e.filename or 'the export'}: "
                         f"{e.strerror or e}") from None
    warn_truncated(rec, "export")
    for w in caught:
        print(f"twin export: warning: {w.message}", file=sys.stderr)
    files = [_shown(f) for f in files]
    return CommandResult(data={"recording": rec.path, "files": files},
                         text="\n".join(f"wrote {f}" for f in files))
