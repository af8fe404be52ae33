"""``twin validate SCENARIO.toml --monte-carlo K``: the plan checked on K perturbed arms
(:func:`twin.analysis.monte_carlo.monte_carlo`); exit 1 unless it is robust."""

from __future__ import annotations

import argparse

from twin.commands import CommandResult
from twin.commands._args import integer, number, workers
from twin.commands._batch import add_batch_options, batch_executor, chunk_store
from twin.commands._work import Progress, check_size, check_starts


def estimate_groups(text: str) -> tuple[str, ...]:
    """``--estimate young,gain``: groups of :data:`twin.loop.closed_loop.ESTIMATE_GROUPS`."""
    from twin.loop.closed_loop import ESTIMATE_GROUPS

    out = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [t for t in out if t not in ESTIMATE_GROUPS]
    if bad or not out:
        raise argparse.ArgumentTypeError(
            f"got {text!r}, expected one or more of {', '.join(ESTIMATE_GROUPS)}, comma "
            "separated")
    return out


def add_monte_carlo_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--monte-carlo", type=integer(1), default=None, metavar="K",
                   help="instead of playing the path on the twin, check the planned "
                   "activations on the loaded statics of K arms perturbed as the scenario's "
                   "[monte_carlo] table says (docs/sweeps.md); exit 1 unless robust")
    p.add_argument("--in-twin", action="store_true",
                   help="--monte-carlo: settle each perturbed arm in the MuJoCo twin (batch "
                   "settles, [twin] segments or --segments) instead of solving its loaded "
                   "statics; same summary fields, measured on the twin (docs/sweeps.md)")
    p.add_argument("--closed-loop", action="store_true",
                   help="--monte-carlo: run the closed loop of twin control on each perturbed "
                   "arm (its loaded statics as the plant, or its twin with --in-twin; "
                   "docs/control.md) instead of the open-loop plan alone; P(goal met) by "
                   "number of measurements")
    p.add_argument("--iterations", type=integer(1, 1000), default=6, metavar="K",
                   help="--closed-loop: measurements at most per sample (default 6)")
    p.add_argument("--noise", type=number(ge=0.0), default=0.0, metavar="SIGMA",
                   help="--closed-loop: measurement noise, length units (default 0; seeded "
                   "by the sample)")
    p.add_argument("--estimate", type=estimate_groups, default=(), metavar="PARAMS",
                   help="--closed-loop: re-estimate these parameters (young, helix_angle, "
                   "gain, payload, tilt)")
    p.add_argument("--seed", type=integer(0), default=None, metavar="S",
                   help="--monte-carlo: seed of the draws (default [monte_carlo] seed)")
    p.add_argument("--workers", type=workers, default=1, metavar="N",
                   help="--monte-carlo: local worker processes (default 1)")
    add_batch_options(p)


def _record(path: str, res, data: dict, text: str) -> str:
    """The summary as an MCAP: metadata ``twin.monte_carlo`` (each value JSON-encoded) and
    its verdict on ``/log``."""
    from pathlib import Path

    from twin.record.metadata import encode_metadata
    from twin.record.writer import Recorder

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with Recorder(path) as rec:
        rec.add_metadata("twin.monte_carlo", {k: encode_metadata(v) for k, v in data.items()})
        rec.log("info" if res.robust else "warning", text, 0)
    return path


def _loop_text(args, res, cl: dict) -> str:
    """The closed loop's lines of the summary: P(goal met) by number of measurements."""
    return "\n".join(
        [f"  closed loop ({args.iterations} measurements at most, noise {args.noise:g}, "
         f"estimating {', '.join(args.estimate) or 'nothing'}): the loop said met in "
         f"{cl['loop_met']}/{res.samples}, confirmed on the noise-free plant in "
         f"{res.met}; {cl['measurements_mean']:.2f} measurements on average; controller "
         f"work per measurement median {cl['controller_ms_median']:.1f} ms, max "
         f"{cl['controller_ms_max']:.1f} ms (CPU {cl['controller_cpu_ms_median']:.1f} / "
         f"{cl['controller_cpu_ms_max']:.1f} ms)"]
        + [f"    within {b['measurements']} measurement(s): P = {b['probability']:.3f} "
           f"[{b['ci_low']:.3f}, {b['ci_high']:.3f}]" for b in cl["by_measurements"]])


