"""Tapered arms (docs/physics.md Sec. 5): the radial-integral deltas against the printed closed
forms in 60-digit arithmetic, their limits, the Z-varying strains and the sixth-order shape
integrator."""

import dataclasses

import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import quad

from tests.reference import shape_ivp
from twin.model.activation import fourier_coefficients
from twin.model.deltas import deltas, tapered_deltas
from twin.model.kinematics import curvature_torsion, intrinsic_shape
from twin.model.section import section
from twin.model.strains import (
    NonPhysicalActivation,
    fiber_phase,
    intrinsic_strains,
    strain_field,
    u_hat,
    zeta_hat,
)
from twin.spec.arm import Arm, RadiusProfile, Ring


def literal(R1, R2, ca, cp, beta, nu):
    """docs/physics.md Sec. 5 closed forms, as printed, in mpmath."""
    R1, R2, ca, cp, beta, nu = (mp.mpf(v) for v in (R1, R2, ca, cp, beta, nu))
    s = mp.sin(beta)
    C2 = -1 + nu + (1 + nu) * mp.cos(2 * beta)
    LA = mp.log((1 + R1**2 * ca**2) / (1 + R2**2 * ca**2))
    LP = mp.log((1 + R1**2 * cp**2) / (1 + R2**2 * cp**2))
    TA = mp.atan(R1 * ca) - mp.atan(R2 * ca)
    TP = mp.atan(R1 * cp) - mp.atan(R2 * cp)
    if ca == 0:
        d0 = 2 * nu * (R1**2 - R2**2) - 2 * (1 + nu) * LP / cp**2
        d1 = 2 * nu * (R1**3 - R2**3) + 6 * (1 + nu) * (TP + (R2 - R1) * cp) / cp**3
        return d0, d1, mp.mpf(0)
    d0 = (-4 * (1 + nu) * LA * s * cp**3 * ca + 4 * (1 + nu) * LP * s * cp * ca**3
          - 2 * (1 + nu) * LP * s**2 * ca**4
          - cp**2 * ca**2 * (2 * (1 + nu) * (LP - LA) + (R1**2 - R2**2) * C2 * ca**2)
          + cp**4 * (2 * (1 + nu) * LA * s**2 + (R1**2 - R2**2) * C2 * ca**2)
          ) / (cp**2 * ca**2 * (cp**2 - ca**2))
    d1 = (6 * (1 + nu) * TP * s**2 * ca**5 + 12 * (1 + nu) * s * cp**4 * ca * (TA + (R2 - R1) * ca)
          - 6 * (1 + nu) * s * cp * ca**4 * (2 * TP + (R1 - R2) * s * ca)
          + 6 * (1 + nu) * cp**2 * ca**3 * (TP + 2 * (R1 - R2) * s * ca)
          - cp**3 * ca**2 * (6 * (1 + nu) * TA + (R1**3 - R2**3) * C2 * ca**3)
          + cp**5 * (-6 * (1 + nu) * TA * s**2 + 6 * (R1 - R2) * (1 + nu) * s**2 * ca
                     + (R1**3 - R2**3) * C2 * ca**3)) / (cp**3 * ca**3 * (cp**2 - ca**2))
    i = mp.mpc(0, 1)
    q = mp.sqrt(mp.mpc(cp**2 - ca**2))
    S1 = mp.sqrt(mp.mpc(1 + R1**2 * cp**2)) * q
    S2 = mp.sqrt(mp.mpc(1 + R2**2 * cp**2)) * q

    def P(R):
        return 6 * s * cp**2 * ca - 6 * cp * ca**2 + 4 * s * ca**3 - 2 * R**2 * s * cp**2 * ca**3

    br = (-3 * cp**3 * (s * cp - ca) * (mp.atan((i * R1 * cp**2 + ca) / S1)
                                         - mp.atan((i * R2 * cp**2 + ca) / S2)
                                         - i * mp.atanh((R1 * cp**2 + i * ca) / S1)
                                         + i * mp.atanh((R2 * cp**2 + i * ca) / S2))
          + P(R1) * S1 - P(R2) * S2)
    d3 = mp.re(mp.cos(beta) / (cp**3 * ca**3 * q) * br)
    return d0, d1, d3


