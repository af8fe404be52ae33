"""Tests of the loaded morphoelastic rod statics (docs/physics.md Sec. 8).

References used here are independent of the solver: closed forms (helix, cantilever, axial bar,
constant-curvature arcs), scipy ``solve_bvp`` for the planar elastica, scipy ``solve_ivp`` for the
3D shooting ODE, quadrature of the loads for the support reactions.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad, simpson, solve_bvp, solve_ivp
from scipy.spatial.transform import Rotation

from twin.model.statics import (
    Perturbation,
    RodFields,
    StaticsError,
    solve_statics,
    statics_sensitivity,
)
from twin.spec.loads import Loads


def skew(x):
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def expm_so3(x):
    return Rotation.from_rotvec(x).as_matrix()


def helix(Z, zeta_hat, u_hat):
    """Closed-form intrinsic shape for constant strains (docs/physics.md Sec. 4)."""
    D, r = [], []
    for z in Z:
        x = z * zeta_hat * np.asarray(u_hat, dtype=float)
        a = np.linalg.norm(x)
        S = skew(x)
        if a < 1e-8:
            J = np.eye(3) + S / 2 + S @ S / 6
        else:
            J = np.eye(3) + (1 - np.cos(a)) / a**2 * S + (a - np.sin(a)) / a**3 * S @ S
        D.append(expm_so3(x))
        r.append(zeta_hat * z * J @ np.array([0.0, 0.0, 1.0]))
    return np.array(D), np.array(r)


def uniform(L=1.0, zeta_hat=1.0, u_hat=(0.0, 0.0, 0.0), K=(1e4, 1.0, 1.0, 0.8), w=1.0):
    return RodFields(
        length=L,
        zeta_hat=lambda Z: np.full(np.shape(Z), zeta_hat),
        u_hat=lambda Z: np.tile(np.asarray(u_hat, dtype=float), (len(Z), 1)),
        stiffness=lambda Z: np.tile(np.asarray(K, dtype=float), (len(Z), 1)),
        weight=lambda Z: np.full(np.shape(Z), w),
    )


def varying(L=10.0):
    """A non-uniform arm: tapered stiffness and weight, quasi-periodic intrinsic strains (the
    shape of two rings with different fiber pitches, docs/physics.md Sec. 3)."""
    R0 = 0.4

    def radius(Z):
        return R0 * (1.0 - 0.3 * Z / L)

    def stiffness(Z):
        R = radius(Z)
        K1 = np.pi * R**4 / 4
        return np.stack([np.pi * R**2, K1, 1.2 * K1, K1 / 1.5], axis=-1)

    def u_hat(Z):
        return np.stack(
            [
                0.15 * np.sin(0.4 * Z) + 0.05,
                -0.12 * np.cos(0.4 * Z) + 0.1 * np.sin(0.9 * Z),
                0.04 + 0.0 * Z,
            ],
            axis=-1,
        )

    return RodFields(
        length=L,
        zeta_hat=lambda Z: 0.92 + 0.03 * np.cos(0.5 * Z),
        u_hat=u_hat,
        stiffness=stiffness,
        weight=lambda Z: np.pi * radius(Z) ** 2,
    )


def gravity_for(fields, number, direction):
    """Gravity vector along ``direction`` that makes ``w L^3 / (E I)`` equal ``number``, with
    the mean weight per length and the smaller mean bending stiffness of ``fields``."""
    d = np.asarray(direction, dtype=float)
    Z = np.linspace(0.0, fields.length, 65)
    w = float(np.mean(fields.weight(Z)))
    K = np.broadcast_to(fields.stiffness(Z), (65, 4))
    unit = w * fields.length**3 / float(min(np.mean(K[:, 1]), np.mean(K[:, 2])))
    return number / unit * d / np.linalg.norm(d)


# ----------------------------------------------------------------------------------------------
# No load: intrinsic shape
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("inextensible", [False, True])
def test_unloaded_rod_is_the_closed_form_helix(inextensible):
    L, zeta_hat, u_hat = 10.0, 0.9, (0.2, -0.1, 0.15)
    res = solve_statics(uniform(L, zeta_hat, u_hat), Loads(), inextensible=inextensible)
    D_ref, r_ref = helix(res.Z, zeta_hat, u_hat)
    # RK4 on r is Simpson's rule here: error ~ L h^4 |zeta_hat u_hat|^4 / 2880 ~ 1e-10.
    assert np.max(np.abs(res.r - r_ref)) < 1e-10 * L
    # The rotation increments are exact for constant strains: only round-off remains.
    assert np.max(np.abs(res.D - D_ref)) < 1e-12
    assert np.max(np.abs(res.m)) == 0.0 and np.max(np.abs(res.n)) == 0.0
    assert res.energy == 0.0
    np.testing.assert_allclose(res.u, np.tile(u_hat, (len(res.Z), 1)), atol=1e-15)
    np.testing.assert_allclose(res.zeta, zeta_hat, rtol=1e-15)


def test_frames_stay_orthonormal_under_load():
    fields = varying()
    res = solve_statics(fields, Loads(gravity=gravity_for(fields, 5.0, (1.0, 0.3, -1.0))))
    err = np.einsum("kji,kjl->kil", res.D, res.D) - np.eye(3)
    assert np.max(np.abs(err)) < 1e-13
    assert np.all(np.abs(np.linalg.det(res.D) - 1.0) < 1e-13)


# ----------------------------------------------------------------------------------------------
# Small loads: linear beam theory
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("inextensible", [False, True])
def test_small_self_weight_matches_cantilever_formula(inextensible):
    L, EI, EA, w = 2.0, 3.0, 3e4, 0.5
    g = 1e-4 * EI / (w * L**3)  # gravity number 1e-4: geometric nonlinearity ~ 1e-9 relative
    res = solve_statics(
        uniform(L, K=(EA, EI, EI, EI / 1.3), w=w),
        Loads(gravity=(-g, 0.0, 0.0)),
        inextensible=inextensible,
    )
    expected = w * g * L**4 / (8 * EI)
    assert res.r[-1, 0] < 0
    # Remaining error: the geometric nonlinearity, measured -3.6 G^2 = -3.6e-11 (it grows
    # 100x at G = 1e-3), plus the axial-stretch coupling (~ w g L / EA ~ 1e-9).
    assert abs(-res.r[-1, 0] / expected - 1) < 1e-9
    assert abs(res.r[-1, 1]) < 1e-15


def test_small_tip_force_matches_cantilever_formula():
    L, EI, P = 1.5, 2.0, 2e-4
    res = solve_statics(uniform(L, K=(1e6, EI, 4 * EI, EI), w=0.0), Loads(tip_force=(0, P, 0)))
    # Bending about d1 (K1 = EI) moves the tip along e2; K2 = 4 EI must not enter.
    assert abs(res.r[-1, 1] / (P * L**3 / (3 * EI)) - 1) < 1e-7
    # Moments are converged to tol * max(K) / L in absolute terms (the solver's criterion).
    np.testing.assert_allclose(
        res.base_moment, [-P * res.r[-1, 2], 0.0, 0.0], rtol=0, atol=1e-10 * 4 * EI / L
    )


def test_axial_tip_force_stretches_multiplicatively():
    L, zeta_hat, EA, P = 2.0, 1.2, 50.0, 2.5  # P / EA = 5 %: a large stretch, still exact
    fields = uniform(L, zeta_hat, K=(EA, 1.0, 1.0, 1.0), w=0.0)
    res = solve_statics(fields, Loads(tip_force=(0, 0, P)))
    # zeta = zeta_hat (1 + P / K0) is constant: RK4 integrates r exactly.
    assert res.r[-1, 2] == pytest.approx(zeta_hat * L * (1 + P / EA), rel=1e-14)
    assert res.r[-1, 2] - zeta_hat * L == pytest.approx(zeta_hat * L * P / EA, rel=1e-12)
    np.testing.assert_allclose(res.zeta, zeta_hat * (1 + P / EA), rtol=1e-14)
    # Stretch energy: L zeta_hat K0 (P/K0)^2 / 2 (psi per reference length, see docstring).
    assert res.energy == pytest.approx(0.5 * zeta_hat * L * P**2 / EA, rel=1e-12)
    res_inext = solve_statics(fields, Loads(tip_force=(0, 0, P)), inextensible=True)
    assert res_inext.r[-1, 2] == pytest.approx(zeta_hat * L, rel=1e-14)
    assert res_inext.energy == 0.0


def test_hanging_rod_stretches_under_its_own_weight():
    L, EA, w, g = 3.0, 40.0, 2.0, 1.5  # gravity along +d3: the rod hangs, tension w g (L - Z)
    res = solve_statics(uniform(L, K=(EA, 1.0, 1.0, 1.0), w=w), Loads(gravity=(0, 0, g)))
    # integral_0^L (1 + w g (L - Z) / EA) dZ, exact for RK4 (linear integrand).
    assert res.r[-1, 2] == pytest.approx(L + w * g * L**2 / (2 * EA), rel=1e-14)
    np.testing.assert_allclose(res.n[:, 2], w * g * (L - res.Z), rtol=1e-13, atol=1e-13)


def test_energy_is_half_the_work_for_a_linear_cantilever():
    L, EI, EA, w = 1.0, 1.0, 1e3, 1.0
    g, P = 1e-4, 2e-4
    res = solve_statics(
        uniform(L, K=(EA, EI, EI, 0.7), w=w), Loads(gravity=(-g, 0, 0), tip_force=(0, P, 0))
    )
    disp = res.r - np.stack([0 * res.Z, 0 * res.Z, res.Z], axis=-1)
    work = P * disp[-1, 1] + simpson(w * (-g) * disp[:, 0], x=res.Z)
    # Clapeyron (E = W / 2) holds for the linear problem; nonlinearity ~ (load)^2 ~ 1e-8.
    assert res.energy == pytest.approx(0.5 * work, rel=1e-6)


def test_energy_is_consistent_with_the_constitutive_law_at_large_deflection():
    """For dead loads the total potential Pi(P) = E(P) - P . (r_L(P) - r_L(0)) is stationary at
    equilibrium, so dPi/dP = -(r_L - r_L(0)) exactly (envelope theorem), even far from linear.
    This fails if the energy density is not the potential of the constitutive law."""
    fields = uniform(1.0, zeta_hat=1.1, u_hat=(0.4, -0.2, 0.3), K=(40.0, 1.0, 1.4, 0.8), w=0.0)
    direction = np.array([1.0, -2.0, 0.5]) / np.sqrt(5.25)
    r0 = solve_statics(fields, Loads(), n_steps=400).r[-1]

    def pi(P):
        res = solve_statics(fields, Loads(tip_force=P * direction), n_steps=400, tol=1e-13)
        return res.energy - P * direction @ (res.r[-1] - r0), res

    P, dP = 2.0, 1e-3
    _, res = pi(P)
    dpi = (pi(P + dP)[0] - pi(P - dP)[0]) / (2 * dP)
    expected = -direction @ (res.r[-1] - r0)
    assert abs(expected) > 0.3  # genuinely large deflection
    assert dpi == pytest.approx(expected, rel=1e-7, abs=1e-8)


# ----------------------------------------------------------------------------------------------
# Large deflection: the classical elastica
# ----------------------------------------------------------------------------------------------


def elastica_tip(load):
    """Planar inextensible cantilever with a transverse dead tip load, P L^2 / EI = ``load``:
    theta'' = -load cos(theta), theta(0) = 0, theta'(1) = 0; x' = cos, y' = sin."""
    s = np.linspace(0.0, 1.0, 201)

    def rhs(_, y):
        return np.vstack([y[1], -load * np.cos(y[0]), np.cos(y[0]), np.sin(y[0])])

    def bc(a, b):
        return np.array([a[0], b[1], a[2], a[3]])

    guess = np.zeros((4, s.size))
    guess[2] = s
    sol = solve_bvp(rhs, bc, s, guess, tol=1e-10, max_nodes=100000)
    assert sol.status == 0
    return sol.y[2, -1], sol.y[3, -1]


