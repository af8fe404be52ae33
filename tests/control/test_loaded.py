"""Load-aware planning (twin.control.loaded): zero load, a small load in the twin, exact
derivatives of the loaded shape."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twin.control.loaded import LoadedProblem, solve_loaded
from twin.control.loaded_path import loaded_path
from twin.control.problem import Problem
from twin.control.solver import solve
from twin.model.rod import gravity_number, loads_for_gravity_number
from twin.sim import Twin, TwinParams, settle
from twin.spec.scenario import load_scenario


@pytest.fixture(scope="module")
def fig2b():
    sc = load_scenario("models/scenarios/fig2b.toml")
    prob = Problem.from_scenario(sc)
    return sc, prob, solve(prob)


def _target(sc):
    return np.asarray(sc.objective.terms[0].target)


def test_zero_load_reproduces_intrinsic(fig2b):
    sc, prob, intr = fig2b
    loads = dataclasses.replace(loads_for_gravity_number(sc.arm, 1.0), gravity=(0.0, 0.0, 0.0))
    res = solve_loaded(prob, loads=loads, intrinsic=intr)
    assert res.reached and res.feasible
    np.testing.assert_allclose(res.gamma, intr.gamma, atol=1e-6)
    np.testing.assert_allclose(res.endpoint, intr.endpoint, atol=1e-7)
    np.testing.assert_allclose(res.endpoint_intrinsic, intr.endpoint, atol=1e-7)


def test_small_load_plan_beats_intrinsic_in_twin(fig2b):
    sc, prob, intr = fig2b
    loads = loads_for_gravity_number(sc.arm, 0.3)
    res = solve_loaded(prob, loads=loads, intrinsic=intr)
    assert res.reached and res.feasible
    twin = Twin(sc.arm, TwinParams(n_segments=20, loads=loads), intr.gamma)
    err_intrinsic = np.linalg.norm(settle(twin, intr.gamma).tip - _target(sc))
    err_loaded = np.linalg.norm(settle(twin, res.gamma).tip - _target(sc))
    assert err_intrinsic > 1e-2
    assert err_loaded * 10 <= err_intrinsic


def test_loaded_jacobian_matches_finite_differences(fig2b):
    sc, prob, intr = fig2b
    lp = LoadedProblem(prob, loads_for_gravity_number(sc.arm, 3.0), min_steps=60)
    g0 = intr.gamma + np.array([0.1, -0.05, 0.07])
    ev = lp.evaluate(g0, jac=True)
    h = 1e-4  # central differences: truncation ~1e-8, statics noise ~1e-10 L / h
    for j in range(prob.n):
        dx = np.zeros(prob.n)
        dx[j] = h
        ep = lp.evaluate(g0 + dx, jac=False)
        em = lp.evaluate(g0 - dx, jac=False)
        fd_e = (ep.e - em.e) / (2 * h)
        np.testing.assert_allclose(ev.de[:, j], fd_e, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(ev.grad[j], (ep.cost - em.cost) / (2 * h), rtol=1e-6,
                                   atol=1e-6)
        np.testing.assert_allclose(ev.dg[:, j], (ep.g - em.g) / (2 * h), rtol=1e-6, atol=1e-6)


def test_loaded_path_ends_at_the_loaded_goal(fig2b):
    sc, prob, intr = fig2b
    lp = LoadedProblem(prob, loads_for_gravity_number(sc.arm, 1.0))
    goal = solve_loaded(lp, intrinsic=intr)
    path = loaded_path(lp, steps=3, goal=goal)
    assert path.gamma.shape == (4, prob.n)
    np.testing.assert_allclose(path.gamma[0], 0.0)
    np.testing.assert_allclose(path.tips[-1], _target(sc), atol=1e-6)
    # sub-goals move the loaded tip monotonically towards the target
    d = np.linalg.norm(path.tips - _target(sc), axis=1)
    assert np.all(np.diff(d) < 0)


def test_cli_solve_under_loads_keeps_the_contract(capsys):
    import json

    from tests.conftest import ROOT
    from twin.cli import main

    code = main(["solve", str(ROOT / "models" / "scenarios" / "default.toml"), "--under-loads",
                 "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["loaded"] is True
    for key in ("gamma", "cost", "endpoint", "feasible", "zeta_hat", "time_s",
                "endpoint_intrinsic"):
        assert key in data
    # the loaded tip reaches the goal the intrinsic plan misses under the same loads
    target = [10 / 3] * 3
    miss = sum((a - b) ** 2 for a, b in zip(data["endpoint"], target, strict=True)) ** 0.5
    assert data["feasible"] and miss < 1e-3 * 10


def test_tapered_arm_plans_under_load_with_exact_jacobian():
    # trunk.toml (tapered, R0 0.5 -> 0.2) with its gravity scaled to gravity number 0.3; start
    # from the scenario's intrinsic answer gamma_G (its comment) to skip the multi-start solve
    sc = load_scenario("models/scenarios/trunk.toml")
    assert sc.arm.tapered
    scale = 0.3 / gravity_number(sc.arm, sc.loads)
    loads = dataclasses.replace(sc.loads, gravity=tuple(scale * np.asarray(sc.loads.gravity)))
    prob = Problem.from_scenario(sc)
    gamma_g = np.array([-1.0, -0.5, 0.0, 0.0, -0.8, -0.3])
    lp = LoadedProblem(prob, loads, min_steps=60)
    # d u_hat / d gamma_j varies along Z on the tapered arm
    du = lp.perturbations[1].u_hat(np.array([0.0, sc.arm.length]))
    assert abs(du[1, 0]) > 2 * abs(du[0, 0])
    g0 = gamma_g + 0.05
    ev = lp.evaluate(g0, jac=True)
    assert ev.dg.shape == (prob.plan.cons.size, prob.n)
    h = 1e-4
    for j in range(prob.n):
        dx = np.zeros(prob.n)
        dx[j] = h
        ep = lp.evaluate(g0 + dx, jac=False)
        em = lp.evaluate(g0 - dx, jac=False)
        fd_e = (ep.e - em.e) / (2 * h)
        np.testing.assert_allclose(ev.de[:, j], fd_e, rtol=1e-5,
                                   atol=1e-5 * float(np.max(np.abs(fd_e))))
        np.testing.assert_allclose(ev.grad[j], (ep.cost - em.cost) / (2 * h), rtol=1e-5,
                                   atol=1e-6)
        np.testing.assert_allclose(ev.dg[:, j], (ep.g - em.g) / (2 * h), rtol=1e-5, atol=1e-6)
    res = solve_loaded(LoadedProblem(prob, loads), x0=gamma_g)
    assert res.reached and res.feasible
    L = sc.arm.length
    assert np.linalg.norm(res.endpoint - _target(sc)) < 1e-3 * L
    # the intrinsic plan sags under this load; the loaded one compensates
    assert np.linalg.norm(res.endpoint_intrinsic - _target(sc)) > 1e-2 * L
    data = res.to_dict()
    assert len(data["zeta_hat"]) == len(data["zeta_hat_at"]) == len(prob.plan.Zz)
    assert data["zeta_hat_min"] >= prob.plan.cons.zeta_min - 1e-9


def test_a_goal_met_only_on_an_unstable_branch_is_not_reached():
    """si_one_ring pointing up in air (G = 8.48): the optimiser's warm-started statics meet the
    endpoint goal (1e-7 L), but that equilibrium is unstable; the stability-checked statics at
    the same activation (the arm's rest) are 0.57 L away. The solve is judged on the stable one
    (issue 14 item 5): not reached, and the message says why."""
    from pathlib import Path

    from twin.model.rod import equilibrium

    root = Path(__file__).resolve().parents[2]
    sc = load_scenario(root / "models/scenarios/si_one_ring_air.toml")
    res = solve_loaded(sc)
    L, tol = sc.arm.length, sc.twin.tolerance
    assert not res.reached and "UNSTABLE" in res.message
    assert res.deviations[0] / L > 10 * tol
    st = equilibrium(sc.arm, res.gamma, sc.loads)  # the stable rest, from the unloaded start
    assert st.stable and np.linalg.norm(st.r[-1] - res.endpoint) <= 1e-6 * L