def run_monte_carlo(args: argparse.Namespace) -> CommandResult:
    import time

    import numpy as np

    from twin.analysis.monte_carlo import (
        loop_errors,
        monte_carlo,
        plan,
        sample_errors,
        twin_errors,
    )
    from twin.loop.closed_loop import ControlSettings
    from twin.spec.scenario import load_scenario

    sc = load_scenario(args.scenario)
    loop = None
    if args.closed_loop:
        loop = ControlSettings(iterations=args.iterations, estimate=tuple(args.estimate),
                               noise=args.noise)
    check_starts("validate", sc.solver.starts, sc.arm.n_gamma, allow=args.allow_long,
                 quiet=args.quiet)
    workers = (int(args.scheduler.removeprefix("local:")) if args.scheduler
               and args.scheduler.startswith("local:") else args.workers)
    gamma = plan(sc, args.under_loads)
    in_twin = bool(getattr(args, "in_twin", False))
    segments = getattr(args, "segments", None)
    t0 = time.perf_counter()  # one sample (the nominal one) for the estimate
    nom = (np.array([sc.loads.tip_mass]), np.ones((1, len(sc.arm.rings))),
           np.ones((1, sc.arm.n_gamma)), np.array([sc.loads.gravity], dtype=float))
    if loop is not None:
        loop_errors(sc, gamma, *nom, np.zeros(1, int), loop, args.noise, 0, in_twin, segments)
    elif in_twin:
        twin_errors(sc, gamma, *nom, segments=segments)
    else:
        sample_errors(sc, gamma, *nom)
    check_size("validate", (time.perf_counter() - t0) * args.monte_carlo / workers,
               f"--monte-carlo {args.monte_carlo:,} of {sc.name}", "lower --monte-carlo",
               allow=args.allow_long, quiet=args.quiet)
    with batch_executor(args, args.workers) as ex:
        res, draws = monte_carlo(sc, args.monte_carlo, seed=args.seed, gamma=gamma,
                                 under_loads=args.under_loads, executor=ex,
                                 store=chunk_store(args), in_twin=in_twin,
                                 segments=segments, closed_loop=loop, noise=args.noise,
                                 progress=Progress("validate", f"{sc.name} Monte Carlo",
                                                   "samples", args.quiet))
    mc = res.to_dict(draws)
    q = mc["tip_error"]

    def g(v):
        return "n/a" if v is None else f"{v:.4g}"

    lo, hi = mc["ci_low"], mc["ci_high"]
    verdict = (f"ROBUST: P(goal met) >= {mc['required_probability']:g} at "
               f"{mc['confidence']:.0%} confidence" if res.robust else
               f"NOT robust: the {mc['confidence']:.0%} lower bound {lo:.3f} is below "
               f"{mc['required_probability']:g}")
    text = "\n".join([
        f"twin validate {sc.name} --monte-carlo {res.samples} (seed {res.seed}; plan "
        f"{'under loads' if res.planned_under_loads else 'intrinsic'}; measured on the "
        f"{'twin' if in_twin else 'loaded statics'}, nominal error "
        f"{g(res.nominal_error)} L): goal met in {res.met}/{res.samples} samples, "
        f"P = {res.probability:.3f} [{lo:.3f}, {hi:.3f}]",
        f"  tip error / L: median {g(q['q50'])}, 5-95% {g(q['q05'])}-{g(q['q95'])}, worst "
        f"{g(q['max'])} (sample {mc['worst']['sample']}); {res.failed} "
        f"{'not settled' if in_twin else 'without equilibrium'}; "
        f"tolerance {res.tolerance:g} L",
        f"  {verdict}"])
    if loop is not None:
        text += "\n" + _loop_text(args, res, mc["closed_loop"])
    data = {"scenario": sc.name, "arm": sc.arm.name, "monte_carlo": mc, "workers": workers,
            "scheduler": args.scheduler, "time_s": res.time_s, "goal_met": None,
            "verdict": "robust" if res.robust else "not_robust"}
    if args.record is not None:
        data["recording"] = _record(args.record, res, mc, text)
        text += f"\nrecording {data['recording']}"
    return CommandResult(data=data, text=text, exit_code=0 if res.robust else 1)


__all__ = ["add_monte_carlo_options", "run_monte_carlo"]