@pytest.mark.parametrize("load", [1.0, 5.0])
def test_large_deflection_matches_the_elastica(load):
    L, EI = 2.0, 0.5
    P = load * EI / L**2
    res = solve_statics(
        uniform(L, K=(1.0, EI, EI, EI), w=0.0), Loads(tip_force=(-P, 0, 0)), inextensible=True
    )
    x_tip, y_tip = elastica_tip(load)
    if load == 1.0:  # Bisshopp & Drucker's table (checked against the solve_bvp above)
        assert (y_tip, x_tip) == pytest.approx((0.30172, 0.94357), abs=1e-5)
    # RKMK4 error at 200 steps: 4e-12 (load 1), 6e-11 (load 5), falling as n^-4 onto the
    # solve_bvp values.
    assert res.r[-1, 2] / L == pytest.approx(x_tip, abs=1e-9)
    assert -res.r[-1, 0] / L == pytest.approx(y_tip, abs=1e-9)


# ----------------------------------------------------------------------------------------------
# Accuracy: convergence order and the continuous ODE
# ----------------------------------------------------------------------------------------------


def test_convergence_order_is_four():
    fields = varying()
    loads = Loads(
        gravity=gravity_for(fields, 5.0, (1.0, 0.0, -0.5)),
        tip_force=(0.0, 2e-4, 0.0),
        tip_moment=(1e-4, 0.0, 2e-4),
    )

    def state(n):
        res = solve_statics(fields, loads, n_steps=n, tol=1e-13)
        return np.concatenate([res.r[-1], res.D[-1].ravel(), res.base_moment / 0.02])

    ref = state(640)
    errors = [np.max(np.abs(state(n) - ref)) for n in (10, 20, 40)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.7) & (orders < 4.4)), (errors, orders)


