"""The inverse solvers (twin/control/solve.py): known answers, verdicts, constraints,
determinism."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from tests.reference import shape_ivp
from twin.control.problem import Problem
from twin.control.solver import solve, starting_points
from twin.model.kinematics import intrinsic_shape
from twin.model.strains import intrinsic_strains
from twin.spec.arm import load_arm
from twin.spec.obstacles import Cylinder, Sphere
from twin.spec.scenario import (
    ConfigurationTerm,
    Constraints,
    DirectionTerm,
    EndpointTerm,
    Objective,
    SolverSettings,
    load_scenario,
)

ROOT = Path(__file__).resolve().parents[2]


def make(name, terms, obstacles=(), starts=8, **constraints):
    arm = load_arm(ROOT / "models" / "arms" / f"{name}.toml")
    n = arm.n_gamma
    constraints.setdefault("u_max", 2.2)
    c = Constraints(gamma_min=(-8.0,) * n, gamma_max=(0.0,) * n, **constraints)
    return Problem(arm=arm, objective=Objective(terms=tuple(terms)), constraints=c,
                   obstacles=tuple(obstacles), settings=SolverSettings(starts=starts))


GAMMA_STAR = np.array([-1.0, -3.0, -2.0])


def tip(arm, g):
    return intrinsic_shape(arm, g, np.array([arm.length])).tip


@pytest.mark.parametrize("method,starts", [("gradient", 8), ("nelder-mead", 3)])
def test_endpoint_of_a_known_activation_is_recovered(method, starts):
    P = make("fig2b", [EndpointTerm(target=(0.0, 0.0, 0.0))])
    target = tuple(tip(P.arm, GAMMA_STAR))
    P = P.with_objective(Objective(terms=(EndpointTerm(target=target),)))
    r = solve(P, method=method, starts=starts)
    assert r.feasible and r.reached
    assert r.cost < (1e-16 if method == "gradient" else 1e-12)
    assert np.linalg.norm(r.endpoint - target) < 1e-6
    # the forward model at the answer agrees with the reported endpoint
    assert np.allclose(tip(P.arm, r.gamma), r.endpoint, atol=1e-12)


def test_configuration_of_a_known_activation_is_recovered_exactly():
    # five points along the centerline pin the activation down: Gamma itself comes back
    P = make("fig2d", [EndpointTerm(target=(0.0, 0.0, 0.0))])
    Z = (2.0, 4.0, 6.0, 8.0, 10.0)
    pts = intrinsic_shape(P.arm, GAMMA_STAR, np.array(Z)).r
    P = P.with_objective(Objective(terms=(ConfigurationTerm(
        points=tuple(map(tuple, pts)), at=Z, weights=(1.0,) * 5),)))
    r = solve(P, starts=8)
    assert r.reached and r.cost < 1e-18
    assert np.max(np.abs(r.gamma - GAMMA_STAR)) < 1e-7


def test_magnus_arm_known_answer_from_a_warm_start():
    P = make("fig3b", [EndpointTerm(target=(0.0, 0.0, 0.0))])
    g_star = np.array([-1.0, -0.5, -2.0, -1.5, -0.2, -1.0])
    target = tuple(tip(P.arm, g_star))
    P = P.with_objective(Objective(terms=(EndpointTerm(target=target),)))
    r = solve(P, starts=1, x0=g_star + 0.3)
    assert r.reached and np.linalg.norm(r.endpoint - target) < 1e-6


def test_unreachable_goal_gives_the_best_feasible_answer_and_a_verdict():
    P = make("fig2b", [EndpointTerm(target=(30.0, 0.0, 0.0))])
    r = solve(P, starts=4)
    assert r.feasible and not r.reached
    d = np.linalg.norm(r.endpoint - (30.0, 0.0, 0.0))
    assert np.isfinite(r.cost) and r.deviation == pytest.approx(d, rel=1e-9)
    assert r.deviation > 20.0 and "not reachable" in r.message
    assert np.all(np.isfinite(r.gamma)) and r.constraints["u_hat_max"] <= 2.2 * (1 + 1e-6)


def test_infeasible_problem_gives_a_verdict_not_an_exception():
    # a sphere around the clamp: no activation can clear it
    P = make("fig2b", [EndpointTerm(target=(3.0, 3.0, 3.0))],
             obstacles=[Sphere(center=(0.0, 0.0, 0.0), radius=1.0)])
    r = solve(P, starts=3)
    assert not r.feasible and not r.reached
    assert np.isfinite(r.cost) and np.all(np.isfinite(r.gamma))
    assert r.constraints["clearance"] < 0 and "no feasible" in r.message
    r = solve(P, method="nelder-mead", starts=2)
    assert not r.feasible and np.isfinite(r.cost)


def test_obstacle_clearance_holds_along_the_whole_centerline():
    # the constraint is certified on 101 samples; check the answer on 20001
    ob = Cylinder(center=(1.5, 1.0, 0.0), axis=(0.0, 0.0, 1.0), radius=0.4)
    P = make("fig2b", [EndpointTerm(target=(10 / 3, 10 / 3, 10 / 3))], obstacles=[ob])
    free = make("fig2b", [EndpointTerm(target=(10 / 3, 10 / 3, 10 / 3))])
    for method, starts in (("gradient", 8), ("nelder-mead", 3)):
        r = solve(P, method=method, starts=starts)
        assert r.feasible
        s = intrinsic_shape(P.arm, r.gamma, np.linspace(0, 10, 20001))
        phi, _ = ob.signed_distance(s.r)
        assert np.min(phi) - P.arm.outer_radius >= 0.0
        assert r.constraints["clearance"] <= np.min(phi) - P.arm.outer_radius + 1e-12
    # and the obstacle matters: without it some exact hits pass through the post
    free = dataclasses.replace(free, settings=SolverSettings(starts=8, polish_all=True))
    hits = [o.gamma for o in solve(free).optima if o.cost < 1e-12]
    s = intrinsic_shape(P.arm, np.array(hits), np.linspace(0, 10, 2001))
    assert np.any(np.min(ob.signed_distance(s.r)[0], axis=-1) < P.arm.outer_radius)


def test_direction_and_extension_constraints_hold_at_the_answer():
    d = np.array([1.0, 0.0, 0.3]) / np.linalg.norm([1.0, 0.0, 0.3])
    P = make("fig2b", [EndpointTerm(target=(10 / 3, 10 / 3, 10 / 3))], zeta_min=0.8,
             direction=tuple(d), direction_tolerance=0.2)
    r = solve(P)
    assert r.feasible
    assert min(r.zeta_hat) >= 0.8 - 1e-6
    assert r.constraints["direction_angle"] <= 0.2 + 1e-6
    s = intrinsic_shape(P.arm, r.gamma, np.array([10.0]))
    assert np.arccos(s.D[-1, :, 2] @ d) <= 0.2 + 1e-6


def test_direction_objective_alone_is_met():
    d = (0.0, 1.0, 0.0)
    r = solve(make("fig2a", [DirectionTerm(direction=d)]))
    assert r.reached and r.deviations[0] < 1e-3


def test_polishing_stops_at_an_exact_hit_unless_asked_to_polish_all():
    P = make("fig2d", [EndpointTerm(target=(10 / 3, 10 / 3, 10 / 3))], starts=16)
    quick = solve(P)
    full = solve(dataclasses.replace(P, settings=SolverSettings(starts=16, polish_all=True)))
    assert quick.reached and full.reached and quick.unpolished > 0 and full.unpolished == 0
    assert len(full.optima) > len(quick.optima)
    assert sum(o.count for o in quick.optima) + quick.unpolished == 16
    assert sum(o.count for o in full.optima) == 16
    assert quick.cost < 1e-16 and full.cost < 1e-16


def test_same_seed_same_answer_and_starts_are_feasible():
    P = make("fig2d", [EndpointTerm(target=(10 / 3, 10 / 3, 10 / 3))], starts=6)
    a, b = solve(P, seed=3), solve(P, seed=3)
    assert np.array_equal(a.gamma, b.gamma) and a.cost == b.cost and a.nfev == b.nfev
    X = starting_points(P, 16, 5)
    assert np.array_equal(X, starting_points(P, 16, 5))
    assert not np.array_equal(X, starting_points(P, 16, 6))
    _, _, viol, _ = P.values(X)
    assert np.all(viol == 0)


def test_fig2d_reaches_its_target_verified_by_solve_ivp():
    # The paper reports a miss of 0.085 L for Fig. 2(d); under the same constraints the
    # solver finds an exact hit. Verify it independently: integrate Eq. 1 with solve_ivp on
    # the strains of the answer and check the constraints directly.
    sc = load_scenario(ROOT / "models" / "scenarios" / "fig2d.toml")
    r = solve(sc, starts=8)
    g = r.gamma
    assert r.reached and np.all(g >= -8) and np.all(g <= 0)
    Zc = np.linspace(0, 10, 11)
    st = intrinsic_strains(sc.arm, g, Zc)
    assert np.max(np.linalg.norm(st.u_hat, axis=-1)) <= 2.2
    r_ivp, _ = shape_ivp(sc.arm, g, np.array([0.0, 10.0]), rtol=1e-11, atol=1e-12)
    assert np.linalg.norm(r_ivp[-1] - 10 / 3) < 1e-7
