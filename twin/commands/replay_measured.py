"""``twin replay-measured ARM.toml DATA``: a measured run through the statics and the twin.

A command of its own rather than ``twin replay``: ``replay`` verifies a twin recording against
itself (``verified``, ``max_state_error``) from one MCAP file; this one takes an arm and a
measured run and reports model and twin errors against the measurements (docs/calibration.md).
Exit 1 when the twin did not settle at some sample (its error there is not a statics error).
"""

from __future__ import annotations

import argparse

from twin.commands import (
    CommandResult,
    add_measured_run,
    add_option,
    command_parser,
    parse_floats,
)
from twin.commands._args import integer, output_file
from twin.commands._work import Progress
from twin.errors import UsageError


def register(sub) -> None:
    p = command_parser(
        sub, "replay-measured", run, input="arm",
        help="play a measured run's commands through the statics and the MuJoCo twin and "
             "report both against the measurements",
        description="Every sample's commanded activation and payload is settled in the twin "
        "and solved on the loaded statics (the intrinsic model if unloaded); the distances "
        "to the measured markers are reported per sample and marker.")
    add_measured_run(p)
    p.add_argument("--segments", type=integer(2, 400), default=40, metavar="N",
                   help="twin segments (default 40)")
    p.add_argument("--base-pose", type=parse_floats, default=None, metavar="RX,RY,RZ,X,Y,Z",
                   help="the arm's base in the measurement frame: rotation vector (rad) and "
                        "translation (e.g. twin calibrate --fit base_pose's estimates)")
    p.add_argument("--record", type=output_file(".mcap"), default=None, metavar="OUT.mcap",
                   help="write measured, twin and statics shapes side by side for Foxglove")
    add_option(p, "--quiet")


def run(args: argparse.Namespace) -> CommandResult:
    from twin.loop.measured import replay_measured
    from twin.record.measured import read_measurements
    from twin.spec.arm import load_arm
    from twin.spec.measured import check_against

    pose = args.base_pose or [0.0] * 6
    if len(pose) != 6:
        raise UsageError(f"--base-pose: expected 6 numbers RX,RY,RZ,X,Y,Z, got {len(pose)}")
    arm = load_arm(args.arm)
    data = read_measurements(args.data, args.mapping)
    check_against(data, arm)
    res = replay_measured(arm, data, segments=args.segments, base_rotation=pose[:3],
                          base_translation=pose[3:], record=args.record,
                          progress=Progress("replay-measured", "samples", quiet=args.quiet))
    d = res.to_dict()
    lines = [f"arm {arm.name}: {len(res.samples)} samples, {len(res.markers)} markers; error "
             f"RMS / max: {res.model} {d['statics_error_rms']:.4g} / "
             f"{d['statics_error_max']:.4g}, twin ({res.segments} segments) "
             f"{d['twin_error_rms']:.4g} / {d['twin_error_max']:.4g}",
             f"  {'sample':>6}   {res.model:>9} {'twin':>9}"]
    for s, a, b, ok in zip(res.samples, d["statics_error_per_sample"],
                           d["twin_error_per_sample"], res.settled, strict=True):
        lines.append(f"  {s:>6}   {a:>9.4g} {b:>9.4g}" + ("" if ok else "   NOT settled"))
    lines.append("  per marker (statics / twin): " + ", ".join(
        f"{m}: {d['statics_error_per_marker'][m]:.3g} / {d['twin_error_per_marker'][m]:.3g}"
        for m in res.markers))
    if res.recording:
        lines.append(f"recording: {res.recording}")
    n_bad = sum(not s for s in res.settled)
    lines.append("twin settled at every sample" if not n_bad else
                 f"twin did NOT settle at {n_bad} sample(s)")
    return CommandResult(data=d, text="\n".join(lines), exit_code=0 if not n_bad else 1)