def test_solution_satisfies_the_continuous_ode():
    """Shoot the continuous equations with an adaptive scipy integrator from the support
    moment found by the solver: it must reproduce the centerline, frames and the tip moment."""
    fields = varying()
    g = gravity_for(fields, 8.0, (-1.0, 0.5, -0.2))
    loads = Loads(
        gravity=g, tip_mass=0.05, tip_force=(1e-3, 0.0, 2e-3), tip_moment=(0.0, 1e-3, 5e-4)
    )
    res = solve_statics(fields, loads, n_steps=400, tol=1e-13)
    L = fields.length

    def n_of(z):
        W = quad(lambda s: float(fields.weight(np.array([s]))[0]), z, L, epsabs=1e-14)[0]
        return loads.tip_load + W * g

    def rhs(z, y):
        D = y[3:12].reshape(3, 3)
        m = y[12:]
        Zs = np.array([z])
        zh = fields.zeta_hat(Zs)[0]
        K = fields.stiffness(Zs)[0]
        n = n_of(z)
        u = fields.u_hat(Zs)[0] + (D.T @ m) / K[1:]
        zeta = zh * (1 + n @ D[:, 2] / K[0])
        rp = zeta * D[:, 2]
        return np.concatenate([rp, (zh * D @ skew(u)).ravel(), -np.cross(rp, n)])

    y0 = np.concatenate([np.zeros(3), np.eye(3).ravel(), res.base_moment])
    sol = solve_ivp(rhs, (0, L), y0, method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
    Y = sol.sol(res.Z).T
    # Budget: RKMK4 error at 400 steps (~1e-9 of L) amplified by the shooting sensitivity.
    assert np.max(np.abs(Y[:, :3] - res.r)) < 1e-7 * L
    assert np.max(np.abs(Y[:, 3:12] - res.D.reshape(-1, 9))) < 1e-7
    m_scale = np.max(np.abs(res.m))
    assert np.max(np.abs(Y[:, 12:] - res.m)) < 1e-7 * m_scale
    assert np.max(np.abs(Y[-1, 12:] - loads.tip_moment)) < 1e-7 * m_scale


# ----------------------------------------------------------------------------------------------
# Anisotropy, symmetry, equilibrium
# ----------------------------------------------------------------------------------------------


def test_twisting_moment_only_twists_with_the_torsional_stiffness():
    L, K = 2.0, (100.0, 1.0, 2.0, 0.4)
    T = 0.3
    res = solve_statics(uniform(L, K=K, w=0.0), Loads(tip_moment=(0, 0, T)))
    np.testing.assert_allclose(res.r[:, :2], 0.0, atol=1e-15)
    np.testing.assert_allclose(res.r[:, 2], res.Z, rtol=1e-14)
    angle = T / K[3] * res.Z
    np.testing.assert_allclose(res.D, [expm_so3([0, 0, a]) for a in angle], atol=1e-13)
    np.testing.assert_allclose(res.u, np.tile([0, 0, T / K[3]], (len(res.Z), 1)), atol=1e-14)
    assert res.energy == pytest.approx(0.5 * T**2 / K[3] * L, rel=1e-12)


@pytest.mark.parametrize("axis", [0, 1])
def test_bending_moment_bends_into_an_arc_with_its_own_stiffness(axis):
    L, K, M = 2.0, (100.0, 1.0, 2.5, 0.4), 0.7
    moment = np.zeros(3)
    moment[axis] = M
    res = solve_statics(uniform(L, K=K, w=0.0), Loads(tip_moment=moment), inextensible=True)
    u = moment / np.array(K[1:])  # constant body curvature M / K1 or M / K2
    D_ref, r_ref = helix(res.Z, 1.0, u)
    assert np.max(np.abs(res.r - r_ref)) < 1e-10 * L
    assert np.max(np.abs(res.D - D_ref)) < 1e-12


def test_gravity_and_base_rotate_together():
    fields = varying()
    loads = Loads(
        gravity=gravity_for(fields, 5.0, (0.0, -1.0, -0.3)),
        tip_mass=0.02,
        tip_force=(1e-3, 0.0, 0.0),
        tip_moment=(0.0, 0.0, 1e-3),
    )
    ref = solve_statics(fields, loads)
    Q = Rotation.from_rotvec([0.7, -1.9, 0.4]).as_matrix()
    p = np.array([0.3, -2.0, 1.0])
    rot = solve_statics(
        fields,
        Loads(
            gravity=Q @ loads.gravity,
            tip_mass=loads.tip_mass,
            tip_force=Q @ loads.tip_force,
            tip_moment=Q @ loads.tip_moment,
        ),
        base_position=p,
        base_frame=Q,
    )
    L = fields.length
    assert np.max(np.abs(rot.r - (ref.r @ Q.T + p))) < 1e-10 * L
    assert np.max(np.abs(rot.D - Q[None] @ ref.D)) < 1e-10
    scale = np.max(np.abs(ref.m))
    assert np.max(np.abs(rot.m - ref.m @ Q.T)) < 1e-10 * scale
    np.testing.assert_allclose(rot.n, ref.n @ Q.T, atol=1e-14)
    assert rot.energy == pytest.approx(ref.energy, rel=1e-9)
    # And the sag really depends on the gravity direction relative to the arm.
    other = solve_statics(fields, Loads(gravity=Q @ loads.gravity))
    assert np.max(np.abs(other.r - ref.r)) > 0.1 * L


def test_support_reactions_balance_the_loads():
    fields = varying()
    g = gravity_for(fields, 10.0, (0.2, -1.0, 0.4))
    loads = Loads(gravity=g, tip_mass=0.1, tip_force=(2e-3, 1e-3, 0.0), tip_moment=(0, 1e-3, 0))
    p = np.array([1.0, 2.0, 3.0])
    res = solve_statics(fields, loads, base_position=p, n_steps=300)
    L = fields.length
    mass = quad(lambda z: float(fields.weight(np.array([z]))[0]), 0, L, epsabs=1e-14)[0]
    tip = loads.tip_force + loads.tip_mass * g
    np.testing.assert_allclose(res.base_force, mass * g + tip, rtol=1e-12)
    # Moment of the loads about the clamp from the loaded shape alone (Simpson on the nodes).
    arm = res.r - p
    dist = np.cross(arm, fields.weight(res.Z)[:, None] * g[None, :])
    expected = loads.tip_moment + np.cross(arm[-1], tip) + simpson(dist, x=res.Z, axis=0)
    scale = np.linalg.norm(expected)
    assert np.linalg.norm(res.base_moment - expected) < 1e-8 * scale
    # Internal moment at every node: the same balance over the distal part.
    k = 120
    arm_k = res.r[k:] - res.r[k]
    dist_k = np.cross(arm_k, fields.weight(res.Z[k:])[:, None] * g[None, :])
    m_k = loads.tip_moment + np.cross(arm_k[-1], tip) + simpson(dist_k, x=res.Z[k:], axis=0)
    assert np.linalg.norm(res.m[k] - m_k) < 1e-8 * scale


@pytest.mark.parametrize("number", [10.0, 20.0])
def test_strong_gravity_converges(number):
    fields = uniform(1.0, u_hat=(1.0, 0.5, 0.3), K=(1e3, 1.0, 1.0, 0.8))
    res = solve_statics(fields, Loads(gravity=(-number, 0.0, 0.0)))
    assert res.converged and res.residual <= 1e-10
    assert res.stable  # a hanging, curled arm is stable
    # The Newton Jacobian is O(h^2)-accurate, so each iteration contracts the residual by
    # >= 100x near the solution: 4-5 iterations here; a wrong Jacobian shows up as more.
    assert res.iterations <= 6
    # The tip hangs far below the unloaded tip (gravity number 20 folds the arm over).
    free = solve_statics(fields, Loads())
    assert free.r[-1, 0] - res.r[-1, 0] > 0.3


# ----------------------------------------------------------------------------------------------
# Stability: Greenhill's heavy column
# ----------------------------------------------------------------------------------------------


def column(eps=0.0, K2=1.0):
    """An upright clamped column under its own weight (gravity -e3 along the arm)."""
    return uniform(1.0, u_hat=(eps, 0.0, 0.0), K=(1e4, 1.0, K2, 0.8))


@pytest.mark.parametrize(
    ("K2", "number", "modes"),
    [
        # Greenhill: a heavy clamped column buckles at rho g A L^3 / EI = 7.837 (and again at
        # 55.98). A round section buckles in two planes at once: double conjugate points.
        (1.0, 7.7, 0),
        (1.0, 8.0, 2),
        (1.0, 55.0, 2),
        (1.0, 57.0, 4),
        # K2 = 2 K1: the weak plane at 7.837, the stiff plane at 2 x 7.837 = 15.67.
        (2.0, 8.0, 1),
        (2.0, 15.4, 1),
        (2.0, 16.0, 2),
    ],
)
def test_straight_column_loses_stability_at_greenhills_load(K2, number, modes):
    # The straight column is an equilibrium at every load (without seek_stable the solver keeps
    # it: no imperfection) but the Jacobi test must see the unstable modes appear at the
    # classical loads, and the result must say that it is unstable.
    res = solve_statics(column(K2=K2), Loads(gravity=(0, 0, -number)), seek_stable=False)
    np.testing.assert_allclose(res.r[:, :2], 0.0, atol=1e-15)
    assert res.unstable_modes == modes
    assert res.stable is (modes == 0)
    assert not res.left_unstable_branch
    assert res.note.startswith("UNSTABLE") if modes else res.note == ""


@pytest.mark.parametrize(("factor", "modes"), [(0.97, 0), (1.03, 1)])
def test_deep_cantilever_buckles_laterally_at_prandtls_load(factor, modes):
    """Lateral-torsional buckling (Prandtl 1899): a tip force bending a deep cantilever in its
    stiff plane buckles it sideways at P L^2 = 4.0126 sqrt(B C) (weak bending B, torsion C;
    the stiff-plane stiffness A = 1000 B shifts this by ~1e-3). The pre-buckling state carries
    a large bending moment, which the canonical momentum of the Jacobi test accounts for."""
    B, C = 1.0, 0.8
    P = factor * 4.0126 * np.sqrt(B * C)
    fields, loads = uniform(1.0, K=(1e6, 1000 * B, B, C), w=0.0), Loads(tip_force=(0, P, 0))
    res = solve_statics(fields, loads, seek_stable=False)
    assert abs(res.r[-1, 0]) < 1e-15  # no lateral deflection: the in-plane branch
    assert res.unstable_modes == modes
    # By default the solver leaves the unstable in-plane branch for the laterally buckled one.
    seek = solve_statics(fields, loads)
    assert seek.stable and seek.left_unstable_branch is bool(modes)
    assert bool(abs(seek.r[-1, 0]) > 0.05) == bool(modes)  # measured 0.156 L sideways at 1.03


def test_jacobi_frames_are_lagrangian():
    """The stability count relies on the Jacobi frames spanning Lagrangian planes
    (X^T J X = 0), true only with the canonical momentum p = D^T mu + [m_b]_x xi / 2."""
    from twin.model.statics.grid import build_grid
    from twin.model.statics.solve import evaluate
    from twin.model.statics.stability import jacobi_frames

    fields = uniform(1.0, u_hat=(1.0, 0.5, 0.3), K=(1e3, 1.0, 1.3, 0.8))
    loads = Loads(gravity=(-20.0, 3.0, 0.0), tip_force=(0.0, 2.0, 1.0))
    res = solve_statics(fields, loads)
    assert np.max(np.abs(res.m)) > 1.0  # strongly pre-stressed
    ev = evaluate(build_grid(fields, loads, res.n_steps, False), 1.0, res.D, res.m)
    X = jacobi_frames(ev.T, res.D, res.m)
    X = X / np.linalg.norm(X, axis=1, keepdims=True)
    J = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.eye(3), np.zeros((3, 3))]])
    # The transfer matrices are symplectic to O(h^3) per interval (measured 1e-5 here).
    assert np.max(np.abs(np.swapaxes(X, -1, -2) @ J @ X)) < 1e-3