# (R1, R2, ca, cp, beta, nu): taper in both senses, both handednesses, solid and thin rings,
# steep fibers, out-of-plane fibers, cp close to +-ca and small cp
CASES = [
    (0.3, 0.4, 1.0, 0.3, 0.0, 0.5), (0.3, 0.4, 1.0, 0.3, 0.3, 0.5), (0.0, 0.4, -2.0, 0.5, 0.2, 0.3),
    (0.2, 0.4, 0.5, -0.1, -0.4, 0.45), (0.1, 0.4, 5.0, 0.2, 0.1, 0.5),
    (0.39, 0.4, 2.0, -0.7, 0.0, -0.5), (0.1, 0.4, 14.0, 0.5, 0.1, 0.5),
    (0.3, 0.4, 1.0, 0.999, 0.0, 0.5), (0.3, 0.4, 1.0, -1.001, 0.2, 0.5),
    (0.3, 0.4, 1.0, 1e-2, 0.0, 0.5), (0.3, 0.4, 1.0, 1e-4, 0.1, 0.5),
    (0.3, 0.4, -1.0, -1e-6, 0.1, 0.5), (0.3, 0.4, 1e-5, 0.5, 0.0, 0.5),
    (0.3, 0.4, 0.0, 0.3, 0.1, 0.5), (0.0, 0.4, 0.0, -2.0, 0.0, 0.2),
]


@pytest.mark.parametrize("R1,R2,ca,cp,beta,nu", CASES)
def test_tapered_deltas_match_literal_formulas(R1, R2, ca, cp, beta, nu):
    mp.mp.dps = 60
    got = tapered_deltas(R1, R2, ca, cp, beta, nu)
    ref = literal(R1, R2, ca, cp, beta, nu)
    for g, r, scale in zip(got, ref, (R2**2, R2**3, R2**3), strict=True):
        assert abs(float(g) - float(r)) <= 1e-13 * scale, (float(g), float(r))


@pytest.mark.parametrize("alpha", [0.0, 1e-9, 1e-3, np.pi / 8, -np.pi / 5, 1.3])
@pytest.mark.parametrize("R1,R2,nu", [(0.3, 0.4, 0.5), (0.0, 0.4, 0.3), (0.39, 0.4, -0.5)])
def test_cp_to_zero_limit_is_the_untapered_model(R1, R2, nu, alpha):
    """cp -> 0, beta~ = 0: delta0, delta1 -> 2x, delta3 -> 3/(1+nu) x the Sec. 3 deltas, smoothly
    through cp = 0 (no division by cp anywhere)."""
    d0, d1, d3 = deltas(R1, R2, alpha, nu)
    ca = np.tan(alpha) / R2
    for cp in (0.0, 1e-300, -1e-12, 1e-8, -1e-6):
        t0, t1, t3 = tapered_deltas(R1, R2, ca, cp, 0.0, nu)
        assert abs(t0 - 2 * d0) <= 1e-14 * R2**2 + abs(cp) * R2**3
        assert abs(t1 - 2 * d1) <= 1e-14 * R2**3 + abs(cp) * R2**4
        assert abs(t3 - 3 / (1 + nu) * d3) <= 1e-14 * R2**3 + abs(cp) * R2**4
    # and the four loads of Sec. 5 equal those of Sec. 3 (H0: pi/4 vs pi/2, H1, H2: pi/6 vs pi/3,
    # H3: pi/6 vs pi/(2 (1+nu)))
    t0, t1, t3 = tapered_deltas(R1, R2, ca, 0.0, 0.0, nu)
    np.testing.assert_allclose([t0 / 4, t1 / 6, t3 / 6],
                               [d0 / 2, d1 / 3, d3 / (2 * (1 + nu))], rtol=1e-13, atol=1e-17)


def test_axial_limits():
    R1, R2, nu = 0.3, 0.4, 0.5
    for cp in (0.0, 1e-10, 1e-5, -1e-3):
        d0, d1, d3 = tapered_deltas(R1, R2, 0.0, cp, 0.2, nu)
        assert abs(d0 - 2 * (R2**2 - R1**2)) <= 1e-14 + cp**2
        assert abs(d1 - 2 * (R2**3 - R1**3)) <= 1e-14 + cp**2
        assert d3 == 0.0
    # a finite taper: the printed axial formulas
    mp.mp.dps = 60
    for cp in (0.05, 0.5, -1.5):
        got = tapered_deltas(R1, R2, 0.0, cp, 0.0, nu)
        ref = literal(R1, R2, 0.0, cp, 0.0, nu)
        assert abs(got[0] - float(ref[0])) < 1e-15 and abs(got[1] - float(ref[1])) < 1e-15


