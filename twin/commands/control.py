"""``twin control SCENARIO.toml (--plant PLANT.toml | --live [HOST:]PORT)``: the closed loop
(:func:`twin.loop.closed_loop.closed_loop`, docs/control.md). Exit 0 when the goal is met, 1
when not (with its cause), 2 for a user error."""

from __future__ import annotations

import argparse
import sys

from twin.commands import CommandResult, add_option, command_parser, parse_floats
from twin.commands._args import input_file, integer, number, output_file
from twin.commands._monte_carlo import estimate_groups
from twin.record.layout import DEFAULT_DIRECTORY, RECORD_DIR_ENV


def register(sub) -> None:
    p = command_parser(
        sub, "control", run, input="scenario",
        help="close the loop: plan under load, command a plant, correct from its measurements",
        description="Quasi-static closed loop (docs/control.md): plan under the scenario's "
        "loads, command the plant, wait for it to settle, measure, correct the command "
        "through the model's exact sensitivity (and re-estimate parameters with --estimate) "
        "until the goal is met within [twin] tolerance or K measurements are spent. Exit 0 "
        "met, 1 not met.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--plant", type=input_file, metavar="PLANT.toml", default=None,
                     help="the physical system: a scenario whose arm, [loads] and obstacles "
                     "are the plant's (its objective is ignored), simulated by --plant-model")
    src.add_argument("--live", metavar="[HOST:]PORT", default=None,
                     help="a real rig: listen on HOST:PORT (default host 127.0.0.1; port 0: "
                     "any free one, printed on stderr) for a rig speaking the line JSON "
                     "protocol of docs/control.md")
    p.add_argument("--plant-model", choices=("twin", "statics"), default="twin",
                   help="--plant: settle it in the MuJoCo twin (default) or solve its loaded "
                   "statics (fast)")
    p.add_argument("--iterations", type=integer(1, 1000), default=6, metavar="K",
                   help="measurements at most (default 6; the first is the open-loop plan's)")
    p.add_argument("--noise", type=number(ge=0.0), default=None, metavar="SIGMA",
                   help="measurement noise, length units: added to a --plant's measurements "
                   "(seeded by --seed), and what the controller assumes (a --live rig's own)")
    p.add_argument("--seed", type=integer(0), default=0, metavar="S",
                   help="seed of the --plant's noise (default 0)")
    p.add_argument("--markers", type=parse_floats, default=None, metavar="Z1,Z2,...",
                   help="also measure markers at these reference arclengths (recorded, and "
                   "used by --estimate)")
    p.add_argument("--estimate", type=estimate_groups, default=(), metavar="PARAMS",
                   help="re-estimate these parameters (extended Kalman filter): young, "
                   "helix_angle, gain, payload, tilt (comma separated)")
    p.add_argument("--estimator", choices=("ekf", "rls"), default="ekf",
                   help="--estimate's filter: extended Kalman filter (default) or recursive "
                   "least squares with exponential forgetting (docs/control.md)")
    p.add_argument("--live-timeout", type=number(gt=0.0), default=120.0, metavar="S",
                   help="--live: seconds to wait for the rig to connect and for each "
                   "measurement (default 120)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--record", metavar="PATH.mcap", default=None, type=output_file(".mcap"),
                   help="write the run to this MCAP (default: control_<scenario>_<time>.mcap "
                   f"in ${RECORD_DIR_ENV} or {DEFAULT_DIRECTORY}/)")
    g.add_argument("--no-record", action="store_true", help="do not record the run")
    add_option(p, "--segments", more_help="; --plant with the twin, and the --trajectory's twin")
    t = p.add_argument_group("playing a trajectory (docs/control.md \"Playing a trajectory\")")
    t.add_argument("--trajectory", choices=("feedforward", "quasi-static"), default=None,
                   help="play an activation trajectory along the path of `twin validate "
                   "--under-loads --duration T` (quasi-static, or the feedforward with its mode "
                   "fitted on the twin, without validate's learning of the command) in closed "
                   "loop on a plant that moves in time (needs --duration), then correct at rest")
    t.add_argument("--duration", type=number(gt=0.0), default=None, metavar="T",
                   help="--trajectory: its motion's duration (the arm's time unit)")
    t.add_argument("--period", type=number(gt=0.0), default=None, metavar="DT",
                   help="--trajectory: the control period (default: the first mode's period "
                   "/ 50)")
    t.add_argument("--integral-gain", type=number(ge=0.0), default=None, metavar="KI",
                   help="--trajectory: integral gain of the tracking (1 / time unit; default "
                   "zeta1 omega1 of the first mode at rest; 0: no feedback during the play)")
    add_option(t, "--steps", more_help="; --trajectory's path")
    add_option(p, "--quiet")


