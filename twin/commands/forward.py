"""``twin forward ARM.toml --gamma=...``: the intrinsic shape of one activation."""

from __future__ import annotations

import argparse

from twin.commands import (
    CommandResult,
    add_option,
    check_gamma_bounds,
    command_parser,
    parse_floats,
)
from twin.commands._args import integer, number
from twin.commands._work import check_memory, check_size
from twin.errors import UsageError
from twin.spec.defaults import GAMMA_MAX, GAMMA_MIN


def register(sub) -> None:
    p = command_parser(
        sub, "forward", run, input="arm",
        help="intrinsic centerline and frames of an activation (the active filament model)",
        description="Evaluate the active filament forward model: activation -> intrinsic "
        "stretch and curvature -> centerline and director frames at N+1 uniformly spaced Z.",
    )
    add_option(p, "--gamma", required=True)
    p.add_argument("--points", type=integer(1), default=10, metavar="N",
                   help="number of intervals: N+1 points from Z=0 to L (default 10)")
    p.add_argument("--gamma-min", type=number(), default=GAMMA_MIN,
                   metavar="G", help="lower activation bound (default: the paper's -8); "
                   "activations outside the bounds are refused, as in every command")
    p.add_argument("--gamma-max", type=number(), default=GAMMA_MAX,
                   metavar="G", help="upper activation bound (default 0)")
    add_option(p, "--allow-long")
    add_option(p, "--plot", help="draw the arm as a tube, to PNG")
    p.add_argument("--view", type=parse_floats, default=None, metavar="ELEV,AZIM",
                   help="camera elevation and azimuth in degrees for --plot")


def _span(values) -> str:
    lo, hi = float(values.min()), float(values.max())
    return f"{lo:.6f}" if hi - lo < 5e-7 else f"{lo:.6f} .. {hi:.6f}"


#: Seconds per point of printing the --json object (~20 numbers a point; measured 1.2e-5 with
#: `time twin forward models/arms/fig2b.toml --gamma=-1,-0.5,-2 --points 200000 --json`).
JSON_S_PER_POINT = 1.2e-5
#: Memory per point: r, D, u_hat, zeta_hat, curvature, torsion and their temporaries (~40
#: doubles).
BYTES_PER_POINT = 320


def _estimate(arm, gamma, points: int, json: bool) -> float:
    """Seconds for ``points`` intervals, from timing 1000 (the shape and curvature are linear
    in the number of points; the JSON text is ~20 numbers a point)."""
    import time

    from twin.model.kinematics import curvature_torsion, intrinsic_shape, reference_grid

    Z = reference_grid(arm, 1000)
    t0 = time.perf_counter()
    intrinsic_shape(arm, gamma, Z)
    curvature_torsion(arm, gamma, Z)
    per = (time.perf_counter() - t0) / 1000
    return points * (per + (JSON_S_PER_POINT if json else 0.0))


def run(args: argparse.Namespace) -> CommandResult:
    import numpy as np

    from twin.model.activation import check_bounds
    from twin.model.kinematics import (
        current_length,
        curvature_torsion,
        intrinsic_shape,
        reference_grid,
    )
    from twin.spec.arm import load_arm

    arm = load_arm(args.arm)
    gamma = np.asarray(args.gamma, dtype=float)
    if gamma.shape != (arm.n_gamma,):
        raise UsageError(
            f"--gamma: got {gamma.size} values, arm {arm.name!r} has {arm.n_gamma} sectors "
            f"({' + '.join(str(r.sectors.count) for r in arm.rings)}, rings innermost first)"
        )
    check_gamma_bounds(args)
    if args.view is not None and len(args.view) != 2:
        raise UsageError(f"--view: expected ELEV,AZIM, got {args.view}")
    check_bounds(gamma, args.gamma_min, args.gamma_max,
                 source="--gamma-min, --gamma-max; default the paper's box")
    check_memory(args.points * BYTES_PER_POINT, f"--points {args.points:,}", "lower --points")
    check_size("forward", _estimate(arm, gamma, args.points, args.json), f"--points "
               f"{args.points:,}", "lower --points", allow=args.allow_long)
    Z = reference_grid(arm, args.points)
    shape = intrinsic_shape(arm, gamma, Z)
    kappa, tau = curvature_torsion(arm, gamma, Z)
    zeta = shape.zeta_hat  # (nZ,): constant along a uniform arm
    length = current_length(arm, gamma)
    data = {
        "arm": arm.name,
        "gamma": gamma,
        "Z": Z,
        "centerline": shape.r,
        "directors": np.swapaxes(shape.D, -1, -2),  # rows d1, d2, d3
        "zeta_hat": zeta,
        "u_hat": shape.u_hat,
        "curvature": kappa,
        "torsion": tau,
        "tip": shape.tip,
        "length": length,
    }
    text = (
        f"arm {arm.name}: tip = {np.array2string(shape.tip, precision=6)}, "
        f"zeta_hat = {_span(zeta)}, "
        f"L_Gamma/L = {length / arm.length:.6f}"
    )
    if args.plot:
        from twin.viz.tube import DEFAULT_VIEW, save_arm_figure

        view = tuple(args.view) if args.view else DEFAULT_VIEW
        path = save_arm_figure(args.plot, arm, gamma, view=view)
        data["plot"] = str(path)
        text += f"\nfigure: {path}"
    return CommandResult(data=data, text=text)
