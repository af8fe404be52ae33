"""``twin validate SCENARIO.toml``: is the solved goal met on the twin, under load?
(:func:`twin.loop.validate`; exit code 1 when it is not, or the twin went unstable.)"""

from __future__ import annotations

import argparse
import sys
import time

from twin.commands import (
    CommandResult,
    add_option,
    add_record_flags,
    command_parser,
    record_options,
)
from twin.commands._host import say_host_options
from twin.commands._live import add_live_flag, start_live
from twin.commands._monte_carlo import add_monte_carlo_options, run_monte_carlo
from twin.commands._work import SECONDS_PER_START, check_size, check_starts
from twin.commands._work import duration as duration_text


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
    _add_dynamic_flags(p)
    add_record_flags(p)
    add_monte_carlo_options(p)
    add_live_flag(p)


def _add_dynamic_flags(p) -> None:
    """``--duration`` and ``--max-speed`` (twin.loop.dynamic; docs/physics.md Sec. 11)."""
    from twin.commands._args import number

    p.add_argument("--duration", type=number(gt=0.0), default=None, metavar="T",
                   help="also play the path in T of simulated time (the arm's time unit: s for "
                   "an SI arm) with the material's damping (arm retardation_time) and report "
                   "per waypoint the dynamic deviation from the quasi-static pose; exit 1 if "
                   "it exceeds [twin] tolerance")
    p.add_argument("--max-speed", action="store_true", help="also find the shortest duration "
                   "at which the whole path stays within [twin] tolerance (bisection on T, "
                   "resolution 5%%); exit 1 if no bracket is found")
    p.add_argument("--feedforward", action="store_true", help="with --duration/--max-speed: "
                   "play a feedforward activation trajectory that compensates the arm's first "
                   "mode (inertia, damping, drag, payload), its command then learned on the "
                   "twin, so that it follows the path's poses in time and ends at rest at the "
                   "goal (docs/physics.md Sec. 11.1-11.2; 35 timed plays per trial)")


#: One sub-problem of the quasi-static path (warm-started solve and its checks): measured
#: 0.06 s on the default scenario (8 sub-problems in 0.5 s, 2-core machine), for the estimate.
SECONDS_PER_PATH_STEP = 0.06
#: Settle steps per waypoint of a played path (measured 26-60 on the shipped scenarios), for
#: the estimate.
STEPS_PER_WAYPOINT = 60


def run(args: argparse.Namespace) -> CommandResult:
    from twin.loop import validate
    from twin.sim.cost import run_seconds
    from twin.spec.scenario import load_scenario

    if args.monte_carlo is not None:
        return run_monte_carlo(args)
    if args.in_twin:
        from twin.errors import UsageError

        raise UsageError("--in-twin needs --monte-carlo K (without it validate plays the "
                         "plan in the twin anyway)")
    if args.closed_loop:
        from twin.errors import UsageError

        raise UsageError("--closed-loop needs --monte-carlo K (twin control runs the loop "
                         "on one plant)")
    record = record_options(args)
    sc = load_scenario(args.scenario)
    n = args.segments or sc.twin.segments
    steps = args.steps or sc.path_settings.steps
    # a path of K sub-problems has up to ~2 K waypoints, each a short settle
    estimate = run_seconds(n, 2 * (steps + 1) * STEPS_PER_WAYPOINT)
    check_size("validate", estimate, f"{steps:,} path steps on a twin of {n:,} segments",
               "lower --steps or --segments", allow=args.allow_long, quiet=args.quiet)
    check_starts("validate", sc.solver.starts, sc.arm.n_gamma, allow=args.allow_long,
                 quiet=args.quiet)
    # the whole run: the multistart, the path's sub-problems, the play
    estimate += sc.solver.starts * SECONDS_PER_START + steps * SECONDS_PER_PATH_STEP
    t0 = time.perf_counter()

    def progress(text: str) -> None:
        # every line says how far the run is against its up-front estimate
        if not args.quiet:
            spent = time.perf_counter() - t0
            left = estimate - spent
            print(f"twin validate: {text} [{duration_text(spent)} elapsed, "
                  + (f"~{duration_text(left)} left (estimate)]" if left > 0 else
                     "over the estimate]"), file=sys.stderr, flush=True)

    duration, want_max = getattr(args, "duration", None), getattr(args, "max_speed", False)
    if getattr(args, "feedforward", False) and duration is None and not want_max:
        from twin.errors import UsageError

        raise UsageError("--feedforward needs --duration T or --max-speed")
    if duration is not None or want_max:
        _check_dynamic_size(args, sc, n, steps, duration, want_max)
    live = start_live(args, "validate")
    try:
        res = validate(sc, steps=args.steps, segments=args.segments, under_loads=args.under_loads,
                       record=record, live=live, progress=progress, duration=duration,
                       max_speed=want_max, feedforward=getattr(args, "feedforward", False))
    finally:
        if live is not None:
            live.stop()
    data = res.to_dict()
    say_host_options("validate", res.host_options)
    if res.error is not None:
        return CommandResult(data=data, text=f"twin validate {sc.name}: {res.cause}",
                             exit_code=1)
    # a timed play beyond the tolerance or a free object off its target fails too
    ok = res.goal_met and res.dynamic_ok and res.objects_met is not False
    return CommandResult(data=data, text=_text(res) + _dynamic_text(res),
                         exit_code=0 if ok else 1)


