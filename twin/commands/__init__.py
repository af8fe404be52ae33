"""One module per ``twin`` subcommand; see :mod:`twin.cli` for the convention.

Each module's ``register(sub)`` adds its parser; its ``run(args)`` parses nothing more, calls the
library and formats the answer. The parser imports every command module, so a module imports
the heavy stages (scipy.optimize, MuJoCo) inside ``run``: ``twin forward`` starts in a fraction
of a second. Mistakes a user can fix raise :class:`~twin.errors.UsageError` (or another
:class:`~twin.errors.TwinError`).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from typing import Any

from twin.commands._args import (
    MAX_MAGNITUDE,
    input_file,
    input_file_or_bag,
    integer,
    output_file,
)
from twin.record.layout import DEFAULT_DIRECTORY, DEFAULT_RECORD_EVERY, RECORD_DIR_ENV
from twin.spec.defaults import METHODS


@dataclass
class CommandResult:
    data: Any  # the --json object (a list for compare-arms)
    text: str = ""  # what a person reads
    exit_code: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def parse_floats(text: str) -> list[float]:
    """``"-1.0,-0.5,-2"`` -> floats, for ``--gamma=...`` (use ``=`` so a leading minus is not
    read as an option)."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite comma-separated numbers, got {text!r}")
    if any(abs(v) > MAX_MAGNITUDE for v in values):
        raise argparse.ArgumentTypeError(f"expected numbers of magnitude at most "
                                         f"{MAX_MAGNITUDE:g}, got {text!r}")
    return values


#: The positional input of each kind of command, with its help.
INPUTS = {
    "scenario": "scenario spec (TOML)",
    "arm": "arm spec (TOML with an [arm] table)",
    "recording": "MCAP file written by twin simulate / twin validate",
}


def command_parser(sub, name: str, run, *, help: str, description: str | None = None,
                   input: str | None = None) -> argparse.ArgumentParser:
    """The subcommand's parser: its positional ``input`` (a key of :data:`INPUTS`), ``--json``
    and ``run``; the command adds its own options."""
    p = sub.add_parser(name, help=help, description=description)
    if input is not None:
        p.add_argument(input, type=input_file, help=INPUTS[input])
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)
    return p


#: Options several commands share: one spelling, one type, one help text.
OPTIONS: dict[str, dict[str, Any]] = {
    "--gamma": dict(type=parse_floats, metavar="G,G,...", help="sector activations, "
                    "comma-separated, rings innermost first (write --gamma=-1,-0.5,-2)"),
    "--segments": dict(type=integer(2), default=None, metavar="N",
                       help="twin segments (default: the scenario's [twin] segments)"),
    "--steps": dict(type=integer(1), default=None, metavar="K", help="path intervals: "
                    "waypoints - 1 (default: the scenario's [path] steps)"),
    "--method": dict(choices=METHODS, default=None,
                     help="solver for the goal (default: the scenario's [solver] method)"),
    "--plot": dict(metavar="OUT.png", default=None, type=output_file(".png")),
    "--quiet": dict(action="store_true", help="no progress lines on stderr"),
    "--allow-long": dict(action="store_true", help="run even when the up-front estimate is "
                         "over two minutes (default: refuse, naming the estimate)"),
}


def add_option(p: argparse.ArgumentParser, name: str, *, more_help: str = "", **override) -> None:
    """Add the shared option ``name`` of :data:`OPTIONS`; ``more_help`` is appended to its help
    text and ``override`` replaces its settings (e.g. ``required=True``, a command's own
    ``help`` for ``--plot``)."""
    kw = {**OPTIONS[name], **override}
    if more_help:
        kw["help"] = kw["help"] + more_help
    p.add_argument(name, **kw)


def add_measured_run(p: argparse.ArgumentParser) -> None:
    """``DATA [--mapping MAP.toml]``: a measured run (docs/formats.md; read by
    :func:`twin.record.measured.read_measurements`), for ``calibrate`` and ``replay-measured``."""
    p.add_argument("data", type=input_file_or_bag,
                   help="measured run: .csv, or .mcap (twin's /measured/sample channel, or a "
                        "ROS 2 bag with --mapping: its .mcap or its directory)")
    p.add_argument("--mapping", type=input_file, default=None, metavar="MAP.toml",
                   help="which ROS 2 topic is what (for a .mcap bag)")


def add_record_flags(p: argparse.ArgumentParser) -> None:
    """``--record PATH`` / ``--no-record`` / ``--record-every K``: how ``simulate`` and
    ``validate`` record their run (:class:`twin.loop.RecordOptions`)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--record", metavar="PATH.mcap", default=None, type=output_file(".mcap"),
                   help="write the run to this MCAP file (default: a timestamped file "
                        f"<command>_<scenario>_<time>.mcap in ${RECORD_DIR_ENV} or "
                        f"{DEFAULT_DIRECTORY}/)")
    g.add_argument("--no-record", action="store_true", help="do not record the run")
    p.add_argument("--record-every", type=integer(1), default=DEFAULT_RECORD_EVERY, metavar="K",
                   help="full state and scene every K steps (the inputs are logged every "
                        f"step; default {DEFAULT_RECORD_EVERY})")


def record_options(args: argparse.Namespace):
    """The :class:`twin.loop.RecordOptions` of the recording flags (None: ``--no-record``)."""
    from twin.loop.recording import RecordOptions

    if args.no_record:
        return None
    if args.record is not None:  # before any work: another run's recording is not replaced
        from twin.record.writer import check_not_in_use

        check_not_in_use(args.record)
    return RecordOptions(path=args.record, every=args.record_every)



def check_gamma_bounds(args: argparse.Namespace) -> None:
    """``--gamma-min < --gamma-max`` (``forward``, ``reach``, ``compare-arms``), before any
    work; each is checked alone by its argparse type."""
    if not args.gamma_min < args.gamma_max:
        from twin.errors import UsageError

        raise UsageError(f"--gamma-min {args.gamma_min:g} must be below --gamma-max "
                         f"{args.gamma_max:g}")
