"""Exact derivatives of the intrinsic shape, the objectives and the constraints against finite
differences and against the slow obvious references (twin/model/helix.py, twin/model/magnus.py,
twin/control/problem.py)."""

from pathlib import Path

import numpy as np
import pytest

from tests.reference import helix_blocks
from twin.control.problem import Problem
from twin.lie import exp_se3, quat_to_matrix, se3_left_jacobian
from twin.model.helix import helix
from twin.model.kinematics import intrinsic_shape, shape_jacobian
from twin.model.strains import gamma_constants
from twin.spec.arm import load_arm
from twin.spec.obstacles import Box, Cylinder, HalfSpace, Sphere
from twin.spec.scenario import (
    ConfigurationTerm,
    Constraints,
    DirectionTerm,
    EndpointTerm,
    Objective,
    SolverSettings,
)

ARMS = Path(__file__).resolve().parents[2] / "models" / "arms"
rng = np.random.default_rng(1234)


def arm(name):
    return load_arm(ARMS / f"{name}.toml")


def central(f, x, eps):
    """Central differences of ``f (n,) -> array`` along every coordinate, stacked last."""
    cols = []
    for e in np.eye(len(x)):
        cols.append((np.asarray(f(x + eps * e)) - np.asarray(f(x - eps * e))) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("angle", [0.0, 1e-4, 0.3, 0.99, 1.01, 2.0, 6.0, 20.0])
def test_se3_left_jacobian_is_the_derivative_of_exp(angle):
    # exp(X + dX) exp(-X) = exp(J_l dX): the spatial twist of the derivative of exp_se3.
    # Central differences with eps = 1e-6 are accurate to ~1e-10 here.
    w = rng.normal(size=3)
    w *= angle / max(np.linalg.norm(w), 1e-300)
    v = rng.normal(size=3)
    J, Q = se3_left_jacobian(w, v)
    Jl = np.block([[J, np.zeros((3, 3))], [Q, J]])
    gi = np.linalg.inv(exp_se3(w, v))
    eps = 1e-6
    num = np.zeros((6, 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = eps
        X = (exp_se3(w + d[:3], v + d[3:]) - exp_se3(w - d[:3], v - d[3:])) / (2 * eps) @ gi
        num[:3, j] = X[2, 1], X[0, 2], X[1, 0]
        num[3:, j] = X[:3, 3]
    assert np.max(np.abs(num - Jl)) < 1e-8 * max(1.0, angle)


@pytest.mark.parametrize("name", ["fig2a", "fig2b", "fig2c", "fig2d"])
def test_closed_form_equals_plain_reference_and_forward_model(name):
    a = arm(name)
    G = rng.uniform(-6, 0, (5, 3))
    G[0] = 0.0
    G[1] = [-1e-5, 0.0, 0.0]  # rotation angle in the series regime of every coefficient
    Z = np.linspace(0, a.length, 13)
    r, D, z, dr, dth = helix(gamma_constants(a), G, Z, jac=True)
    for b in range(len(G)):  # the batch against the 6x6-block reference, one activation each
        r0, D0, ew, ev = helix_blocks(a, G[b], Z)
        dr0 = ev + np.cross(ew, r0[:, :, None], axis=-2)
        assert np.max(np.abs(r[b] - r0)) < 1e-13 and np.max(np.abs(D[b] - D0)) < 1e-13
        assert np.max(np.abs(dr[b] - dr0)) < 1e-12 and np.max(np.abs(dth[b] - ew)) < 1e-12
        # one activation alone (the solvers' inner loop) is the same formula as in a batch
        # (BLAS may sum a batch in another order: rounding)
        r1, d31, z1, dr1, dth1 = helix(gamma_constants(a), G[b:b + 1], Z, jac=True,
                                       frames=False)
        assert np.max(np.abs(r1[0] - r[b])) < 1e-14
        assert np.max(np.abs(d31[0] - D[b, :, :, 2])) < 1e-14
        assert np.max(np.abs(dr1[0] - dr[b])) < 1e-13
        assert np.max(np.abs(dth1[0] - dth[b])) < 1e-13
    fwd = intrinsic_shape(a, G, Z)
    assert np.array_equal(r, fwd.r) and np.array_equal(D, fwd.D)
    np.testing.assert_allclose(z, fwd.zeta_hat[:, 0], rtol=1e-15)


@pytest.mark.parametrize("name,max_step", [("fig2b", None), ("fig2d", None), ("fig3a", 0.05),
                                           ("fig3c", 0.05)])
def test_shape_derivatives_match_finite_differences(name, max_step):
    # The closed form is differentiated analytically and the Magnus map exactly (its discrete
    # tangent map), so central differences of the same map agree to their own error,
    # ~eps^2 |r'''| + 1e-16/eps ~ 1e-9 for eps = 1e-5.
    a = arm(name)
    g = rng.uniform(-5, -0.5, a.n_gamma)
    Z = np.linspace(0, a.length, 7)
    sj = shape_jacobian(a, g, Z, max_step=max_step)

    def shape(x):
        return shape_jacobian(a, x, Z, max_step=max_step).shape

    num_r = central(lambda x: shape(x).r, g, 1e-5)
    num_D = central(lambda x: shape(x).D, g, 1e-5)
    assert np.max(np.abs(num_r - sj.dr)) < 2e-8 * a.length
    for i in (1, 2, 3):
        assert np.max(np.abs(num_D[..., :, i - 1, :] - sj.d_director(i))) < 2e-8
    num_zeta = central(lambda x: shape(x).zeta_hat, g, 1e-5)  # (nZ, n)
    assert np.allclose(sj.dzeta_hat, num_zeta, atol=1e-10)


@pytest.mark.parametrize("name,max_step", [("fig3c", 0.02), ("fig3c", None), ("fig2b", None)])
def test_shape_with_derivatives_is_the_forward_shape(name, max_step):
    # one evaluator with its tangent map: the values do not depend on asking for derivatives
    a = arm(name)
    G = rng.uniform(-4, 0, (3, a.n_gamma))
    Z = np.linspace(0, a.length, 9)
    sj = shape_jacobian(a, G, Z, max_step=max_step)
    fwd = intrinsic_shape(a, G, Z, max_step=max_step)
    assert np.array_equal(sj.shape.r, fwd.r) and np.array_equal(sj.shape.D, fwd.D)


OBSTACLES = [
    Sphere(center=(2.0, 1.0, 4.0), radius=0.7),
    Cylinder(center=(1.5, 1.0, 0.0), axis=(0.0, 0.0, 1.0), radius=0.4),
    Cylinder(center=(1.0, 0.0, 5.0), axis=(1.0, 1.0, 0.2), radius=0.5, length=3.0),
    Box(center=(0.0, 2.0, 6.0), half_sizes=(0.5, 0.8, 1.2),
        rotation=tuple(map(tuple, quat_to_matrix(np.array([0.9, 0.1, 0.3, -0.2])
                                                 / np.sqrt(0.95))))),
    HalfSpace(point=(-3.0, 0.0, 0.0), normal=(1.0, 0.2, 0.0)),
]


def problem(name, terms, **constraints):
    a = arm(name)
    n = a.n_gamma
    c = Constraints(gamma_min=(-8.0,) * n, gamma_max=(0.0,) * n, **constraints)
    return Problem(arm=a, objective=Objective(terms=tuple(terms)), constraints=c,
                   obstacles=tuple(OBSTACLES), settings=SolverSettings(clearance_samples=41))


TERMS = [
    EndpointTerm(target=(3.3, 3.3, 3.3), weight=1.0),
    ConfigurationTerm(points=((0.5, 0.2, 2.0), (1.0, 1.0, 5.0), (2.0, 2.0, 6.5)),
                      at=(2.5, 5.0, 7.5), weights=(1.0, 2.0, 0.5), weight=0.7),
    DirectionTerm(direction=(0.6, 0.0, 0.8), weight=2.0),
]


@pytest.mark.parametrize("name", ["fig2b", "fig2c", "fig3d"])
@pytest.mark.parametrize("which", [[0], [1], [2], [0, 1, 2]])
def test_objective_gradient_matches_finite_differences(name, which):
    P = problem(name, [TERMS[i] for i in which], u_max=2.2)
    g = rng.uniform(-4, -0.5, P.n)
    ev = P.evaluate(g)
    num = central(lambda x: P.evaluate(x, jac=False).cost, g, 1e-5)
    assert np.max(np.abs(num - ev.grad)) < 1e-7 * max(1.0, np.max(np.abs(ev.grad)))


@pytest.mark.parametrize("name", ["fig2d", "fig3a"])
def test_every_constraint_jacobian_matches_finite_differences(name):
    P = problem(name, TERMS, u_max=2.2, zeta_min=0.3, zeta_max=1.5, direction=(0.0, 0.6, 0.8),
                direction_tolerance=0.3)
    names = [b for b, _ in P.plan.cons.blocks]
    assert names[:4] == ["curvature", "zeta_min", "zeta_max", "direction"]
    assert len(names) == 4 + len(OBSTACLES)
    for _ in range(3):
        g = rng.uniform(-4, -0.5, P.n)
        ev = P.evaluate(g)
        num = central(lambda x: P.evaluate(x, jac=False).g, g, 1e-6)
        for block, sl in P.plan.cons.blocks:
            err = np.abs(num[sl] - ev.dg[sl])
            # signed distances are piecewise smooth: skip samples within eps of a kink
            ok = err < 1e-6 * max(1.0, np.max(np.abs(ev.dg[sl])))
            assert np.mean(ok) > 0.95 if block.startswith("obstacle") else ok.all(), block


def test_batched_and_single_evaluations_agree():
    for name in ("fig2b", "fig3b"):
        P = problem(name, TERMS, u_max=2.2)
        G = rng.uniform(-4, 0, (4, P.n))
        J, g, viol, dev = P.values(G)
        for b in range(4):
            ev = P.evaluate(G[b], jac=False)
            assert ev.cost == pytest.approx(J[b], rel=1e-10, abs=1e-12)
            assert np.allclose(ev.g, g[b], atol=1e-10)
        e, de, gg, dg, _ = P.residuals(G)
        assert np.allclose(np.sum(e * e, axis=1), J, rtol=1e-10)
        assert np.allclose(gg, g, atol=1e-10)