#: Timed plays a --max-speed search runs (measured 7-12), for the estimate.
MAX_SPEED_RUNS = 12


def _check_dynamic_size(args, sc, n: int, steps: int, duration, want_max: bool) -> None:
    """User errors (no retardation time) and the size of the timed plays, before any work."""
    import math

    from twin.loop.dynamic import STOP_PERIODS
    from twin.loop.trajectory import feedforward_plays
    from twin.loop.validate import check_dynamic
    from twin.sim.cost import run_seconds
    from twin.sim.params import params_from_scenario, physical_timestep, time_scale

    check_dynamic(sc, duration, want_max)
    params = params_from_scenario(sc, n_segments=n)
    h, T1 = physical_timestep(sc.arm, params), 2 * math.pi * time_scale(sc.arm, params)
    # a feedforward trial is many plays: the mode fits and the command's learning on the twin
    plays = feedforward_plays() if getattr(args, "feedforward", False) else 1
    total = plays * ((duration or 0.0) + STOP_PERIODS * T1)
    if want_max:  # each trial: up to (K - 1) first periods, K ~ 2 (steps + 1) waypoints
        total += MAX_SPEED_RUNS * plays * (2 * (steps + 1) * T1 + STOP_PERIODS * T1)
    check_size("validate", run_seconds(n, int(total / h)), f"the timed plays ({int(total / h):,} "
               f"steps of {h:.3g})", "shorten --duration or lower --steps/--segments",
               allow=args.allow_long, quiet=args.quiet)


def _dynamic_text(res) -> str:
    """The timed play and the max-speed search, for the human summary."""
    lines = []
    d = res.dynamic
    if d is not None:
        lines += [f"played in {d.duration:g} {d.time_unit} (physical damping, retardation time "
                  f"{d.retardation_time:g}, timestep {d.timestep:.3g}, {d.steps} steps):",
                  "      s      time   dyn. deviation/L"]
        lines += [f"  {w.s:6.3f}  {w.time:8.4g}  {w.deviation:10.3g}" for w in d.waypoints]
        lines.append(f"largest deviation {d.max_deviation:.3g} L (after the stop "
                     f"{d.stop_deviation:.3g} L), tolerance {d.tolerance:g} L: "
                     + ("within" if d.within_tolerance else "EXCEEDED"))
        if d.method != "quasi_static" or not d.ok:
            lines.append(f"{d.method.replace('_', '-')}: residual ringing {d.residual:.3g} L ("
                         + ("at rest" if d.at_rest else "NOT at rest") + "), activation "
                         + ("within" if d.trajectory.within_bounds else "PAST") + " its bounds")
    if res.max_speed is not None:
        lines.append(f"max speed: {res.max_speed.cause}")
    return "".join("\n" + x for x in lines)


def _clearance(res) -> str:
    if not res.scenario.obstacles:
        return ""
    if not res.path_clear:
        return ", clearance NOT certified"
    return ", certified clear" if res.path_certified else ", waypoints clear"


def _text(res) -> str:
    import numpy as np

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
    import numpy as np

    out = []
    for o in objects:
        at = np.array2string(o.position, precision=4)
        if o.reached is None:
            out.append(f"object {o.name}: ended at {at} (no target)")
        else:
            out.append(f"object {o.name}: ended at {at}, {o.error:.4g} from its target "
                       f"(tolerance {o.tolerance:.4g}): {'REACHED' if o.reached else 'MISSED'}")
    return out

