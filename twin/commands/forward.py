"""``twin forward ARM.toml --gamma=...``: the intrinsic shape of one activation."""

from __future__ import annotations

import argparse

import numpy as np

from twin.commands import CommandResult, add_option, at_least, command_parser, parse_floats
from twin.errors import UsageError
from twin.model.kinematics import (
    current_length,
    curvature_torsion,
    intrinsic_shape,
    reference_grid,
)
from twin.spec.arm import load_arm


def register(sub) -> None:
    p = command_parser(
        sub, "forward", run, input="arm",
        help="intrinsic centerline and frames of an activation (the active filament model)",
        description="Evaluate the active filament forward model: activation -> intrinsic "
        "stretch and curvature -> centerline and director frames at N+1 uniformly spaced Z.",
    )
    add_option(p, "--gamma", required=True)
    p.add_argument("--points", type=int, default=10, metavar="N",
                   help="number of intervals: N+1 points from Z=0 to L (default 10)")
    add_option(p, "--plot", help="draw the arm as a tube, to PNG")
    p.add_argument("--view", type=parse_floats, default=None, metavar="ELEV,AZIM",
                   help="camera elevation and azimuth in degrees for --plot")


def _span(values: np.ndarray) -> str:
    lo, hi = float(values.min()), float(values.max())
    return f"{lo:.6f}" if hi - lo < 5e-7 else f"{lo:.6f} .. {hi:.6f}"


def run(args: argparse.Namespace) -> CommandResult:
    arm = load_arm(args.arm)
    at_least(args.points, "--points", 1)
    gamma = np.asarray(args.gamma, dtype=float)
    if gamma.shape != (arm.n_gamma,):
        raise UsageError(
            f"--gamma: got {gamma.size} values, arm {arm.name!r} has {arm.n_gamma} sectors "
            f"({' + '.join(str(r.sectors.count) for r in arm.rings)}, rings innermost first)"
        )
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
        if len(view) != 2:
            raise UsageError(f"--view: expected ELEV,AZIM, got {args.view}")
        path = save_arm_figure(args.plot, arm, gamma, view=view)
        data["plot"] = str(path)
        text += f"\nfigure: {path}"
    return CommandResult(data=data, text=text)
