"""``twin validate SCENARIO.toml``: is the solved goal met on the twin, under load?
(:func:`twin.loop.validate`; exit code 1 when it is not, or the twin went unstable.)"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from twin.commands import (
    CommandResult,
    add_option,
    add_record_flags,
    command_parser,
    record_options,
)
from twin.commands._live import add_live_flag, start_live
from twin.commands._work import check_size


def register(sub) -> None:
    p = command_parser(
        sub, "validate", run, input="scenario",
        help="play the solved quasi-static path on the twin under load; check the goal",
        description="Solve the scenario, build the quasi-static path to the answer, play every "
        "waypoint on the MuJoCo twin under the scenario's loads and report per waypoint the "
        "model-vs-twin tip deviation and contacts, and whether the goal is met under load "
        "within [twin] tolerance (fraction of L). Exit code 1 when it is not.",
    )
    add_option(p, "--steps")
    add_option(p, "--segments")
    add_option(p, "--quiet")
    add_option(p, "--allow-long")
    p.add_argument("--under-loads", action="store_true", help="plan the goal and every "
                   "waypoint on the loaded statics under the scenario's [loads] "
                   "(twin.control.loaded) before playing the path")
    add_record_flags(p)
    add_live_flag(p)


#: Settle steps per waypoint of a played path (measured 26-60 on the shipped scenarios), for
#: the estimate.
STEPS_PER_WAYPOINT = 60


def run(args: argparse.Namespace) -> CommandResult:
    from twin.loop import validate
    from twin.sim.cost import run_seconds
    from twin.spec.scenario import load_scenario

    record = record_options(args)
    sc = load_scenario(args.scenario)
    n = args.segments or sc.twin.segments
    steps = args.steps or sc.path_settings.steps
    # a path of K sub-problems has up to ~2 K waypoints, each a short settle
    check_size("validate", run_seconds(n, 2 * (steps + 1) * STEPS_PER_WAYPOINT),
               f"{steps:,} path steps on a twin of {n:,} segments", "lower --steps or "
               "--segments", allow=args.allow_long, quiet=args.quiet)

    def progress(text: str) -> None:
        if not args.quiet:
            print(f"twin validate: {text}", file=sys.stderr, flush=True)

    live = start_live(args, "validate")
    try:
        res = validate(sc, steps=args.steps, segments=args.segments, under_loads=args.under_loads,
                       record=record, live=live, progress=progress)
    finally:
        if live is not None:
            live.stop()
    data = res.to_dict()
    if res.error is not None:
        return CommandResult(data=data, text=f"twin validate {sc.name}: {res.cause}",
                             exit_code=1)
    ok = res.goal_met and res.objects_met is not False  # a free object off its target fails
    return CommandResult(data=data, text=_text(res), exit_code=0 if ok else 1)


def _clearance(res) -> str:
    if not res.scenario.obstacles:
        return ""
    if not res.path_clear:
        return ", clearance NOT certified"
    return ", certified clear" if res.path_certified else ", waypoints clear"


def _text(res) -> str:
    sc = res.scenario
    lines = [f"twin validate {sc.name} ({sc.arm.name}, N = {res.segments}): "
             f"{res.n_waypoints} waypoints "
             f"({res.path_method}{_clearance(res)})",
             "      s   deviation/L  contacts  settled  tip_twin"]
    for w in res.waypoints:
        lines.append(f"  {w.s:6.3f}  {w.deviation:10.3g}  {w.contacts.count:8d}  "
                     f"{'yes' if w.settled else 'NO':>7}  "
                     f"{np.array2string(np.asarray(w.tip_twin), precision=4)}")
    lines.append(res.cause)
    lines.extend(_object_lines(res.objects))
    if res.recording is not None:
        lines.append(f"recording {res.recording}")
    return "\n".join(lines)


def _object_lines(objects) -> list[str]:
    """One line per free object: where it ended, and against its target when it has one."""
    out = []
    for o in objects:
        at = np.array2string(o.position, precision=4)
        if o.reached is None:
            out.append(f"object {o.name}: ended at {at} (no target)")
        else:
            out.append(f"object {o.name}: ended at {at}, {o.error:.4g} from its target "
                       f"(tolerance {o.tolerance:.4g}): {'REACHED' if o.reached else 'MISSED'}")
    return out

