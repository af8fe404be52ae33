"""The inverse solver and the reach analysis on tapered arms (docs/taper.md, "Inverse problem"):
exact shape derivatives with Z-varying ``zeta_hat``, constraint Jacobians, a known-answer solve
on the shipped trunk scenario and a reach cloud."""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from tests.model.test_taper import table_arm
from twin.analysis.reach import cloud_zeta_hat, nonphysical_mask, reach_cloud
from twin.control.problem import Problem
from twin.control.solver import solve
from twin.model.kinematics import intrinsic_shape, shape_jacobian
from twin.model.strains import intrinsic_strains
from twin.spec.arm import load_arm
from twin.spec.obstacles import Sphere
from twin.spec.scenario import (
    Constraints,
    EndpointTerm,
    Objective,
    SolverSettings,
    load_scenario,
)

ROOT = Path(__file__).resolve().parents[2]
TRUNK = ROOT / "models" / "scenarios" / "trunk.toml"
GAMMA_G = np.array([-1.0, -0.5, 0.0, 0.0, -0.8, -0.3])  # the scenario's known answer


@pytest.fixture(scope="module")
def trunk():
    return load_scenario(TRUNK)


def central(f, x, eps):
    return np.stack([(np.asarray(f(x + eps * e)) - np.asarray(f(x - eps * e))) / (2 * eps)
                     for e in np.eye(len(x))], axis=-1)


def test_tapered_shape_jacobian_matches_finite_differences(trunk):
    arm = trunk.arm
    assert arm.tapered
    g = GAMMA_G + np.array([-0.3, 0.2, -0.4, -0.1, 0.3, -0.2])
    Z = np.linspace(0.0, arm.length, 7)
    h = 0.05  # one fixed step: derivatives of one and the same discrete map
    sj = shape_jacobian(arm, g, Z, max_step=h)
    # the shape is the forward model's (to the Magnus error)
    ref = intrinsic_shape(arm, g, Z)
    assert np.max(np.abs(sj.shape.r - ref.r)) < 1e-8 * arm.length
    assert sj.shape.zeta_hat.shape == Z.shape and sj.dzeta_hat.shape == (Z.size, arm.n_gamma)

    def fr(x):
        return shape_jacobian(arm, x, Z, max_step=h).shape.r

    def fd1(x):
        return shape_jacobian(arm, x, Z, max_step=h).shape.D[..., 0]

    def fz(x):
        return intrinsic_strains(arm, x, Z).zeta_hat

    eps = 1e-6
    for num, exact in ((central(fr, g, eps), sj.dr), (central(fd1, g, eps), sj.d_director(1)),
                       (central(fz, g, eps), sj.dzeta_hat)):
        assert np.max(np.abs(num - exact)) < 1e-6 * np.max(np.abs(exact))


def test_the_solvers_evaluate_the_model_s_jacobian(trunk):
    # the inverse problem reads values and derivatives off the same evaluator, on its grid
    P = Problem.from_scenario(trunk)
    g = GAMMA_G + np.array([-0.3, 0.2, -0.4, -0.1, 0.3, -0.2])
    kin = P.kinematics(g[None], jac=True)
    sj = shape_jacobian(trunk.arm, g[None], P.plan.Zs, max_step=P.plan.max_step)
    assert np.array_equal(kin.r, sj.shape.r) and np.array_equal(kin.dr, sj.dr)
    assert np.array_equal(kin.dtheta, sj.dtheta)


def test_table_arm_jacobian_with_z_varying_stretch():
    # PCHIP profiles with interior nodes and beta~ != 0: zeta_hat really varies along Z
    arm = table_arm()
    g = np.array([-1.0, -0.5, -2.0, -0.3, -1.0, -0.2])
    Z = np.array([0.0, 1.5, 3.0, 5.0, 8.5, 10.0])
    sj = shape_jacobian(arm, g, Z, max_step=0.05)
    assert np.ptp(sj.shape.zeta_hat) > 1e-3
    assert np.ptp(sj.dzeta_hat, axis=0).max() > 1e-4  # d zeta_hat / d gamma_j depends on Z
    assert np.max(np.abs(sj.shape.r - intrinsic_shape(arm, g, Z).r)) < 1e-8 * arm.length
    num = central(lambda x: shape_jacobian(arm, x, Z, max_step=0.05).shape.r, g, 1e-6)
    assert np.max(np.abs(num - sj.dr)) < 1e-6 * np.max(np.abs(sj.dr))
    num = central(lambda x: shape_jacobian(arm, x, Z, max_step=0.05).shape.D[..., 1], g, 1e-6)
    assert np.max(np.abs(num - sj.d_director(2))) < 1e-6 * np.max(np.abs(sj.d_director(2)))


