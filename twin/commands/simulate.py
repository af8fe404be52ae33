"""``twin simulate SCENARIO.toml [--gamma=...]``: check an activation on the MuJoCo twin
(:func:`twin.loop.simulate`)."""

from __future__ import annotations

import argparse

from twin.commands import (
    CommandResult,
    add_option,
    add_record_flags,
    command_parser,
    record_options,
)
from twin.commands._args import integer, output_file
from twin.commands._host import say_host_options
from twin.commands._live import add_live_flag, start_live
from twin.commands._work import Progress, check_size


def register(sub) -> None:
    p = command_parser(
        sub, "simulate", run, input="scenario",
        help="settle an activation on the MuJoCo digital twin under the scenario's loads",
        description="Build the MuJoCo twin of the scenario (arm, [loads], [twin], obstacles), "
        "settle it at the activation (--gamma, or the inverse solver's answer) and compare "
        "its tip with the intrinsic shape and the loaded statics.",
    )
    add_option(p, "--gamma", more_help="; default: solve the scenario first")
    add_option(p, "--segments")
    p.add_argument("--max-steps", type=integer(1), default=None, metavar="N",
                   help="give up settling after N steps (default: [twin] settle_max_steps)")
    p.add_argument("--no-statics", action="store_true",
                   help="skip the loaded-statics reference")
    p.add_argument("--mjcf", metavar="OUT.xml", type=output_file(".xml"),
                   help="also save the twin's model as MJCF")
    add_option(p, "--quiet")
    add_option(p, "--allow-long")
    add_record_flags(p)
    add_live_flag(p)


#: Steps a settle typically takes (32 to ~150 on the shipped scenarios), for the estimate.
TYPICAL_SETTLE_STEPS = 200


def run(args: argparse.Namespace) -> CommandResult:
    from twin.loop import simulate
    from twin.sim.cost import run_seconds
    from twin.spec.scenario import load_scenario

    record = record_options(args)
    sc = load_scenario(args.scenario)
    n = args.segments or sc.twin.segments
    max_steps = args.max_steps or sc.twin.settle_max_steps
    check_size("simulate", run_seconds(n, min(max_steps, TYPICAL_SETTLE_STEPS)),
               f"a twin of {n:,} segments", "lower --segments", allow=args.allow_long,
               quiet=args.quiet)
    live = start_live(args, "simulate")
    try:
        res = simulate(sc, args.gamma, segments=args.segments, max_steps=args.max_steps,
                       statics=not args.no_statics, record=record, live=live, mjcf=args.mjcf,
                       progress=Progress("simulate", "settle steps (at most)", quiet=args.quiet))
    finally:
        if live is not None:
            live.stop()
    data = res.to_dict()
    say_host_options("simulate", res.host_options)
    if res.settle is None:
        return CommandResult(data=data, text=f"twin {sc.name}: {res.error}", exit_code=1)
    return CommandResult(data=data, text=_text(res, data), exit_code=0 if res.ok else 1)


def _text(res, data) -> str:
    import numpy as np

    sc, s = res.scenario, res.settle
    fmt = lambda v: np.array2string(np.asarray(v), precision=4)  # noqa: E731
    state = "NOT settled" if not s.settled else "settled" if res.ok else (
        "at rest but " + res.verdict.upper().replace("_", " "))
    lines = [f"twin {sc.name} ({sc.arm.name}, N = {res.segments}, gravity number "
             f"{res.gravity_number:.3g}): {state} "
             f"in {s.steps} steps ({s.wall_s * 1e3:.0f} ms)",
             f"  tip_model   {fmt(res.tip_model)}",
             f"  tip_twin    {fmt(s.tip)}   (sag {data['sag_over_L']:.3g} L)"]
    if res.tip_statics is not None:
        lines.append(f"  tip_statics {fmt(res.tip_statics)}   (twin - statics "
                     f"{data['twin_vs_statics_over_L']:.2g} L)")
        if not data["twin_vs_statics_within_tolerance"]:
            lines.append(f"  twin - statics {data['twin_vs_statics_over_L']:.2g} L exceeds the "
                         f"scenario's tolerance {sc.twin.tolerance:g} L (another equilibrium, or "
                         "raise [twin] segments)")
        if res.statics_note:
            lines.append(f"  statics: {res.statics_note}")
    elif res.statics_error is not None:
        lines.append(f"  tip_statics: not available ({res.statics_error})")
    c = s.contacts
    lines.append(f"  contacts {c.count}, max penetration {c.max_penetration:.3g}, "
                 f"max normal force {c.max_normal_force:.3g}")
    if "target" in data:
        lines.append(f"  target error: model {data['target_error_model_over_L']:.3g} L, "
                     f"twin {data['target_error_twin_over_L']:.3g} L "
                     f"({'within' if data['reached_under_load'] else 'beyond'} the tolerance "
                     f"{sc.twin.tolerance:g} L)")
    if not s.settled and s.diagnosis:
        lines.append(f"  not settled: {s.diagnosis}")
    if res.drag_note:
        lines.append(f"  note: {res.drag_note}")
    if s.host_moving:
        lines.append(f"  the host's own joints still moving (not the arm's verdict): "
                     f"{', '.join(s.host_moving)}")
    if s.settled and not res.ok:
        lines.append(f"  {res.verdict.upper().replace('_', ' ')}: {res.verdict_cause}")
    for w in s.warnings:
        lines.append(f"  MuJoCo warning: {w}")
    if res.recording is not None:
        lines.append(f"  recording {res.recording}")
    return "\n".join(lines)