@pytest.mark.parametrize("number", [10.0, 30.0])
def test_imperfect_column_ends_on_the_stable_buckled_branch(number):
    fields = column(eps=1e-3)
    res = solve_statics(fields, Loads(gravity=(0, 0, -number)))
    assert res.stable
    # It sags the way the imperfection leans (u_hat1 > 0 bends the tip toward -e2), far from
    # the unstable near-straight equilibrium that a single full-load Newton solve finds.
    assert res.r[-1, 1] < -0.5
    near_straight = solve_statics(fields, Loads(gravity=(0, 0, -number)), check_stability=False)
    assert abs(near_straight.r[-1, 1]) < 0.01
    assert near_straight.unstable_modes is None


def test_stability_is_not_judged_under_a_dead_tip_moment():
    res = solve_statics(uniform(w=0.0), Loads(tip_moment=(0.1, 0.0, 0.0)))
    assert res.unstable_modes is None and res.stable is None


# ----------------------------------------------------------------------------------------------
# Sensitivities, warm start, errors
# ----------------------------------------------------------------------------------------------


def test_sensitivities_match_finite_differences():
    base = varying()
    L = base.length
    du = np.array([0.02, -0.01, 0.015])

    def fields_at(t):
        return RodFields(
            length=L,
            zeta_hat=lambda Z: base.zeta_hat(Z) + t[0] * 0.05 * np.cos(Z / L),
            u_hat=lambda Z: base.u_hat(Z) + t[1] * du[None, :] * (1 + Z[:, None] / L),
            stiffness=base.stiffness,
            weight=base.weight,
        )

    g0 = gravity_for(base, 5.0, (1.0, 0.0, -1.0))
    dg = np.array([0.0, 0.3, 0.1]) * np.linalg.norm(g0)
    dF = np.array([0.0, 0.0, 1e-3])

    def loads_at(t):
        return Loads(gravity=g0 + t[2] * dg, tip_mass=0.02, tip_force=(1e-3, 0, 0) + t[3] * dF)

    zero = np.zeros(4)
    res = solve_statics(fields_at(zero), loads_at(zero), tol=1e-13)
    pert = [
        Perturbation(zeta_hat=lambda Z: 0.05 * np.cos(Z / L)),
        Perturbation(u_hat=lambda Z: du[None, :] * (1 + Z[:, None] / L)),
        Perturbation(gravity=dg),
        Perturbation(tip_force=dF),
    ]
    sens = statics_sensitivity(fields_at(zero), loads_at(zero), res, pert)
    eps = 1e-5
    for j in range(4):
        t = np.zeros(4)
        t[j] = eps
        hi = solve_statics(fields_at(t), loads_at(t), tol=1e-13)
        lo = solve_statics(fields_at(-t), loads_at(-t), tol=1e-13)
        dr = (hi.r - lo.r) / (2 * eps)
        dm = (hi.m - lo.m) / (2 * eps)
        dD = (hi.D - lo.D) / (2 * eps)
        rot = np.array([skew(w) @ D for w, D in zip(sens.rotation[j], res.D, strict=True)])
        # Central differences: truncation ~eps^2, solver noise ~1e-13 / eps ~ 1e-8.
        assert np.max(np.abs(sens.r[j] - dr)) < 1e-6 * np.max(np.abs(dr)), j
        assert np.max(np.abs(sens.m[j] - dm)) < 1e-6 * np.max(np.abs(dm)), j
        assert np.max(np.abs(rot - dD)) < 1e-6 * np.max(np.abs(dD)), j
        assert np.max(np.abs(dr)) > 1e-3  # the perturbation does move the arm