def linear_arm(eps=0.6, beta=0.0, alpha=(0.0, np.pi / 8), **kw):
    """Two rings whose radii all shrink by (1 - eps Z/L)."""
    f = 1 - eps
    return Arm(length=10.0, name="taper", rings=(
        Ring(0.2, 0.3, alpha[0], inner_radius_tip=0.2 * f, outer_radius_tip=0.3 * f,
             fiber_angle_out_of_plane=beta),
        Ring(0.3, 0.4, alpha[1], inner_radius_tip=0.3 * f, outer_radius_tip=0.4 * f)), **kw)


def table_arm():
    """Tabulated (PCHIP) profiles with interior nodes, fibers of both handednesses, beta~ != 0."""
    p0 = RadiusProfile(Z=(0.0, 3.0, 7.0, 10.0), inner=(0.2, 0.17, 0.12, 0.1),
                       outer=(0.3, 0.26, 0.2, 0.15))
    p1 = RadiusProfile(Z=(0.0, 3.0, 7.0, 10.0), inner=(0.3, 0.26, 0.2, 0.15),
                       outer=(0.4, 0.33, 0.27, 0.2))
    return Arm(length=10.0, name="table", rings=(
        Ring(0.2, 0.3, -np.pi / 8, profile=p0, fiber_angle_out_of_plane=0.1),
        Ring(0.3, 0.4, np.pi / 5, profile=p1)))


GAMMA = np.array([-1.0, -0.5, -2.0, -0.3, -1.0, -0.2])


def test_uniform_arm_takes_the_constant_section_fast_path():
    arm = linear_arm(eps=0.0)
    assert not arm.tapered and strain_field(arm).uniform
    assert not strain_field(linear_arm()).uniform
    assert linear_arm(eps=0.0, beta=0.1).tapered  # beta~ needs the Sec. 5 model


@pytest.mark.parametrize("name", ["fig2b", "fig2c", "fig3c"])
def test_fast_path_equals_the_general_factors(arms, name):
    """The constant-section fast path against the general (Sec. 5) path on the same uniform arm
    (cp = 0, beta~ = 0): quadrature deltas, local sections and the phase integral per Z."""
    arm = arms[name]
    fast = strain_field(arm)
    general = dataclasses.replace(fast, uniform=False, single_rate=False)
    Z = np.linspace(0, arm.length, 9)
    p_fast, p_gen = fast.factors(Z), general.factors(Z)
    for a, b in ((p_fast.c_zeta, p_gen.c_zeta), (p_fast.c_bend, p_gen.c_bend),
                 (p_fast.c_twist, p_gen.c_twist), (p_fast.theta, p_gen.theta),
                 (p_fast.theta_rate, p_gen.theta_rate)):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15)
    coef = np.random.default_rng(3).uniform(-2, 2, (4, len(arm.rings), 3))
    np.testing.assert_allclose(zeta_hat(fast, coef, Z), zeta_hat(general, coef, Z), rtol=1e-13)
    np.testing.assert_allclose(u_hat(fast, coef, Z), u_hat(general, coef, Z), rtol=1e-12,
                               atol=1e-14)


def test_vanishing_taper_equals_untapered_model():
    base = linear_arm(eps=0.0)
    Z = np.linspace(0, 10, 11)
    s0 = intrinsic_shape(base, GAMMA, Z)
    for eps, tol in ((1e-12, 1e-10), (1e-6, 1e-4)):
        arm = linear_arm(eps=eps)
        st = intrinsic_strains(arm, GAMMA, Z)
        assert st.zeta_hat.shape == (11,)
        np.testing.assert_allclose(st.zeta_hat, s0.zeta_hat, atol=tol)
        np.testing.assert_allclose(st.u_hat, s0.u_hat, atol=tol)
        s = intrinsic_shape(arm, GAMMA, Z)
        np.testing.assert_allclose(s.r, s0.r, atol=tol * 10)
        np.testing.assert_allclose(s.D, s0.D, atol=tol)


