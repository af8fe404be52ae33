"""``twin compare-arms ARM1.toml ARM2.toml ...``: workspace metrics of fiber architectures."""

from __future__ import annotations

import argparse
from pathlib import Path

from twin.commands import CommandResult, command_parser
from twin.commands._args import input_file
from twin.commands._batch import batch_executor
from twin.commands.reach import add_box_options, batch_workers, check_box, compute_cloud
from twin.errors import UsageError

_COLUMNS = (("arm", "arm", "s"), ("count", "tips", ",d"), ("rejected", "rejected", ",d"),
            ("volume", "volume", ".4g"), ("ball_fraction", "ball frac", ".4f"),
            ("max_distance", "max dist", ".4g"), ("reach_+x", "+x", ".3g"),
            ("reach_-x", "-x", ".3g"), ("reach_+y", "+y", ".3g"), ("reach_-y", "-y", ".3g"),
            ("reach_+z", "+z", ".3g"), ("reach_-z", "-z", ".3g"), ("time_s", "time s", ".2f"))


def register(sub) -> None:
    p = command_parser(
        sub, "compare-arms", run,
        help="reachability metrics of several arms side by side, and an overlay figure",
        description="Compute the reachability cloud of each arm over the same activation box "
        "(same sampler and seed) and tabulate the workspace metrics; writes "
        "DIR/compare_arms.png and one .npz per arm.",
    )
    p.add_argument("arms", nargs="+", metavar="ARM.toml", type=input_file, help="arm specs")
    add_box_options(p, 200_000)
    p.add_argument("--name", default="compare_arms", type=_stem,
                   help="file stem of the figure (default compare_arms)")


def _stem(text: str) -> str:
    if not text or "/" in text or "\\" in text or text in (".", ".."):
        raise argparse.ArgumentTypeError(f"expected a file name without a directory, got "
                                         f"{text!r}")
    return text


def format_table(rows: list[dict]) -> str:
    cells = [[h for _, h, _ in _COLUMNS]]
    for r in rows:
        cells.append(["n/a" if r.get(k) is None else format(r[k], f) for k, _, f in _COLUMNS])
    widths = [max(len(c[i]) for c in cells) for i in range(len(_COLUMNS))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in
                       enumerate(zip(row, widths, strict=True))) for row in cells]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> CommandResult:
    from twin.analysis.reach import save_cloud, workspace_metrics
    from twin.spec.arm import load_arm
    from twin.viz.reach import plot_clouds

    arms = [load_arm(a) for a in args.arms]
    names = [a.name for a in arms]
    if len(set(names)) != len(names):
        raise UsageError(f"arm names must be distinct, got {names}")
    for arm in arms:
        check_box(args, arm)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, clouds = [], []
    with batch_executor(args, batch_workers(args, None)) as ex:  # one pool or cluster for all
        for arm in arms:
            cloud, workers = compute_cloud(args, arm, label="compare-arms", executor=ex)
            npz = save_cloud(cloud, out / f"{arm.name}_reach.npz")
            m = workspace_metrics(cloud, arm, voxel=args.voxel)
            rows.append({**m, "cloud": str(npz), "time_s": cloud.time_s, "workers": workers,
                         "scheduler": args.scheduler})
            clouds.append(cloud)
    plot = plot_clouds(clouds, out / f"{args.name}.png")
    voxels = sorted({r["voxel"] for r in rows})
    text = (f"{args.samples:,} {args.method} samples per arm, gamma in "
            f"[{args.gamma_min:g}, {args.gamma_max:g}], seed {args.seed}; voxel "
            + ", ".join(f"{v:.4g}" for v in voxels) + "\n" + format_table(rows)
            + f"\nfigure: {plot}")
    for r in rows:
        r["plot"] = str(plot)
    # --json: a list, one object per arm (each also names the shared overlay figure)
    return CommandResult(data=rows, text=text)  # type: ignore[arg-type]