def _plant_source(args, sc):
    """The plant's address or scenario, with every user error of them raised (exit 2) before
    anything is started."""
    from twin.errors import UsageError
    from twin.loop.plant import parse_address
    from twin.spec.scenario import load_scenario

    if args.live is not None:
        return parse_address(args.live)
    psc = load_scenario(args.plant)
    if psc.arm.n_gamma != sc.arm.n_gamma:
        raise UsageError(f"--plant {args.plant}: its arm has {psc.arm.n_gamma} activations, "
                         f"the scenario's {sc.arm.n_gamma}")
    return psc


def _plant(args, sc, source):
    from twin.loop.plant import PROTOCOL, LivePlant, StaticsPlant, TwinPlant

    if args.live is not None:
        host, port = source
        c = sc.constraints
        info = {"n_gamma": sc.arm.n_gamma, "gamma_min": list(c.gamma_min),
                "gamma_max": list(c.gamma_max), "length": sc.arm.length,
                "units": sc.arm.units, "scenario": sc.name}
        plant = LivePlant(host, port, timeout=args.live_timeout, info=info)
        print(f"twin control: waiting for a rig on {plant.address[0]}:{plant.address[1]} "
              f"(protocol {PROTOCOL})", file=sys.stderr, flush=True)
        return plant, f"live {plant.address[0]}:{plant.address[1]}"
    psc = source
    noise = 0.0 if args.noise is None else args.noise
    if args.plant_model == "statics":
        return (StaticsPlant(psc.arm, psc.loads, noise=noise, seed=args.seed),
                f"statics of {args.plant}")
    return (TwinPlant(psc, noise=noise, seed=args.seed, segments=args.segments),
            f"twin of {args.plant}")


def _trajectory(args, sc):
    """The planned trajectory of ``--trajectory`` (:func:`twin.loop.tracking.plan_trajectory`)
    or ``None``; a flag without its partner is a usage error (exit 2)."""
    from twin.errors import UsageError

    if args.trajectory is None:
        for flag, v in (("--duration", args.duration), ("--period", args.period),
                        ("--integral-gain", args.integral_gain), ("--steps", args.steps)):
            if v is not None:
                raise UsageError(f"{flag} is for playing a trajectory: add --trajectory "
                                 "feedforward|quasi-static")
        return None
    if args.duration is None:
        raise UsageError("--trajectory needs --duration T (the motion's duration)")
    from twin.loop.tracking import plan_trajectory

    say = (lambda text: None) if args.quiet or args.json else \
        (lambda text: print(f"twin control: {text}", file=sys.stderr, flush=True))
    return plan_trajectory(sc, args.trajectory, args.duration, segments=args.segments,
                           steps=args.steps, progress=say)


