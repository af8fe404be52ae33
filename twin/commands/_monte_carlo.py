"""``twin validate SCENARIO.toml --monte-carlo K``: the plan checked on K perturbed arms
(:func:`twin.analysis.monte_carlo.monte_carlo`); exit 1 unless it is robust."""

from __future__ import annotations

import argparse

from twin.commands import CommandResult
from twin.commands._args import integer, workers
from twin.commands._batch import add_batch_options, batch_executor, chunk_store
from twin.commands._work import Progress, check_size, check_starts


def add_monte_carlo_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--monte-carlo", type=integer(1), default=None, metavar="K",
                   help="instead of playing the path on the twin, check the planned "
                   "activations on the loaded statics of K arms perturbed as the scenario's "
                   "[monte_carlo] table says (docs/sweeps.md); exit 1 unless robust")
    p.add_argument("--in-twin", action="store_true",
                   help="--monte-carlo: settle each perturbed arm in the MuJoCo twin (batch "
                   "settles, [twin] segments or --segments) instead of solving its loaded "
                   "statics; same summary fields, measured on the twin (docs/sweeps.md)")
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


def run_monte_carlo(args: argparse.Namespace) -> CommandResult:
    import time

    import numpy as np

    from twin.analysis.monte_carlo import monte_carlo, plan, sample_errors, twin_errors
    from twin.spec.scenario import load_scenario

    sc = load_scenario(args.scenario)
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
    if in_twin:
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
                                 segments=segments,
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
    data = {"scenario": sc.name, "arm": sc.arm.name, "monte_carlo": mc, "workers": workers,
            "scheduler": args.scheduler, "time_s": res.time_s, "goal_met": None,
            "verdict": "robust" if res.robust else "not_robust"}
    if args.record is not None:
        data["recording"] = _record(args.record, res, mc, text)
        text += f"\nrecording {data['recording']}"
    return CommandResult(data=data, text=text, exit_code=0 if res.robust else 1)


__all__ = ["add_monte_carlo_options", "run_monte_carlo"]
