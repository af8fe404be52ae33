"""The inverse problem (paper Sec. III): goals -> activations, and quasi-static paths.

    clearance.py    certified clearance of the body from the spec's obstacles
    objectives.py   Eqs. 7-8 and direction terms, with gradients; goal errors of any pose
    constraints.py  activation, curvature, extension, direction, obstacle constraints, Jacobians
    problem.py      a scenario compiled for the solvers: one evaluation = J, grad J, C, dC
    solver.py       multistart SLSQP with analytic Jacobians; multistart Nelder-Mead baseline
    path.py         Gamma(s) = s Gamma_G and the obstacle-aware chain of sub-problems
    loaded.py       the same problem on the loaded statics (load-aware planning)
    loaded_path.py  quasi-static paths whose every waypoint is planned under load

Planning sees the model and the specs, never the simulator.
"""

from twin.control.clearance import body_clearance, clearance
from twin.control.loaded import LoadedProblem, LoadedResult, solve_loaded
from twin.control.loaded_path import LoadedPath, loaded_path
from twin.control.path import (
    PathCheck,
    QuasiStaticPath,
    check_path,
    obstacle_aware_path,
    scaling_path,
)
from twin.control.problem import Evaluation, Problem
from twin.control.solver import Optimum, SolveResult, solve

__all__ = [
    "Evaluation", "LoadedPath", "LoadedProblem", "LoadedResult", "Optimum", "PathCheck",
    "Problem", "QuasiStaticPath", "SolveResult", "body_clearance", "check_path", "clearance",
    "loaded_path", "obstacle_aware_path", "scaling_path", "solve", "solve_loaded",
]
