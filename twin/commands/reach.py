"""``twin reach ARM.toml``: reachability cloud of the activation box and workspace metrics."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from twin.commands import CommandResult, add_option, at_least, command_parser
from twin.spec.arm import load_arm
from twin.spec.scenario import Constraints

CSV_AUTO_MAX = 200_000  # write the CSV by default only up to this many tips


def add_box_options(p: argparse.ArgumentParser, samples: int) -> None:
    p.add_argument("--samples", type=int, default=samples, metavar="N",
                   help=f"number of sampled activations (default {samples})")
    p.add_argument("--gamma-min", type=float, default=Constraints.DEFAULT_GAMMA_MIN,
                   metavar="G", help="lower activation bound (default: the paper's -8; write "
                   "--gamma-min=-8)")
    p.add_argument("--gamma-max", type=float, default=Constraints.DEFAULT_GAMMA_MAX,
                   metavar="G", help="upper activation bound (default 0)")
    p.add_argument("--method", choices=("sobol", "uniform"), default="sobol",
                   help="scrambled Sobol (default) or i.i.d. uniform sampling")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default 1; 2 with --under-loads)")
    p.add_argument("--chunk", type=int, default=None, metavar="N",
                   help="samples per task (default 65536; 256 with --under-loads)")
    p.add_argument("--voxel", type=float, default=None, metavar="H",
                   help="voxel edge of the volume estimate (default L/50)")
    p.add_argument("--out", default="reach_out", metavar="DIR",
                   help="output directory (default ./reach_out)")
    add_option(p, "--quiet")


def register(sub) -> None:
    p = command_parser(
        sub, "reach", run, input="arm",
        help="reachability cloud (tip positions of sampled activations) and workspace metrics",
        description="Sample the activation box, drop non-physical activations (zeta_hat <= 0), "
        "compute the tip of each (intrinsic shape, or the loaded equilibrium with "
        "--under-loads) and report workspace metrics; writes DIR/<arm>_reach.npz, a CSV and "
        "DIR/<arm>_reach.png.",
    )
    add_box_options(p, 2_000_000)
    p.add_argument("--under-loads", metavar="SCENARIO",
                   help="scenario TOML whose [loads] (gravity, density, tip_mass, tip_force, "
                        "tip_moment) act on the arm: one statics solve per sample")
    p.add_argument("--csv", choices=("auto", "yes", "no"), default="auto",
                   help=f"write a CSV too (auto: only up to {CSV_AUTO_MAX:,} tips)")
    p.add_argument("--color-by", default="zeta_hat", metavar="zeta_hat|gamma_J",
                   help="colour of the figure's points (default zeta_hat)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")


def stderr_progress(label: str, quiet: bool = False):
    if quiet:
        return None
    state = {"last": -1}

    def progress(done: int, total: int) -> None:
        pct = int(100 * done / total)
        if pct != state["last"]:
            state["last"] = pct
            print(f"twin {label}: {done:,}/{total:,} samples ({pct}%)", file=sys.stderr,
                  flush=True)

    return progress


def compute_cloud(args, arm, loads=None, label="reach"):
    """Shared by ``reach`` and ``compare-arms``: the cloud for the box options in ``args``."""
    from twin.analysis.reach import process_pool, reach_cloud

    at_least(args.samples, "--samples", 1)
    at_least(args.workers, "--workers", 1)
    workers = args.workers if args.workers is not None else (2 if loads is not None else 1)
    kw = dict(gamma_min=args.gamma_min, gamma_max=args.gamma_max, method=args.method,
              seed=args.seed, chunk=args.chunk, loads=loads,
              progress=stderr_progress(f"{label} {arm.name}", args.quiet))
    if workers == 1:
        return reach_cloud(arm, args.samples, **kw), workers
    with process_pool(workers) as ex:
        return reach_cloud(arm, args.samples, executor=ex, **kw), workers


def run(args: argparse.Namespace) -> CommandResult:
    from twin.analysis.reach import save_cloud, workspace_metrics
    from twin.spec.scenario import load_scenario

    arm = load_arm(args.arm)
    loads = load_scenario(args.under_loads).loads if args.under_loads else None
    cloud, workers = compute_cloud(args, arm, loads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{arm.name}_reach" + ("_loaded" if loads is not None else "")
    write_csv = args.csv == "yes" or (args.csv == "auto" and cloud.count <= CSV_AUTO_MAX)
    csv = out / f"{stem}.csv" if write_csv else None
    npz = save_cloud(cloud, out / f"{stem}.npz", csv=csv)
    metrics = workspace_metrics(cloud, arm, voxel=args.voxel)
    data = {"cloud": str(npz), "csv": str(csv) if csv else None, "count": cloud.count,
            "time_s": cloud.time_s, "workers": workers,
            "samples_per_s": cloud.requested / cloud.time_s if cloud.time_s > 0 else None,
            "method": cloud.method, "seed": cloud.seed, "gamma_min": cloud.gamma_min,
            "gamma_max": cloud.gamma_max, "under_loads": args.under_loads, **metrics}
    if not args.no_plot:
        from twin.viz.reach import plot_cloud

        data["plot"] = str(plot_cloud(cloud, out / f"{stem}.png", color_by=args.color_by))
    text = "\n".join([
        f"arm {arm.name}: {cloud.count:,} tips of {cloud.requested:,} samples "
        f"({cloud.rejected:,} rejected: zeta_hat <= 0"
        + (f"; {cloud.failed:,} statics failures" if cloud.failed else "") + ")"
        + (" under loads" if loads is not None else "")
        + f" in {cloud.time_s:.2f} s on {workers} worker(s)",
        format_metrics(metrics),
        f"cloud: {npz}" + (f"\ncsv: {csv}" if csv else "")
        + (f"\nfigure: {data['plot']}" if "plot" in data else ""),
    ])
    return CommandResult(data=data, text=text)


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