def test_strains_vary_along_a_tapered_arm():
    arm = table_arm()
    Z = np.linspace(0, 10, 21)
    st = intrinsic_strains(arm, np.stack([GAMMA, 0.5 * GAMMA]), Z)
    assert st.zeta_hat.shape == (2, 21) and st.u_hat.shape == (2, 21, 3)
    assert np.ptp(st.zeta_hat[0]) > 1e-3  # zeta_hat(Z) is not constant
    # the section and the phase follow the local radii
    sec = section(arm, [0.0, 10.0])
    np.testing.assert_allclose(sec.K[:, 1], np.pi * np.array([0.4, 0.2]) ** 4 / 4, rtol=1e-14)
    z = zeta_hat(strain_field(arm), np.zeros((2, 3)), Z)
    assert z.shape == (21,) and np.all(z == 1.0)  # no activation, no stretch: at every Z


def test_fiber_phase_linear_closed_form_and_table_quadrature():
    Z = np.array([0.0, 1e-9, 2.5, 10.0])
    for arm in (linear_arm(), linear_arm(eps=1e-9), table_arm()):
        for i, ring in enumerate(arm.rings):
            th, rate = fiber_phase(arm, i, Z)

            def integrand(s, ring=ring, arm=arm):
                R2 = ring.radii(np.array([s]), arm.length)[1][0]
                dR2 = ring.radii(np.array([s]), arm.length, 1)[1][0]
                return np.tan(ring.helix_angle) * np.sqrt(1 + dR2**2) / R2

            ref = [quad(integrand, 0, z, epsabs=1e-15, epsrel=1e-13, limit=200,
                        points=[p for p in arm.knots if p < z] or None)[0] for z in Z]
            np.testing.assert_allclose(th, ref, rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(rate, [integrand(z) for z in Z], rtol=1e-14)


def test_magnus_is_sixth_order_on_a_tapered_arm():
    arm = table_arm()
    g = 0.3 * GAMMA
    Z = np.linspace(0, 10, 6)
    ref = intrinsic_shape(arm, g, Z, max_step=0.01)
    errs = [np.abs(intrinsic_shape(arm, g, Z, max_step=h).r - ref.r).max() for h in (0.5, 0.25)]
    order = np.log2(errs[0] / errs[1])
    assert 5.3 < order < 7.0, (errs, order)  # measured 6.2 (then 6.0 at h = 0.125)


@pytest.mark.parametrize("make", [linear_arm, table_arm])
def test_matches_solve_ivp_on_tapered_helical_arm(make):
    arm = make()
    g = 0.5 * GAMMA
    Z = np.linspace(0, 10, 6)
    shape = intrinsic_shape(arm, g, Z)
    r, D = shape_ivp(arm, g, Z, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(r, shape.r, atol=2e-9 * arm.length)
    np.testing.assert_allclose(D, shape.D, atol=2e-9)
    assert shape.zeta_hat.shape == (6,)


def test_curvature_torsion_and_nonphysical_on_tapered_arm():
    arm = table_arm()
    Z = np.linspace(0, 10, 5)
    kappa, tau = curvature_torsion(arm, GAMMA, Z)
    u = intrinsic_strains(arm, GAMMA, Z).u_hat
    np.testing.assert_allclose(kappa, np.hypot(u[:, 0], u[:, 1]))
    assert tau.shape == (5,) and np.all(np.isfinite(tau))
    with pytest.raises(NonPhysicalActivation):
        intrinsic_shape(arm, np.full(6, -40.0), Z)


def test_non_physical_stretch_inside_the_arm_is_caught_at_the_tip():
    """``zeta_hat`` < 0 around Z = 8 but > 0 at Z = L: the shape at the tip integrates through
    the collapsed stretch, so asking for the tip alone must still raise; the shape at Z = 4
    (zeta_hat > 0 on all of [0, 4]) is fine."""
    arm = table_arm()
    gamma = np.array([2.254, -11.958, 5.073, -5.933, 1.582, -22.504])
    z = zeta_hat(strain_field(arm), fourier_coefficients(arm, gamma), np.array([8.0, 10.0]))
    assert z[0] < 0 < z[1]
    with pytest.raises(NonPhysicalActivation):
        intrinsic_shape(arm, gamma, Z=[10.0])
    assert np.all(np.isfinite(intrinsic_shape(arm, gamma, Z=[10.0], check=False).r))
    assert np.all(np.isfinite(intrinsic_shape(arm, gamma, Z=[4.0]).r))
