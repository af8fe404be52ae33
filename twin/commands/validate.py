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
    at_least,
    command_parser,
    record_options,
)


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
    p.add_argument("--under-loads", action="store_true", help="plan the goal and every "
                   "waypoint on the loaded statics under the scenario's [loads] "
                   "(twin.control.loaded) before playing the path")
    add_record_flags(p)


def run(args: argparse.Namespace) -> CommandResult:
    from twin.loop import validate
    from twin.spec.scenario import load_scenario

    at_least(args.steps, "--steps", 1)
    at_least(args.segments, "--segments", 2)
    record = record_options(args)
    sc = load_scenario(args.scenario)

    def progress(text: str) -> None:
        if not args.quiet:
            print(f"twin validate: {text}", file=sys.stderr, flush=True)

    res = validate(sc, steps=args.steps, segments=args.segments, under_loads=args.under_loads,
                   record=record, progress=progress)
    data = res.to_dict()
    if res.error is not None:
        return CommandResult(data=data, text=f"twin validate {sc.name}: {res.error}",
                             exit_code=1)
    return CommandResult(data=data, text=_text(res), exit_code=0 if res.goal_met else 1)


def _text(res) -> str:
    sc = res.scenario
    lines = [f"twin validate {sc.name} ({sc.arm.name}, N = {res.segments}): "
             f"{res.n_waypoints} waypoints "
             f"({res.path_method}{', certified clear' if res.path_clear else ''})",
             "      s   deviation/L  contacts  settled  tip_twin"]
    for w in res.waypoints:
        lines.append(f"  {w.s:6.3f}  {w.deviation:10.3g}  {w.contacts.count:8d}  "
                     f"{'yes' if w.settled else 'NO':>7}  "
                     f"{np.array2string(np.asarray(w.tip_twin), precision=4)}")
    err = "n/a" if res.tip_error is None else f"{res.tip_error:.4g} L"
    lines.append(f"goal {'MET' if res.goal_met else 'NOT met'} under load: error {err}, "
                 f"tolerance {res.tolerance:g} L")
    if res.recording is not None:
        lines.append(f"recording {res.recording}")
    return "\n".join(lines)
