"""``twin solve SCENARIO.toml``: activations that reach the scenario's goal (paper Sec. III)."""

from __future__ import annotations

import argparse

from twin.commands import CommandResult, add_option, command_parser
from twin.commands._args import integer
from twin.commands._work import check_starts


def register(sub) -> None:
    p = command_parser(
        sub, "solve", run, input="scenario",
        help="inverse problem: the activations that best reach a scenario's goal",
        description="Minimise the scenario's objective (endpoint, configuration, direction "
        "terms) over the sector activations subject to its constraints (bounds, curvature, "
        "extension, direction, obstacles), by multistart SLSQP with analytic Jacobians "
        "(gradient) or the paper's multistart Nelder-Mead (nelder-mead).",
    )
    add_option(p, "--method")
    p.add_argument("--starts", type=integer(1), default=None, help="multistart points "
                   "(default: the scenario's [solver] starts)")
    p.add_argument("--seed", type=integer(0), default=None, help="seed of the starting points")
    add_option(p, "--plot", help="draw the solution, target and obstacles")
    p.add_argument("--under-loads", action="store_true", help="plan on the loaded statics "
                   "under the scenario's [loads], from the intrinsic answer "
                   "(twin.control.loaded); endpoint is then the loaded tip")
    add_option(p, "--allow-long")


def run(args: argparse.Namespace) -> CommandResult:
    import numpy as np

    from twin.control import solve, solve_loaded
    from twin.spec.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    check_starts("solve", scenario.solver.starts if args.starts is None else args.starts,
                 scenario.arm.n_gamma, allow=args.allow_long)
    result = solve(scenario, method=args.method, starts=args.starts, seed=args.seed)
    if args.under_loads:
        result = solve_loaded(scenario, intrinsic=result)
    data = {"scenario": scenario.name, "arm": scenario.arm.name, **result.to_dict()}
    L = scenario.arm.length
    verdict = ("reached" if result.reached else "feasible, goal not reached" if result.feasible
               else "INFEASIBLE")
    lines = [
        f"scenario {scenario.name} ({result.method}, {result.starts} starts, seed "
        f"{result.seed}): {verdict}",
        f"  gamma    = {np.array2string(result.gamma, precision=6, separator=', ')}",
        f"  J        = {result.cost:.6g}",
        f"  endpoint = {np.array2string(result.endpoint, precision=6, separator=', ')}",
        f"  deviation = {result.deviation:.6g} ({result.deviation / L:.4g} L)",
        _zeta_line(result),
        f"  |u_hat| max = {result.constraints['u_hat_max']:.6g}"
        + (f" (bound {result.constraints['u_max']})" if result.constraints["u_max"] else ""),
    ]
    if "clearance" in result.constraints:
        lines.append(f"  clearance >= {result.constraints['clearance']:.6g} "
                     "(certified, whole body)")
    lines.append(f"  {len(result.optima)} distinct local optima; {result.nfev} shape evaluations "
                 f"in {result.time_s:.3f} s")
    if args.plot:
        from twin.viz.paths import save_solution_figure

        path = save_solution_figure(args.plot, result.problem, result.gamma,
                                    title=_figure_title(scenario, result, verdict))
        data["plot"] = str(path)
        lines.append(f"figure: {path}")
    return CommandResult(data=data, text="\n".join(lines))


def _figure_title(scenario, result, verdict: str) -> str:
    """The figure's title: the verdict, then what is drawn (its legend: the figure has the
    solution, the scaling path's poses and the targets, no artist labels)."""
    L = scenario.arm.length
    return (f"{scenario.name}: {verdict} (J = {result.cost:.3g}, deviation "
            f"{result.deviation / L:.2g} L)\nsolid: the solution; faint: s Gamma at s = 0, "
            "0.25, 0.5, 0.75; star: target")


def _zeta_line(result) -> str:
    lo, hi = min(result.zeta_hat), max(result.zeta_hat)
    if len(result.zeta_hat) == 1:  # constant along a uniform arm
        return f"  zeta_hat = L_Gamma / L = {lo:.6f}"
    # tapered arm: zeta_hat(Z) on the extension-constraint grid (docs/taper.md)
    return (f"  zeta_hat = {lo:.6f} .. {hi:.6f} along Z, "
            f"L_Gamma / L = {result.contraction_ratio:.6f}")
