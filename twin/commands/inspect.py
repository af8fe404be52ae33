"""``twin inspect RECORDING.mcap``: what a twin recording holds (a ``twin control`` run: its
commands, measurements, estimates and verdict, :func:`_inspect_control`).

Channels (schema, message count, time span), duration in simulated time, the activations
(one entry per waypoint), settle metrics, contacts, log levels, versions and the run's outcome.
A truncated recording gives one warning line and the summary of what it holds; one with no
messages at all (or a missing file, a directory) is a one-line error, exit 2.
"""

from __future__ import annotations

import argparse

from twin.commands import CommandResult, command_parser
from twin.commands.replay import open_run, user_error, warn_truncated
from twin.errors import RecordingError


def register(sub) -> None:
    command_parser(sub, "inspect", run, input="recording",
                   help="summarise a twin recording: channels, duration, activations, metrics "
                   "(a control run: commands, measurements, estimates, verdict)")


def open_control_run(path: str, command: str):
    """:func:`twin.record.control_log.read_control_run` for a command: a truncated file loads
    what it holds, with one warning line on stderr."""
    import sys
    import warnings

    from twin.record.control_log import read_control_run
    from twin.record.errors import RecordingWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        run_ = read_control_run(path)
    if not run_.complete:
        print(f"twin {command}: warning: {run_.recording.problem}", file=sys.stderr)
    return run_


def _inspect_control(path: str) -> CommandResult:
    """A ``twin control`` recording (:func:`twin.record.inspect.inspect_control_run`)."""
    import numpy as np

    from twin.record.inspect import inspect_control_run

    info = inspect_control_run(open_control_run(path, "inspect"))

    def pct(v):
        return "n/a" if v is None else f"{v:.4g} L"

    verdict = ("no verdict (the run was cut short)" if info["verdict"] is None else
               "goal MET" if info["goal_met"] else f"goal NOT met: {info['cause']}")
    if info["verdict_checked"] is False:
        verdict += " (INCONSISTENT with the recorded errors and threshold)"
    s = info["settings"]
    lines = [f"{info['path']}: twin control of {info['scenario'] or '?'} on the "
             f"{info['plant'] or '?'}, {'complete' if info['complete'] else 'TRUNCATED'}",
             f"  {info['commands']} command(s), {info['measurements']} measurement(s), "
             f"{info['estimate_messages']} estimate(s); at most {s.get('iterations')} "
             f"measurements, tolerance {info['tolerance']} L, noise {s.get('noise')}, "
             f"estimate {','.join(s.get('estimate', [])) or 'none'}"
             + (f" ({s.get('estimator', 'ekf')})" if s.get("estimate") else ""),
             (f"  open-loop error {pct(info['open_loop_error'])}, final {pct(info['error'])}"
              if info["play"] is None else
              f"  trajectory play: {info['play']['periods']} control period(s), "
              f"{info['play']['track_periods']} along the trajectory, largest deviation from "
              f"its expected tip {pct(info['play']['max_deviation'])}, error at the end of the "
              f"play {pct(info['play']['end_error'])}, final {pct(info['error'])}"),
             "  versions: " + ", ".join(f"{k} {v}" for k, v in info["versions"].items()),
             "  channels:"]
    for topic, c in info["channels"].items():
        lines.append(f"    {topic:22s} {c['schema']:26s} {c['messages']:6d}")
    lines.append("  measurements:" + ("" if info["history"] else " none"))
    for h in info["history"]:
        tip = ", ".join(f"{h['tip'][a]:.5g}" for a in "xyz")
        pred = ", ".join(f"{h['predicted_tip'][a]:.5g}" for a in "xyz")
        lines.append(f"    {h['seq']}: gamma {np.array2string(np.asarray(h['gamma']), precision=4)}"
                     f" measured tip ({tip}), commanded ({pred}), error {h['error']:.4g} L"
                     + (f", cut back {h['cut_backs']}x" if h["cut_backs"] else "")
                     + ("" if h["settled"] else ", NOT settled"))
    if info["estimates"]:
        lines.append("  estimates (first -> last): " + ", ".join(
            f"{k} {v['first']:.5g} -> {v['last']:.5g}" for k, v in info["estimates"].items()))
    lines.append("  log: " + ", ".join(f"{k} {v}" for k, v in info["logs"].items()))
    lines.append(f"  verdict: {verdict}")
    return CommandResult(data=info, text="\n".join(lines))


def run(args: argparse.Namespace) -> CommandResult:
    import numpy as np

    from twin.record.control_log import is_control_run
    from twin.record.inspect import inspect_run

    if is_control_run(args.recording):
        return _inspect_control(args.recording)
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
