"""``twin path SCENARIO.toml``: a quasi-static path from rest to the goal (paper Sec. III-A)."""

from __future__ import annotations

import argparse

from twin.commands import CommandResult, add_option, command_parser
from twin.commands._work import Progress, check_size, check_starts


def register(sub) -> None:
    p = command_parser(
        sub, "path", run, input="scenario",
        help="quasi-static path to the goal: obstacle-aware chain or plain scaling",
        description="Solve the scenario's goal, then build a path of activations from rest "
        "to it: the obstacle-aware chain of sub-problems (default) or plain scaling "
        "Gamma(s) = s Gamma_G. Every pose along the path is certified against the obstacles "
        "(\"clear\"); where plain scaling collides is reported either way.",
    )
    add_option(p, "--steps", help="sub-problems, i.e. waypoint intervals (default: the "
               "scenario's [path] steps)")
    p.add_argument("--kind", choices=("chain", "scaling"), default="chain",
                   help="chain of obstacle-aware sub-problems (default) or plain scaling")
    add_option(p, "--method")
    add_option(p, "--plot", help="draw poses at s = 0, 0.25, ..., 1")
    add_option(p, "--quiet")
    add_option(p, "--allow-long")


def _estimate(problem, steps: int) -> float:
    """Seconds for a chain of ``steps`` sub-problems: one warm-started single-start solve timed
    here, times the chain's budget per step (about 1.5 sub-solves and four chains at most)."""
    import time

    import numpy as np

    from twin.control import solve

    t0 = time.perf_counter()
    solve(problem, method="gradient", starts=1, x0=np.zeros(problem.n))
    return (time.perf_counter() - t0) * steps * 1.5 * 4


def run(args: argparse.Namespace) -> CommandResult:
    import numpy as np

    from twin.control import Problem, obstacle_aware_path, scaling_path, solve
    from twin.control.objectives import goal_error
    from twin.spec.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    steps = scenario.path_settings.steps if args.steps is None else args.steps
    check_starts("path", scenario.solver.starts, scenario.arm.n_gamma, allow=args.allow_long,
                 quiet=args.quiet)
    problem = Problem.from_scenario(scenario)
    if args.kind == "chain":
        check_size("path", _estimate(problem, steps), f"--steps {steps:,}", "lower --steps",
                   allow=args.allow_long, quiet=args.quiet)
    goal = solve(problem, method=args.method)
    goal_err = goal_error(problem.goal_errors(goal.gamma))
    if args.kind == "scaling":
        s = np.linspace(0.0, 1.0, steps + 1)
        gamma = s[:, None] * goal.gamma
        check = scaling_path(problem, goal.gamma)
        scaling, at_goal, end_err = check, True, goal_err
    else:
        path = obstacle_aware_path(problem, steps=steps, goal=goal,
                                   samples=scenario.path_settings.samples,
                                   max_refinements=scenario.path_settings.max_refinements,
                                   progress=Progress("path", "chains tried", quiet=args.quiet))
        s, gamma, check, scaling = path.s, path.gamma, path.check, path.scaling
        at_goal, end_err = path.at_goal, path.end_error
    data = {
        "scenario": scenario.name, "kind": args.kind, "s": s, "gamma": gamma,
        "clear": bool(check.clear), "collides": bool(check.collides),
        "min_clearance": check.min_clearance if problem.obstacles else None,
        "checked_poses": int(check.s.size),
        "scaling": {"clear": bool(scaling.clear), "collisions": [list(c) for c in
                                                                 scaling.collisions]},
        "goal": {"gamma": goal.gamma, "cost": goal.cost, "feasible": goal.feasible,
                 "reached": goal.reached, "error": goal_err},
        "at_goal": bool(at_goal), "stops_short": not at_goal, "end_error": end_err,
    }
    lines = [f"scenario {scenario.name}: {args.kind} path with {len(s)} waypoints, "
             + ("every pose clears every obstacle (certified)" if check.clear else
                "COLLIDES" if check.collides else "clearance not certified")]
    for si, gi in zip(s, gamma, strict=True):
        lines.append(f"  s = {si:.4f}  gamma = {np.array2string(gi, precision=4, separator=', ')}")
    if problem.obstacles:
        if scaling.collisions:
            where = ", ".join(f"[{a:.3f}, {b:.3f}]" for a, b in scaling.collisions)
            lines.append(f"plain scaling s * Gamma_G collides for s in {where}")
        else:
            lines.append("plain scaling s * Gamma_G clears the obstacles" if scaling.clear else
                         "plain scaling: clearance not certified")
    lines.append(_ending(goal, goal_err, at_goal, end_err))
    if args.plot:
        from twin.viz.paths import save_path_figure

        out = save_path_figure(args.plot, problem, s, gamma,
                               title=f"{scenario.name}: {args.kind} path")
        data["plot"] = str(out)
        lines.append(f"figure: {out}")
    ok = at_goal and check.clear
    return CommandResult(data=data, text="\n".join(lines), exit_code=0 if ok else 1)


def _err(e) -> str:
    return "n/a" if e is None else f"{e:.3g} L"


def _ending(goal, goal_err, at_goal: bool, end_err) -> str:
    """Where the path ends, against the goal solve (errors: twin.control.objectives)."""
    if not at_goal:
        return (f"path STOPS SHORT of the goal: its last pose misses the target by "
                f"{_err(end_err)} (the goal solve: {_err(goal_err)})")
    if goal.reached:
        return f"path ends at the goal (target reached: error {_err(goal_err)})"
    return (f"path ends at the goal solve's pose, which does not reach the target: "
            f"error {_err(goal_err)}")
