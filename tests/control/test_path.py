"""Quasi-static paths (twin/control/path.py): where scaling collides, and a chain whose every
pose is certified clear (checked here independently on dense grids in s and Z)."""

from pathlib import Path

import numpy as np
import pytest

from twin.control.path import (
    check_path,
    obstacle_aware_path,
    pose_clearance,
    scaling_path,
    segment_speed,
)
from twin.control.problem import Problem
from twin.control.solver import solve
from twin.model.kinematics import intrinsic_shape
from twin.spec.arm import load_arm
from twin.spec.obstacles import Cylinder
from twin.spec.scenario import Constraints, EndpointTerm, Objective, SolverSettings

ROOT = Path(__file__).resolve().parents[2]
POST = Cylinder(center=(1.5, 1.0, 0.0), axis=(0.0, 0.0, 1.0), radius=0.4)


def post_problem() -> Problem:
    """The Fig. 2(b) arm reaching past a post: the planner tests' problem."""
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
    return Problem(arm=arm, objective=Objective(terms=(EndpointTerm(target=(10 / 3,) * 3),)),
                   constraints=Constraints(gamma_min=(-8.0,) * 3, gamma_max=(0.0,) * 3,
                                           u_max=2.2),
                   obstacles=(POST,), settings=SolverSettings(starts=8))


@pytest.fixture(scope="module")
def case():
    P = post_problem()
    goal = solve(P)
    return P, goal, obstacle_aware_path(P, goal=goal, steps=4)


def dense_clearance(P, gammas, nZ=1001):
    r = intrinsic_shape(P.arm, gammas, np.linspace(0, P.arm.length, nZ)).r
    return np.min(POST.signed_distance(r)[0], axis=-1) - P.arm.outer_radius


def test_plain_scaling_collides_where_it_says(case):
    P, goal, _ = case
    assert goal.reached and goal.feasible  # the goal pose itself clears the post
    sc = scaling_path(P, goal.gamma)
    assert sc.collides and not sc.clear and sc.collisions
    for a, b in sc.collisions:
        mid = 0.5 * (a + b)
        assert dense_clearance(P, (mid * goal.gamma)[None])[0] < 0
    s = np.linspace(0, 1, 401)
    hit = dense_clearance(P, s[:, None] * goal.gamma) < 0
    inside = np.zeros_like(hit)
    for a, b in sc.collisions:
        inside |= (s >= a - 0.01) & (s <= b + 0.01)
    assert np.all(inside[hit])  # every colliding pose lies in a reported interval


def test_obstacle_aware_chain_clears_every_pose_and_reaches_the_goal(case):
    P, goal, path = case
    assert path.clear and path.reached
    assert np.array_equal(path.gamma[0], np.zeros(3))
    assert path.s[0] == 0.0 and path.s[-1] == 1.0 and np.all(np.diff(path.s) > 0)
    end = solve(P.with_objective(P.objective), starts=1, x0=path.gamma[-1])
    assert end.reached
    # independent check: 1000 poses along the piecewise-linear path, 801 Z samples each
    s = np.linspace(0, 1, 1000)
    G = np.stack([np.interp(s, path.s, path.gamma[:, j]) for j in range(3)], axis=1)
    assert np.min(dense_clearance(P, G, 801)) >= 0.0
    # and every waypoint satisfies the solver's constraints
    for g in path.gamma:
        assert P.evaluate(g, jac=False).feasible


def test_segment_speed_bounds_how_fast_the_centerline_moves(case):
    P, _, _ = case
    rng = np.random.default_rng(3)
    Z = np.linspace(0, 10, 201)
    for _ in range(10):
        g0, g1 = rng.uniform(-6, 0, 3), rng.uniform(-6, 0, 3)
        t = np.linspace(0, 1, 401)
        r = intrinsic_shape(P.arm, g0 + t[:, None] * (g1 - g0), Z).r
        speed = np.max(np.linalg.norm(np.diff(r, axis=0), axis=-1)) / (t[1] - t[0])
        assert speed <= segment_speed(P, g0, g1)


def test_check_path_certificate_is_a_lower_bound(case):
    P, goal, _ = case
    # a segment between two clear poses on the same side of the post
    g0, g1 = np.zeros(3), 0.1 * goal.gamma
    chk = check_path(P, np.array([0.0, 1.0]), np.stack([g0, g1]))
    assert chk.clear and not chk.collides
    _, cert = pose_clearance(P, g0 + chk.s[:, None] * (g1 - g0))
    assert np.all(cert <= dense_clearance(P, g0 + chk.s[:, None] * (g1 - g0), 4001) + 1e-12)


def test_without_obstacles_every_path_is_clear(case):
    P, goal, _ = case
    free = Problem(arm=P.arm, objective=P.objective, constraints=P.constraints)
    assert scaling_path(free, goal.gamma).clear


def test_every_waypoint_of_the_chain_is_feasible(case):
    # intermediate sub-goals are solved with a short SLSQP budget first (SUBGOAL_ITERATIONS),
    # kept only when that ends feasible: every waypoint meets every constraint
    from twin.control.constraints import FEASIBILITY_TOLERANCE

    P, _, path = case
    worst = max(P.evaluate(g, jac=False).violation for g in path.gamma)
    assert worst <= FEASIBILITY_TOLERANCE