def test_warm_start_reuses_a_nearby_solution():
    fields = varying()
    loads = Loads(gravity=gravity_for(fields, 5.0, (1.0, 0.0, -1.0)))
    cold = solve_statics(fields, loads)
    again = solve_statics(fields, loads, warm_start=cold)
    assert again.iterations == 0
    np.testing.assert_array_equal(again.r, cold.r)
    nearby = Loads(gravity=tuple(1.02 * np.asarray(loads.gravity)))
    warm = solve_statics(fields, nearby, warm_start=cold)
    ref = solve_statics(fields, nearby)
    assert warm.iterations < ref.iterations
    assert np.max(np.abs(warm.r - ref.r)) < 1e-9 * fields.length


def test_non_convergence_raises_statics_error():
    fields = uniform(1.0, K=(1e3, 1.0, 1.0, 0.8))
    with pytest.raises(StaticsError, match=r"load factor 0 .*residual") as info:
        solve_statics(fields, Loads(gravity=(-20.0, 0, 0)), max_iter=1, max_halvings=0)
    assert isinstance(info.value, RuntimeError)
    assert info.value.load_factor == 0.0
    assert info.value.residual > 1e-10


def test_invalid_inputs_are_rejected():
    with pytest.raises(ValueError, match="zeta_hat"):
        solve_statics(uniform(zeta_hat=-0.1), Loads())
    with pytest.raises(ValueError, match="stiffness"):
        solve_statics(uniform(K=(1.0, 0.0, 1.0, 1.0)), Loads())
    with pytest.raises(ValueError, match="u_hat"):
        bad = RodFields(
            1.0,
            lambda Z: 1.0 + 0 * Z,
            lambda Z: np.zeros((len(Z), 2)),
            lambda Z: np.ones((len(Z), 4)),
            lambda Z: 0 * Z,
        )
        solve_statics(bad, Loads())
    with pytest.raises(ValueError, match="base_frame"):
        solve_statics(uniform(), Loads(), base_frame=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="gravity"):
        Loads(gravity=(1.0, 2.0))
    with pytest.raises(ValueError, match="n_steps"):
        solve_statics(uniform(), Loads(), n_steps=0)