def run(args: argparse.Namespace) -> CommandResult:
    import numpy as np

    from twin.loop.closed_loop import ControlSettings, closed_loop
    from twin.record.control_log import ControlLogger
    from twin.record.run_log import default_recording_path
    from twin.spec.scenario import load_scenario

    sc = load_scenario(args.scenario)
    settings = ControlSettings(iterations=args.iterations, estimate=tuple(args.estimate),
                               estimator=args.estimator,
                               noise=args.noise, markers=tuple(args.markers or ()))
    from contextlib import nullcontext

    from twin.loop.closed_loop import Controller

    planned = _trajectory(args, sc)
    source = _plant_source(args, sc)
    # plans and checks the options before any plant is up
    first = Controller(sc, settings) if planned is None else \
        Controller(sc, settings, gamma0=planned.trajectory.activations[-1])
    play = {} if planned is None else {"trajectory": planned, "period": args.period,
                                       "gain": args.integral_gain}
    if first.certified:
        plant, kind = _plant(args, sc, source)
    else:  # a verdict (exit 1): no plant is started, no rig waited for, nothing sent
        plant = None
        kind = (f"live {args.live}" if args.live is not None else
                f"{args.plant_model} of {args.plant}") + " (not started)"
    path = None
    if not args.no_record:
        import os

        path = args.record or str(default_recording_path(
            "control", sc.name, os.environ.get(RECORD_DIR_ENV) or DEFAULT_DIRECTORY))
    quiet = args.quiet or args.json

    def progress(k, step):
        if not quiet:
            print(f"twin control: measurement {k}: error {step.error:.4g} L, controller "
                  f"{1e3 * step.controller_s:.1f} ms", file=sys.stderr, flush=True)

    logger = ControlLogger(path, plant=kind, command=" ".join(sys.argv[1:])) if path else None
    try:
        with plant if plant is not None else nullcontext():
            if hasattr(plant, "accept"):
                plant.accept()
            res = closed_loop(sc, plant, settings, gamma0=first.planned, logger=logger,
                              progress=progress, controller=first, **play)
            if hasattr(plant, "accept"):
                plant.close({"goal_met": res.goal_met, "gamma": res.gamma.tolist()})
    finally:
        if logger is not None:
            logger.close()
    data = res.to_dict()
    data.update(scenario=sc.name, plant=kind, recording=path)

    def pct(v):
        return "n/a" if v is None else f"{v:.4g} L"

    lines = [f"twin control {sc.name} on the {kind}: {res.iterations} measurement(s), "
             f"open-loop error {pct(res.open_loop_error)}, final {pct(res.error)} "
             f"(tolerance {res.tolerance:g} L)"]
    if res.play is not None:
        pl = res.play
        lines[0] = (f"twin control {sc.name} on the {kind}: {pl.trajectory.method} trajectory "
                    f"in {pl.trajectory.duration:g}, {len(pl.steps)} control periods of "
                    f"{pl.settings.period:.4g} (integral gain {pl.settings.gain:.4g}), largest "
                    f"deviation from the expected tip {pl.max_deviation:.4g} L, error at the "
                    f"end of the play {pct(pl.end_error)}; {res.iterations} measurement(s) at "
                    f"rest, final {pct(res.error)} (tolerance {res.tolerance:g} L)")
    for k, s in enumerate(res.history, 1):
        lines.append(f"  {k}: gamma {np.array2string(s.gamma, precision=5, separator=', ')} "
                     f"error {s.error:.4g} L" + (f" (cut back {s.cut_backs}x)"
                                                 if s.cut_backs else ""))
    if res.estimates:
        lines.append("  estimates: " + ", ".join(f"{k} = {v:.5g}"
                                                 for k, v in res.estimates.items()))
    c = res.controller_s
    if c.size:
        cpu = res.controller_cpu_s
        lines.append(f"  controller work per measurement: max {1e3 * c.max():.1f} ms, "
                     f"mean {1e3 * c.mean():.1f} ms (CPU: max {1e3 * cpu.max():.1f} ms)")
    if res.play is not None:
        lines.append(f"  controller work per control period: CPU max "
                     f"{res.play.to_dict()['controller_cpu_ms_max']:.2f} ms")
    if not res.goal_met:
        lines.append(f"goal NOT met: {res.cause}")
    elif res.play is None:
        lines.append(f"goal MET: measured error {res.error:.4g} L <= {res.threshold:.4g} L")
    else:
        lines.append(f"goal MET: measured error at most {res.play.window_error:.4g} L over the "
                     f"last first period <= {res.threshold:.4g} L, at rest")
    if path:
        lines.append(f"recording {path}")
    return CommandResult(data=data, text="\n".join(lines), exit_code=0 if res.goal_met else 1)
