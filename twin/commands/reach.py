"""``twin reach ARM.toml``: reachability cloud of the activation box and workspace metrics."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from twin.commands import CommandResult, add_option, check_gamma_bounds, command_parser
from twin.commands._args import input_file, integer, number, output_dir, workers
from twin.commands._batch import add_batch_options, batch_executor, chunk_store
from twin.commands._work import Progress, check_size
from twin.errors import UsageError
from twin.spec.defaults import GAMMA_MAX, GAMMA_MIN

CSV_AUTO_MAX = 200_000  # write the CSV by default only up to this many tips
#: Default sample counts: the intrinsic cloud is cheap, a loaded one solves a BVP per sample.
DEFAULT_SAMPLES = 2_000_000
DEFAULT_SAMPLES_LOADED = 20_000
#: More than this fraction of statics failures makes a loaded cloud a failed result (exit 1).
MAX_FAILED_FRACTION = 0.01


def add_box_options(p: argparse.ArgumentParser, samples: int | None) -> None:
    """The sampling options of ``reach`` (``samples=None``: its defaults, which depend on
    ``--under-loads``) and ``compare-arms`` (a fixed default, no loads)."""
    loaded = samples is None
    p.add_argument("--samples", type=integer(1), default=samples, metavar="N",
                   help="number of sampled activations (default "
                   + (f"{samples:,}" if samples else f"{DEFAULT_SAMPLES:,}, "
                      f"{DEFAULT_SAMPLES_LOADED:,} with --under-loads") + ")")
    p.add_argument("--gamma-min", type=number(), default=GAMMA_MIN,
                   metavar="G", help="lower activation bound (default: the paper's -8; write "
                   "--gamma-min=-8)")
    p.add_argument("--gamma-max", type=number(), default=GAMMA_MAX,
                   metavar="G", help="upper activation bound (default 0)")
    p.add_argument("--method", choices=("sobol", "uniform"), default="sobol",
                   help="scrambled Sobol (default) or i.i.d. uniform sampling")
    p.add_argument("--seed", type=integer(0), default=0, help="sampling seed (default 0)")
    p.add_argument("--workers", type=workers, default=None, metavar="N",
                   help="worker processes (default 1" + ("; 2 with --under-loads)" if loaded
                                                         else ")"))
    p.add_argument("--chunk", type=integer(1), default=None, metavar="N",
                   help="samples per task (default 65536" + ("; 256 with --under-loads)"
                                                              if loaded else ")"))
    p.add_argument("--voxel", type=number(gt=0.0), default=None, metavar="H",
                   help="voxel edge of the volume estimate (default L/50)")
    p.add_argument("--out", type=output_dir, default="reach_out", metavar="DIR",
                   help="output directory (default ./reach_out)")
    add_batch_options(p)
    add_option(p, "--quiet")
    add_option(p, "--allow-long")


def register(sub) -> None:
    p = command_parser(
        sub, "reach", run, input="arm",
        help="reachability cloud (tip positions of sampled activations) and workspace metrics",
        description="Sample the activation box, drop non-physical activations (zeta_hat <= 0), "
        "compute the tip of each (intrinsic shape, or the loaded equilibrium with "
        "--under-loads) and report workspace metrics; writes DIR/<arm>_reach.npz, a CSV and "
        "DIR/<arm>_reach.png.",
    )
    add_box_options(p, None)
    p.add_argument("--under-loads", metavar="SCENARIO", type=input_file,
                   help="scenario TOML whose [loads] (gravity, density, tip_mass, tip_force, "
                        "tip_moment) act on the arm: one statics solve per sample")
    p.add_argument("--csv", choices=("auto", "yes", "no"), default="auto",
                   help=f"write a CSV too (auto: only up to {CSV_AUTO_MAX:,} tips)")
    p.add_argument("--color-by", default="zeta_hat", metavar="zeta_hat|gamma_J",
                   help="colour of the figure's points (default zeta_hat)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")


def check_box(args, arm) -> None:
    """The box options that need the arm or each other, before any work."""
    check_gamma_bounds(args)
    h = getattr(args, "voxel", None)
    if h is not None and not arm.length * 1e-6 <= h <= arm.length:
        # above L one voxel holds the whole workspace; below L/1e6 the voxel indices of a
        # tip leave int64 for a stretched arm, and no cloud has the samples to fill them
        raise UsageError(f"--voxel {h:g}: expected an edge between L/1e6 and L = "
                         f"{arm.length:g} (arm {arm.name!r}; default L/50)")
    color = getattr(args, "color_by", "zeta_hat")
    if color != "zeta_hat":
        j = color.removeprefix("gamma_")
        if not (color.startswith("gamma_") and j.isdigit() and int(j) < arm.n_gamma):
            raise UsageError(f"--color-by: got {color!r}, expected zeta_hat or gamma_J with "
                             f"J in 0..{arm.n_gamma - 1} (arm {arm.name!r} has {arm.n_gamma} "
                             "sectors)")


def _estimate(arm, samples: int, workers: int, loads) -> float:
    """Seconds for ``samples`` from timing a few in this process (the first call's imports and
    caches excluded by a warm-up sample)."""
    import numpy as np

    from twin.analysis.reach import reach_cloud

    probe = 8 if loads is not None else 512
    rng = np.random.default_rng(0)
    gamma = rng.uniform(GAMMA_MIN / 2, 0.0, (probe + 1, arm.n_gamma))
    reach_cloud(arm, 1, gamma=gamma[:1], loads=loads)
    t0 = time.perf_counter()
    reach_cloud(arm, probe, gamma=gamma[1:], loads=loads)
    return (time.perf_counter() - t0) / probe * samples / workers


def batch_workers(args, loads) -> int:
    """Workers of the run: ``N`` of ``--scheduler local:N``, else ``--workers`` (default 1; 2
    under loads). A remote cluster's size is its own: the estimate assumes ``--workers``."""
    sched = getattr(args, "scheduler", None)
    if sched is not None and sched.startswith("local:"):
        return int(sched.removeprefix("local:"))
    return args.workers if args.workers is not None else (2 if loads is not None else 1)


