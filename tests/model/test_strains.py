"""Strains (docs/physics.md Sec. 3): the section integrals and the reduction to paper Eqs. 3-6."""

import numpy as np
import pytest

from twin.model.activation import amplitude_phase, fourier_coefficients, sector_fourier_matrix
from twin.model.deltas import deltas
from twin.model.section import section
from twin.model.strains import intrinsic_strains
from twin.spec.arm import Arm, Ring, Sectors

RNG = np.random.default_rng(3)


def paper_strains(arm, gamma, Z):
    """Eqs. 3-6 as printed, for a filled arm of uniform E and nu."""
    R0 = arm.outer_radius
    coef = fourier_coefficients(arm, gamma)
    A, phi = amplitude_phase(coef)
    zeta, u1, u2, u3 = 1.0, 0.0 * Z, 0.0 * Z, 0.0 * Z
    for i, ring in enumerate(arm.rings):
        d0, d1, d3 = deltas(ring.inner_radius, ring.outer_radius, ring.helix_angle, ring.poisson)
        k = ring.helix_rate
        zeta = zeta + coef[i, 0] * d0 / (2 * R0**2)
        u1 = u1 - 4 / (3 * R0**4) * A[i] * d1 * np.sin(phi[i] - Z * k)
        u2 = u2 - 4 / (3 * R0**4) * A[i] * d1 * np.cos(phi[i] - Z * k)
        u3 = u3 + 2 / R0**4 * d3 * coef[i, 0]
    return zeta, np.stack([u1, u2, u3], -1)


@pytest.mark.parametrize("name", ["fig2b", "fig2d", "fig3a", "fig3c"])
def test_uniform_arm_reduces_to_paper_equations(arms, name):
    arm = arms[name]
    Z = np.linspace(0, arm.length, 23)
    for g in RNG.uniform(-3, 0, size=(3, arm.n_gamma)):  # [-8, 0] can give zeta_hat <= 0
        st = intrinsic_strains(arm, g, Z)
        zeta, u = paper_strains(arm, g, Z)
        assert st.zeta_hat.shape == Z.shape  # constant along a uniform arm, given at every Z
        assert np.max(np.abs(st.zeta_hat - zeta)) < 1e-14
        np.testing.assert_allclose(st.u_hat, u, rtol=0, atol=1e-13)


def test_section_integrals():
    E, nu = 2.0, 0.3
    solid = Arm(length=1.0, rings=(Ring(0.2, 0.5, 0.1, E, nu),), filled=True)
    K = section(solid).K
    np.testing.assert_allclose(K, [E * np.pi * 0.25, E * np.pi * 0.5**4 / 4,
                                   E * np.pi * 0.5**4 / 4, E * np.pi * 0.5**4 / (4 * (1 + nu))])
    hollow = Arm(length=1.0, rings=(Ring(0.2, 0.5, 0.1, E, nu),), filled=False)
    assert section(hollow).area == pytest.approx(np.pi * (0.25 - 0.04))
    # the section is counted once however many rings (the reference code's bug adds it per ring)
    two = Arm(length=1.0, rings=(Ring(0.0, 0.3, 0, E, nu), Ring(0.3, 0.5, 0, E, nu)))
    np.testing.assert_allclose(section(two).K, K)
    # a softer core changes only the core's share
    soft = Arm(length=1.0, rings=(Ring(0.2, 0.5, 0.1, E, nu),), core_young=0.5)
    expect = E * np.pi * (0.5**4 - 0.2**4) / 4 + 0.5 * np.pi * 0.2**4 / 4
    assert section(soft).K[1] == pytest.approx(expect)


def test_coefficients_input_equals_gamma_input(arms):
    arm = arms["fig3c"]
    g = RNG.uniform(-3, 0, size=(4, arm.n_gamma))
    Z = np.linspace(0, 10, 5)
    a = intrinsic_strains(arm, g, Z)
    b = intrinsic_strains(arm, Z=Z, coefficients=fourier_coefficients(arm, g))
    np.testing.assert_array_equal(a.u_hat, b.u_hat)


def test_sector_fourier_matches_quadrature():
    s = Sectors(count=4, width=0.9, offset=0.3)
    g = np.array([-1.0, 0.5, -2.0, 0.25])
    th = np.linspace(0, 2 * np.pi, 400001)[:-1]
    field = np.zeros_like(th)
    for gj, c in zip(g, s.centers, strict=True):
        field += np.where(np.abs(np.angle(np.exp(1j * (th - c)))) <= s.width / 2, gj, 0.0)
    dth = th[1] - th[0]
    quad = [np.sum(field) * dth / np.pi, np.sum(field * np.cos(th)) * dth / np.pi,
            np.sum(field * np.sin(th)) * dth / np.pi]
    np.testing.assert_allclose(sector_fourier_matrix(s) @ g, quad, atol=1e-4)


def test_strains_are_affine(arms):
    arm = arms["fig3d"]
    Z = np.linspace(0, 10, 7)
    g1, g2 = RNG.uniform(-2, 0, size=(2, arm.n_gamma))
    s1, s2 = intrinsic_strains(arm, g1, Z), intrinsic_strains(arm, g2, Z)
    s12 = intrinsic_strains(arm, 0.3 * g1 + 0.7 * g2, Z)
    np.testing.assert_allclose(s12.u_hat, 0.3 * s1.u_hat + 0.7 * s2.u_hat, atol=1e-14)
    np.testing.assert_allclose(s12.zeta_hat, 0.3 * s1.zeta_hat + 0.7 * s2.zeta_hat, atol=1e-15)