def test_tapered_constraint_jacobians_match_finite_differences(trunk):
    arm = trunk.arm
    n = arm.n_gamma
    c = Constraints(gamma_min=(-8.0,) * n, gamma_max=(0.0,) * n, u_max=2.2, zeta_min=0.5,
                    zeta_max=1.05)
    P = Problem(arm=arm, objective=Objective(terms=(EndpointTerm(target=(4.0, -2.0, 5.0)),)),
                constraints=c, obstacles=(Sphere(center=(6.0, 0.0, 4.0), radius=1.0),),
                settings=SolverSettings(clearance_samples=21))
    nz = len(P.plan.Zz)
    blocks = dict(P.plan.cons.blocks)
    assert blocks["zeta_min"].stop - blocks["zeta_min"].start == nz
    g0 = GAMMA_G + np.array([-0.3, 0.2, -0.4, -0.1, 0.3, -0.2])
    ev = P.evaluate(g0)
    assert ev.zeta_hat.shape == (nz,)
    assert np.allclose(ev.zeta_hat, intrinsic_strains(arm, g0, P.plan.Zz).zeta_hat, atol=1e-14)
    eps = 1e-6
    num_g = central(lambda x: P.evaluate(x, jac=False).g, g0, eps)
    num_J = central(lambda x: P.evaluate(x, jac=False).cost, g0, eps)
    assert np.max(np.abs(num_g - ev.dg)) < 1e-6 * max(1.0, np.max(np.abs(ev.dg)))
    assert np.max(np.abs(num_J - ev.grad)) < 1e-6 * max(1.0, np.max(np.abs(ev.grad)))


def test_trunk_endpoint_known_answer(trunk):
    # the target is the intrinsic tip of GAMMA_G: the solver must hit it exactly
    target = intrinsic_shape(trunk.arm, GAMMA_G, np.array([trunk.arm.length])).tip
    assert np.allclose(target, trunk.objective.terms[0].target, atol=1e-9)
    r = solve(trunk, starts=8)
    assert r.feasible and r.reached
    assert r.cost < 1e-16
    assert np.linalg.norm(r.endpoint - target) < 1e-6
    tip = intrinsic_shape(trunk.arm, r.gamma, np.array([trunk.arm.length])).tip
    assert np.allclose(tip, r.endpoint, atol=1e-12)
    # JSON contract (docs/taper.md): zeta_hat is the list on the extension-constraint grid
    d = r.to_dict()
    assert len(d["zeta_hat"]) == len(d["zeta_hat_at"]) == len(r.problem.plan.Zz)
    np.testing.assert_allclose(
        d["zeta_hat"], intrinsic_strains(trunk.arm, r.gamma, d["zeta_hat_at"]).zeta_hat,
        rtol=1e-14)
    assert min(d["zeta_hat"]) >= r.constraints["zeta_min"]
    # L_Gamma / L against adaptive quadrature of zeta_hat(Z)
    L = trunk.arm.length
    length = quad(lambda z: intrinsic_strains(trunk.arm, r.gamma, [z]).zeta_hat[0], 0, L,
                  epsabs=1e-14, epsrel=1e-13)[0]
    assert abs(d["contraction_ratio"] - length / L) < 1e-12


def test_trunk_reach_cloud_tips_are_intrinsic_tips(trunk):
    arm = trunk.arm
    cloud = reach_cloud(arm, 3000, seed=3, chunk=1024)
    assert cloud.requested == 3000 and cloud.rejected + len(cloud.tip) == 3000
    assert len(cloud.tip) > 1000
    rejected = nonphysical_mask(arm, cloud.gamma)
    assert not rejected.any()
    pick = np.arange(0, len(cloud.tip), 37)
    shape = intrinsic_shape(arm, cloud.gamma[pick], np.array([arm.length]))
    assert np.allclose(shape.tip, cloud.tip[pick], atol=1e-8 * arm.length)
    assert np.allclose(shape.D[:, -1, :, 2], cloud.tip_direction[pick], atol=1e-8)
    # zeta_hat of a tapered cloud: the minimum along the arm
    z = intrinsic_strains(arm, cloud.gamma[pick], np.linspace(0, arm.length, 65)).zeta_hat
    assert np.allclose(cloud.zeta_hat[pick], np.min(z, axis=-1), atol=1e-14)
    assert np.allclose(cloud.zeta_hat[pick], cloud_zeta_hat(arm, cloud.gamma[pick]))


def test_untapered_arm_keeps_scalar_zeta_contract():
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
    n = arm.n_gamma
    g = np.array([-1.0, -3.0, -2.0])
    target = tuple(intrinsic_shape(arm, g, np.array([arm.length])).tip)
    P = Problem(arm=arm, objective=Objective(terms=(EndpointTerm(target=target),)),
                constraints=Constraints(gamma_min=(-8.0,) * n, gamma_max=(0.0,) * n, u_max=2.2),
                settings=SolverSettings(starts=4))
    assert np.array_equal(P.plan.Zz, [0.0]) and P.plan.dzeta.shape == (n, 1)
    d = solve(P).to_dict()
    assert isinstance(d["zeta_hat"], float) and d["contraction_ratio"] == d["zeta_hat"]
    assert "zeta_hat_at" not in d