def compute_cloud(args, arm, loads=None, label="reach", executor=None):
    """Shared by ``reach`` and ``compare-arms``: the cloud for the box options in ``args``,
    after the size check (estimate from a timed probe), on ``executor`` (default: the one
    of ``--workers`` / ``--scheduler``, opened here)."""
    from twin.analysis.reach import reach_cloud

    workers = batch_workers(args, loads)
    samples = args.samples or (DEFAULT_SAMPLES_LOADED if loads is not None else DEFAULT_SAMPLES)
    check_size(label, _estimate(arm, samples, workers, loads), f"{samples:,} samples of "
               f"{arm.name}" + (" under loads" if loads is not None else ""),
               "lower --samples", allow=args.allow_long, quiet=args.quiet)
    kw = dict(gamma_min=args.gamma_min, gamma_max=args.gamma_max, method=args.method,
              seed=args.seed, chunk=args.chunk, loads=loads, store=chunk_store(args),
              progress=Progress(label, arm.name, "samples", args.quiet))
    if executor is not None:
        return reach_cloud(arm, samples, executor=executor, **kw), workers
    with batch_executor(args, workers) as ex:
        return reach_cloud(arm, samples, executor=ex, **kw), workers


def run(args: argparse.Namespace) -> CommandResult:
    from twin.analysis.reach import save_cloud, workspace_metrics
    from twin.spec.arm import load_arm
    from twin.spec.scenario import load_scenario

    arm = load_arm(args.arm)
    check_box(args, arm)
    loads = load_scenario(args.under_loads).loads if args.under_loads else None
    cloud, workers = compute_cloud(args, arm, loads)
    summary = (f"arm {arm.name}: {cloud.count:,} tips of {cloud.requested:,} samples "
               f"({cloud.rejected:,} rejected: zeta_hat <= 0"
               + (f"; {cloud.failed:,} statics failures" if cloud.failed else "") + ")"
               + (" under loads" if loads is not None else "")
               + f" in {cloud.time_s:.2f} s on {workers} worker(s)")
    if cloud.count == 0:
        data = {"count": 0, "requested": cloud.requested, "rejected": cloud.rejected,
                "failed": cloud.failed, "time_s": cloud.time_s, "cloud": None}
        return CommandResult(data=data, exit_code=1, text=summary + "\nno tips: nothing "
                             "written (every sample was rejected or failed)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{arm.name}_reach" + ("_loaded" if loads is not None else "")
    write_csv = args.csv == "yes" or (args.csv == "auto" and cloud.count <= CSV_AUTO_MAX)
    csv = out / f"{stem}.csv" if write_csv else None
    npz = save_cloud(cloud, out / f"{stem}.npz", csv=csv)
    metrics = workspace_metrics(cloud, arm, voxel=args.voxel)
    data = {"cloud": str(npz), "csv": str(csv) if csv else None, "count": cloud.count,
            "time_s": cloud.time_s, "workers": workers, "scheduler": args.scheduler,
            "samples_per_s": cloud.requested / cloud.time_s if cloud.time_s > 0 else None,
            "method": cloud.method, "seed": cloud.seed, "gamma_min": cloud.gamma_min,
            "gamma_max": cloud.gamma_max, "under_loads": args.under_loads, **metrics}
    if not args.no_plot:
        from twin.viz.reach import plot_cloud

        data["plot"] = str(plot_cloud(cloud, out / f"{stem}.png", color_by=args.color_by))
    failed = cloud.failed > MAX_FAILED_FRACTION * cloud.requested
    data["failed"] = cloud.failed
    text = "\n".join([
        summary,
        format_metrics(metrics),
        f"cloud: {npz}" + (f"\ncsv: {csv}" if csv else "")
        + (f"\nfigure: {data['plot']}" if "plot" in data else ""),
    ])
    if failed:
        text += (f"\nFAILED: {cloud.failed:,} of {cloud.requested:,} statics solves failed "
                 f"(more than {MAX_FAILED_FRACTION:.0%}); the cloud misses those samples")
    return CommandResult(data=data, text=text, exit_code=1 if failed else 0)


def _g(v, fmt=".4g") -> str:
    return "n/a" if v is None else format(v, fmt)


def format_metrics(m: dict) -> str:
    L = m["length"]
    return "\n".join([
        f"  volume {m['volume']:.6g} (voxel {m['voxel']:.4g} = L/{L / m['voxel']:.4g}, "
        f"{m['voxels']:,} voxels), ball fraction {m['ball_fraction']:.4f}; "
        f"from half the samples {m['volume_half_samples']:.6g}",
        "  reach " + ", ".join(f"{s}{a} {_g(m[f'reach_{s}{a}'])}" for a in "xyz" for s in "+-"),
        f"  max distance {_g(m['max_distance'], '.6g')} (L = {L:g})",
    ])
