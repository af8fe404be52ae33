"""Intrinsic shape (docs/physics.md Sec. 4) against independent references and analytic
shapes."""

import numpy as np
import pytest

from tests.reference import shape_ivp
from twin.model.kinematics import curvature_torsion, intrinsic_shape
from twin.model.strains import NonPhysicalActivation, intrinsic_strains
from twin.spec.arm import Arm, Ring, Sectors

RNG = np.random.default_rng(7)


def random_gamma(arm, n=1, lo=-3.0):
    return RNG.uniform(lo, 0.0, size=(n, arm.n_gamma))


@pytest.mark.parametrize("name", ["fig2a", "fig2b", "fig2c", "fig2d", "fig3a", "fig3b", "fig3c",
                                  "fig3d"])
def test_matches_tight_solve_ivp(arms, name):
    arm = arms[name]
    Z = np.linspace(0, arm.length, 17)
    for gamma in random_gamma(arm, 2):
        r_ref, D_ref = shape_ivp(arm, gamma, Z)
        shape = intrinsic_shape(arm, gamma, Z)
        assert np.max(np.abs(shape.r - r_ref)) <= 1e-9 * arm.length
        assert np.max(np.abs(shape.D - D_ref)) <= 1e-9


def test_magnus_sixth_order(arms):
    """Halving the step cuts the error by 2^6 in the asymptotic range."""
    arm = arms["fig3c"]
    gamma = np.array([-1.0, -0.5, -2.0, -3.0, 0.0, -1.0])
    Z = np.linspace(0, arm.length, 3)
    fine = intrinsic_shape(arm, gamma, Z, max_step=0.01).r
    errs = [np.max(np.abs(intrinsic_shape(arm, gamma, Z, max_step=h).r - fine))
            for h in (0.8, 0.4, 0.2)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert orders[-1] > 5.5, orders


def test_magnus_equals_closed_form_for_single_rate(arms):
    arm = arms["fig2d"]
    g = random_gamma(arm, 4)
    Z = np.linspace(0, arm.length, 11)
    a = intrinsic_shape(arm, g, Z, method="closed")
    b = intrinsic_shape(arm, g, Z, method="magnus")
    assert np.max(np.abs(a.r - b.r)) < 1e-9 * arm.length


def test_frames_orthonormal_and_start_at_identity(arms):
    arm = arms["fig3d"]
    s = intrinsic_shape(arm, random_gamma(arm, 3), np.linspace(0, 10, 7))
    DtD = np.swapaxes(s.D, -1, -2) @ s.D
    assert np.max(np.abs(DtD - np.eye(3))) < 1e-12
    assert np.allclose(np.linalg.det(s.D), 1.0, atol=1e-12)
    assert np.all(s.r[:, 0] == 0) and np.allclose(s.D[:, 0], np.eye(3), atol=0)


@pytest.mark.parametrize("name", ["fig2b", "fig3c"])
def test_batch_equals_loop(arms, name):
    arm = arms[name]
    g = random_gamma(arm, 5).reshape(5, arm.n_gamma)
    Z = np.linspace(0, arm.length, 9)
    batch = intrinsic_shape(arm, g, Z)
    assert batch.r.shape == (5, 9, 3) and batch.D.shape == (5, 9, 3, 3)
    for i in range(5):
        single = intrinsic_shape(arm, g[i], Z)
        np.testing.assert_allclose(batch.r[i], single.r, rtol=0, atol=1e-12 * arm.length)


def mirror(arm: Arm) -> Arm:
    """Reflection y -> -y: helix handedness flips, sector at theta moves to -theta."""
    rings = tuple(Ring(r.inner_radius, r.outer_radius, -r.helix_angle, r.young, r.poisson,
                       Sectors(r.sectors.count, r.sectors.width, -r.sectors.offset))
                  for r in arm.rings)
    return Arm(length=arm.length, rings=rings, filled=arm.filled)


@pytest.mark.parametrize("name", ["fig2b", "fig2d", "fig3c"])
def test_mirror_symmetry(arms, name):
    arm = arms[name]
    m = mirror(arm)
    g = random_gamma(arm, 1)[0]
    # sector j of the mirror sits at -theta_j = theta_{(-j) mod N}
    gm = np.concatenate([g[sl][(-np.arange(r.sectors.count)) % r.sectors.count]
                         for r, sl in zip(arm.rings, arm.ring_slices, strict=True)])
    Z = np.linspace(0, arm.length, 11)
    a, b = intrinsic_shape(arm, g, Z), intrinsic_shape(m, gm, Z)
    P = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(b.r, a.r @ P, atol=1e-9 * arm.length)


@pytest.mark.parametrize("j", [0, 1, 2])
def test_uniaxial_single_sector_bends_in_its_plane(arms, j):
    arm = arms["fig2a"]
    g = np.zeros(3)
    g[j] = -2.0
    s = intrinsic_shape(arm, g, np.linspace(0, arm.length, 21))
    th = arm.rings[0].sectors.centers[j]
    n_plane = np.array([-np.sin(th), np.cos(th), 0.0])  # normal of the sector's bending plane
    toward = np.array([np.cos(th), np.sin(th), 0.0])
    assert np.max(np.abs(s.r @ n_plane)) < 1e-12
    assert np.all(s.r[1:] @ toward > 0)  # contraction bends the arm toward the sector


def test_constant_curvature_arc(arms):
    arm = arms["fig2a"]
    g = np.array([-2.0, 0.0, 0.0])
    Z = np.linspace(0, arm.length, 31)
    s = intrinsic_shape(arm, g, Z)
    z, kap = float(s.zeta_hat[0]), float(s.u_hat[0, 1])
    assert abs(s.u_hat[0, 0]) < 1e-15 and abs(s.u_hat[0, 2]) < 1e-15
    arc = np.stack([(1 - np.cos(z * kap * Z)) / kap, 0 * Z, np.sin(z * kap * Z) / kap], -1)
    np.testing.assert_allclose(s.r, arc, atol=1e-12 * arm.length)


def test_helix_radius_and_pitch(arms):
    arm = arms["fig2b"]
    g = np.array([-1.0, -0.5, -2.0])
    st = intrinsic_strains(arm, g, [0.0])
    k = arm.rings[0].helix_rate
    z = float(st.zeta_hat[0])
    w = z * st.u_hat[0] + np.array([0, 0, k])
    wn = np.linalg.norm(w)
    axis = w / wn
    radius = z * np.linalg.norm(np.cross([0, 0, 1.0], axis)) / wn
    rise = z * axis[2]  # advance along the axis per unit Z
    period = 2 * np.pi / wn
    Z = np.linspace(0, period, 400, endpoint=False)
    r = intrinsic_shape(arm, g, Z).r
    along = r @ axis
    np.testing.assert_allclose(along, rise * Z, atol=1e-12)
    perp = r - along[:, None] * axis
    center = perp.mean(axis=0)
    np.testing.assert_allclose(np.linalg.norm(perp - center, axis=1), radius, rtol=1e-10)


def test_curvature_torsion_against_finite_differences(arms):
    arm = arms["fig3c"]
    g = np.array([-1.0, -0.5, -2.0, -3.0, 0.0, -1.0])
    Z = np.linspace(1, 9, 5)
    h = 1e-3
    Zs = np.sort(np.concatenate([Z - 2 * h, Z - h, Z, Z + h, Z + 2 * h]))
    r = intrinsic_shape(arm, g, Zs, max_step=0.01).r.reshape(5, 5, 3)
    d1 = (r[:, 3] - r[:, 1]) / (2 * h)
    d2 = (r[:, 3] - 2 * r[:, 2] + r[:, 1]) / h**2
    d3 = (r[:, 4] - 2 * r[:, 3] + 2 * r[:, 1] - r[:, 0]) / (2 * h**3)
    c = np.cross(d1, d2)
    kappa_fd = np.linalg.norm(c, axis=1) / np.linalg.norm(d1, axis=1) ** 3
    tau_fd = np.einsum("ij,ij->i", c, d3) / np.linalg.norm(c, axis=1) ** 2
    kappa, tau = curvature_torsion(arm, g, Z)
    np.testing.assert_allclose(kappa, kappa_fd, rtol=1e-5)
    np.testing.assert_allclose(tau, tau_fd, rtol=1e-3, atol=1e-4)


def test_nonphysical_activation_raises(arms):
    arm = arms["fig2a"]
    with pytest.raises(NonPhysicalActivation, match="zeta_hat"):
        intrinsic_shape(arm, np.array([-40.0, -40.0, -40.0]))


def test_inextensible_keeps_length(arms):
    a = arms["fig2b"]
    ine = Arm(length=a.length, rings=a.rings, inextensible=True)
    s = intrinsic_shape(ine, np.array([-3.0, -3.0, -3.0]), np.linspace(0, 10, 201))
    assert np.all(s.zeta_hat == 1.0)
    seg = np.linalg.norm(np.diff(s.r, axis=0), axis=1).sum()
    assert abs(seg - a.length) < 1e-3  # chord sum of a smooth curve: O(h^2) short of L


@pytest.mark.parametrize("name", ["fig2a", "fig2b", "fig2c", "fig3c"])
def test_tip_fast_path_equals_shape(arms, name):
    from twin.model.kinematics import tip

    arm = arms[name]
    Z = np.array([arm.length])
    for g in [np.zeros(arm.n_gamma), *random_gamma(arm, 3), np.full(arm.n_gamma, -1e-4)]:
        np.testing.assert_allclose(tip(arm, g), intrinsic_shape(arm, g, Z).r[-1], rtol=0,
                                   atol=1e-13 * arm.length)
    batch = random_gamma(arm, 4)
    np.testing.assert_allclose(tip(arm, batch), intrinsic_shape(arm, batch, Z).r[:, -1],
                               atol=1e-13 * arm.length)
    with pytest.raises(NonPhysicalActivation):
        tip(arm, np.full(arm.n_gamma, -40.0))
    with pytest.raises(ValueError, match="shape"):
        tip(arm, np.zeros(arm.n_gamma + 1))
