"""``twin replay RECORDING.mcap``: re-run a recorded twin run and verify it against its log.

The twin is rebuilt from the recording's metadata (arm, twin parameters, the activation it was
built at), re-run from the logged inputs (``/twin/activation``, one per step) and every logged
``/twin/state`` is compared with the re-run: bit for bit under the recording's versions of
twin, MuJoCo and numpy, else to a relative tolerance (``twin.record.replay``). Exit code 1 when
it does not verify; a file that is not a readable twin recording is a one-line error (exit 2);
a truncated one gives a warning and replays what it holds. A recording with a timed play
(``twin validate --duration T``: ``/timed/trajectory``, ``/timed/response``) has it played
again from the recorded trajectory and every tip compared (``"timed"`` in ``--json``); a
``twin control`` run (with or without ``--trajectory``) re-runs its controller on the recorded
measurements and compares every command.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from twin.commands import CommandResult, command_parser
from twin.commands._args import number
from twin.errors import RecordingError


def register(sub) -> None:
    p = command_parser(
        sub, "replay", run, input="recording",
        help="re-run a recorded twin run from its logged inputs and verify its states",
        description="Rebuild the twin from a recording, re-run it from the logged controls and "
        "compare with the logged states (bitwise under the same versions).",
    )
    p.add_argument("--tolerance", type=number(ge=0.0), default=None, metavar="REL",
                   help="relative state tolerance instead of the default (bitwise under the "
                        "recording's versions, 1e-6 otherwise)")


def open_run(path: str):
    """:func:`twin.record.replay.load_run` for a command: an unreadable file raises its
    :class:`~twin.errors.RecordingError` (one-line error, exit 2). A truncated one loads what it
    holds; call :func:`warn_truncated` once the command has succeeded (a failure names the cut
    in its error line instead, see :func:`user_error`)."""
    from twin.record.errors import RecordingWarning
    from twin.record.replay import load_run

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        return load_run(path)


def warn_truncated(run, command: str) -> None:
    if not run.complete:
        print(f"twin {command}: warning: {run.recording.problem}", file=sys.stderr)


def user_error(run, error: Exception) -> RecordingError:
    """A one-line error for a failure on ``run``, naming the truncation if there was one."""
    text = str(error)
    if not run.complete:
        problem = run.recording.problem or "truncated"
        text += f" ({problem.removeprefix(run.path + ': ')})"
    return RecordingError(text)


def run(args: argparse.Namespace) -> CommandResult:
    from twin.record.control_log import is_control_run
    from twin.record.replay import replay

    if is_control_run(args.recording):
        return _replay_control(args)
    rec = open_run(args.recording)
    try:
        res = replay(rec, tolerance=args.tolerance)
    except RecordingError as e:
        raise user_error(rec, e) from None
    timed = _replay_timed(rec, res)
    warn_truncated(rec, "replay")
    data = {"recording": rec.path, **res.as_dict(), "versions": rec.versions}
    how = "bitwise" if res.bitwise else f"within relative {res.tolerance:g}"
    text = (f"{rec.path}: {'verified' if res.verified else 'NOT verified'} ({how}): "
            f"{res.states_compared} states over {res.steps} steps, max state error "
            f"{res.max_state_error:.3g}"
            + ("" if res.complete else " (recording truncated: replayed what it holds)")
            + (f"\n  {res.message}" if res.message else ""))
    ok = res.verified
    if timed is not None:
        data["timed"] = timed.to_dict()
        ok = ok and timed.verified
        text += (f"\n  timed play {'verified' if timed.verified else 'NOT verified'} "
                 f"({'bitwise' if timed.tolerance == 0 else f'within relative {timed.tolerance:g}'}"
                 f"): {timed.steps} steps replayed, tips "
                 f"{'bit for bit' if timed.bitwise else 'not bit for bit'} (max difference "
                 f"{timed.max_difference:.3g})")
    return CommandResult(data=data, text=text, exit_code=0 if ok else 1)


def _replay_timed(rec, res):
    """The recorded timed play of ``twin validate --duration T`` (``/timed/*``), played again
    from its recorded trajectory and compared tip by tip
    (:func:`twin.loop.timed_record.replay_timed_play`) with the tolerance of the states'
    replay ``res``; ``None`` when the recording has none."""
    import json

    from twin.loop.timed_record import METADATA, replay_timed_play

    md = rec.recording.metadata
    if METADATA not in md:
        return None
    opts = json.loads(md["twin.params"].get("settle_json", "{}"))
    try:
        return replay_timed_play(rec.recording, rec.arm, rec.params, opts,
                                 tolerance=res.tolerance)
    except ValueError as e:  # an incomplete timed play (a truncated file)
        raise user_error(rec, RecordingError(f"{rec.path}: timed play: {e}")) from None


def _replay_control(args: argparse.Namespace) -> CommandResult:
    """A ``twin control`` run: the controller re-run on the recorded measurements, its
    commands compared bit for bit (:func:`twin.loop.closed_loop.replay_control_run`)."""
    from twin.loop.closed_loop import replay_control_run
    from twin.record.control_log import read_control_run

    res = replay_control_run(read_control_run(args.recording))
    data = {"recording": args.recording, "kind": "control", **res.to_dict()}
    text = (f"{args.recording}: control run {'verified' if res.verified else 'NOT verified'} "
            f"(bitwise): {res.replayed} of {res.commands} commands re-computed from the "
            f"recorded measurements" + ("" if res.first_mismatch is None else
                                        f", first mismatch at command {res.first_mismatch} "
                                        f"(max difference {res.max_difference:.3g})")
            + f"; re-planning {'gives' if res.plan_verified else 'does NOT give'} the "
            "recorded first command")
    return CommandResult(data=data, text=text, exit_code=0 if res.verified else 1)
