"""``twin inspect RECORDING.mcap``: what a twin recording holds.

Channels (schema, message count, time span), duration in simulated time, the activations
(one entry per waypoint), settle metrics, contacts, log levels, versions and the run's outcome.
A truncated recording gives one warning line and the summary of what it holds; one with no
messages at all (or a missing file, a directory) is a one-line error, exit 2.
"""

from __future__ import annotations

import argparse

import numpy as np

from twin.commands import CommandResult, command_parser
from twin.commands.replay import open_run, user_error, warn_truncated
from twin.errors import RecordingError


def register(sub) -> None:
    command_parser(sub, "inspect", run, input="recording",
                   help="summarise a twin recording: channels, duration, activations, metrics")


def run(args: argparse.Namespace) -> CommandResult:
    from twin.record.inspect import inspect_run
    from twin.record.replay import check_recoverable

    run_ = open_run(args.recording)
    try:
        check_recoverable(run_)  # a summary of nothing is not a success
        info = inspect_run(run_)
    except RecordingError as e:
        raise user_error(run_, e) from None
    warn_truncated(run_, "inspect")
    outcome = info["outcome"].get("status", "unknown (no twin.outcome record)")
    lines = [f"{info['path']}: twin {info['command']} of {info['scenario'] or '?'} "
             f"({info['arm']}, N = {info['segments']}), "
             f"{'complete' if info['complete'] else 'TRUNCATED'}, outcome {outcome}"
             + (f" ({info['outcome']['reason']})" if "reason" in info["outcome"] else ""),
             f"  {info['message_count']} messages, {info['steps']} steps, duration "
             f"{info['sim_duration'] or 0:.6g} s simulated, state every {info['record_every']} "
             f"steps",
             "  versions: " + ", ".join(f"{k} {v}" for k, v in info["versions"].items())]
    lines.append("  channels:")
    for topic, c in info["channels"].items():
        lines.append(f"    {topic:22s} {c['schema']:22s} {c['messages']:6d}")
    lines.append(f"  activations ({len(info['activations'])}):")
    for a in info["activations"]:
        lines.append(f"    s = {a['s']:.4f}  gamma = "
                     f"{np.array2string(np.asarray(a['gamma'], dtype=float), precision=4)}")
    for i, m in enumerate(info["settle"]):
        lines.append(f"  waypoint {i}: {'settled' if m['settled'] else 'NOT settled'} at step "
                     f"{m['step']}, kinetic energy {m['kinetic_energy']:.3g}")
    lines.append(f"  contacts: at most {info['max_contacts']}, max penetration "
                 f"{info['max_penetration']:.3g}")
    lines.append("  log: " + ", ".join(f"{k} {v}" for k, v in info["logs"].items()))
    for e in info["errors"]:
        lines.append(f"  error: {e}")
    return CommandResult(data=info, text="\n".join(lines))
