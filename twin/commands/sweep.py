"""``twin sweep DESIGN.toml``: score every design of a design file on reach and goals
(:func:`twin.analysis.sweep.sweep`); one row per design to CSV or Parquet, and a figure."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from twin.commands import CommandResult, add_option, command_parser
from twin.commands._args import input_file, output_file, workers
from twin.commands._batch import add_batch_options, batch_executor, chunk_store
from twin.commands._work import Progress, check_size, check_starts
from twin.errors import UsageError


def register(sub) -> None:
    p = command_parser(
        sub, "sweep", run,
        help="design sweep: score variants of an arm (reach metrics, goals, under load)",
        description="Read a design file (docs/sweeps.md: a base arm, parameters varied on a "
        "grid or by Sobol sampling, and the tasks), evaluate every design (one chunk each, on "
        "a local pool or a Dask cluster; finished designs are kept in the chunk directory, so "
        "a rerun resumes), write one row per design and a figure of each key score against "
        "each parameter.",
    )
    p.add_argument("design", type=input_file, help="design file (TOML, docs/sweeps.md)")
    p.add_argument("--out", type=output_file(), default=None, metavar="TABLE.csv|.parquet",
                   help="the table (default sweep_out/<design>.csv; .parquet needs pyarrow)")
    p.add_argument("--workers", type=workers, default=1, metavar="N",
                   help="local worker processes (default 1)")
    add_batch_options(p, "finished designs go here and are read back on a rerun (default: "
                      "<out>_chunks next to the table)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    add_option(p, "--quiet")
    add_option(p, "--allow-long")


def _out(args, name: str) -> Path:
    out = Path(args.out) if args.out else Path("sweep_out") / f"{name}.csv"
    if out.suffix not in (".csv", ".parquet"):
        raise UsageError(f"--out {out}: expected a .csv or .parquet file")
    if out.suffix == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise UsageError(f"--out {out}: Parquet needs pyarrow (pip install -e "
                             "'.[parquet]'), or write a .csv") from None
    return out


def _estimate(design, chunks, store) -> tuple[float, int]:
    """``(seconds for the designs not yet computed, probe designs computed here)``.

    Probes, kept in the chunk directory: design 0 warms up (its first run is mostly imports
    and caches: 3.4 s of a 0.4 s design), then the middle and the last design are timed. A
    grid's cost is interpolated between them geometrically in the design index, and taken as
    the middle's below it (the gravity sweep's designs grow from 4.5 s to 58 s: the old probe
    of design 0 alone was 3.5x short); a Sobol set's designs are in no order: the probes'
    mean. Measured on the shipped designs (docs/sweeps.md): within 2x of the run."""
    import numpy as np

    from twin.analysis.sweep import evaluate_design
    from twin.batch import run_chunks

    n = len(chunks)
    probed, times = 0, {}
    for i in sorted({0, n // 2, n - 1}):
        hits, t0 = store.hits, time.perf_counter()
        run_chunks(evaluate_design, chunks[i:i + 1], store=store)
        if store.hits == hits:  # computed here, not read back: its time is a measurement
            probed += 1
            if i > 0:
                times[i] = max(time.perf_counter() - t0, 1e-6)
    if not times:
        per = [0.0] * n  # only design 0 (or everything was read back): nothing to measure
    elif design.method != "grid" or len(times) < 2:
        per = [float(np.mean(list(times.values())))] * n
    else:
        (i1, t1), (i2, t2) = sorted(times.items())
        rate = np.log(t2 / t1) / (i2 - i1)  # log-linear in the index, through both probes,
        # and below the middle as the middle (a grid's cost may fall there, or rise again)
        per = list(t1 * np.exp(rate * np.maximum(np.arange(n) - i1, 0)))
    left = [i for i in range(n) if not store.path(store.key(evaluate_design, chunks[i]))
            .is_file()]
    return float(sum(per[i] for i in left)), probed


def run(args: argparse.Namespace) -> CommandResult:
    from twin.analysis.sweep import sweep, sweep_chunks, write_table
    from twin.spec.design import load_design
    from twin.spec.scenario import load_scenario

    design = load_design(args.design)
    out = _out(args, design.name)
    for g in design.goals:  # every design plans each goal from these starts: before any work
        starts = g.starts if g.starts is not None else load_scenario(g.scenario).solver.starts
        check_starts("sweep", starts, design.arm.n_gamma, allow=args.allow_long,
                     quiet=args.quiet)
    points, chunks = sweep_chunks(design)  # every design's arm checked before any work
    store = chunk_store(args, out.with_name(f"{out.stem}_chunks"))
    workers = (int(args.scheduler.removeprefix("local:")) if args.scheduler
               and args.scheduler.startswith("local:") else args.workers)
    estimate, probed = _estimate(design, chunks, store)
    check_size("sweep", estimate / workers, f"{len(chunks)} designs of {design.name}",
               "use fewer designs or samples", allow=args.allow_long, quiet=args.quiet)
    with batch_executor(args, args.workers) as ex:
        res = sweep(design, executor=ex, store=store,
                    progress=Progress("sweep", design.name, "designs", args.quiet))
    table = write_table(res, out)
    computed = res.computed + probed  # the probe's designs, if computed, were read back
    data = {**res.to_dict(), "computed": computed, "table": str(table),
            "chunk_dir": str(store.directory), "workers": workers, "scheduler": args.scheduler}
    if not args.no_plot:
        from twin.viz.sweep import plot_sweep

        data["plot"] = str(plot_sweep(res, out.with_suffix(".png")))
    lines = [f"sweep {design.name}: {len(points)} designs of {design.arm.name} "
             f"({design.method}; {', '.join(res.parameters)}), {computed} computed, "
             f"{len(points) - computed} read back, {res.time_s:.2f} s"]
    for c, b in data["best"].items():
        where = ", ".join(f"{k} = {v:.4g}" for k, v in b.items() if k not in ("design",
                                                                                "value"))
        lines.append(f"  best {c}: {b['value']:.4g} at design {b['design']} ({where})")
    for c, row in data["rank_correlation"].items():
        lines.append(f"  rank correlation of {c}: " + ", ".join(
            f"{p} {'n/a' if r is None else format(r, '+.2f')}" for p, r in row.items()))
    lines.append(f"table: {table}" + (f"\nfigure: {data['plot']}" if "plot" in data else ""))
    return CommandResult(data=data, text="\n".join(lines))
